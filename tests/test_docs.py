"""The documentation cannot drift from the tree and the code: every relative link in README.md
and docs/ resolves (anchors included), every `python -m delta_sim ...` command they show parses
with the command line's own parser (its subcommand and flags exist), and every other
`python -m MODULE` they show names a module that exists.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import re
import shlex
from pathlib import Path

import pytest

from delta_sim.cli.parser import build_parser

ROOT = Path(__file__).parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"(?<!\!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```[a-z]*\n(.*?)^```", re.M | re.S)
INLINE = re.compile(r"`(python -m [^`]+)`")


def _anchors(markdown: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    out = set()
    for heading in re.findall(r"^#+ (.+)$", markdown, re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


def _links(path: Path) -> list[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return [a or b for a, b in LINK.findall(text)]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_relative_link_resolves(doc: Path) -> None:
    broken = []
    for link in _links(doc):
        if re.match(r"[a-z]+:", link):
            continue
        target, _, anchor = link.partition("#")
        file = (doc.parent / target).resolve() if target else doc
        if not file.exists():
            broken.append(f"{link} (no file {file.relative_to(ROOT)})")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file.read_text()):
            broken.append(f"{link} (no heading #{anchor} in {file.name})")
    assert not broken, f"{doc.name}: " + "; ".join(broken)


def _commands(doc: Path) -> list[str]:
    """`python -m ...` commands of a document's code blocks (one per line, `&&` chains split,
    comments and shell redirections dropped), and of the README's inline code."""
    text = doc.read_text(encoding="utf-8")
    found = []
    for block in FENCE.findall(text):
        for line in block.splitlines():
            found += [part for part in line.split("&&") if "python -m " in part]
    if doc.name == "README.md":
        found += INLINE.findall(text)
    commands = []
    for raw in found:
        command = raw[raw.index("python -m ") :]
        command = re.split(r"\s#\s|\s>\s|\s\|\s", command)[0].strip()
        commands.append(command)
    return commands


def _parse(argv: list[str]) -> str | None:
    """None when the CLI's parser accepts argv, else what it printed."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            build_parser().parse_args(argv)
    except SystemExit as exc:
        return None if exc.code == 0 else err.getvalue().strip().splitlines()[-1]
    return None


def _runnable(module: str) -> bool:
    """Whether `python -m module` runs something: a module, or a package with a __main__."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.submodule_search_locations:
        return spec is not None
    return importlib.util.find_spec(f"{module}.__main__") is not None


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_command_shown_exists(doc: Path) -> None:
    wrong = []
    for command in _commands(doc):
        words = shlex.split(command)
        module = words[2]
        if module == "delta_sim":
            if (problem := _parse(words[3:])) is not None:
                wrong.append(f"{command!r}: {problem}")
        elif module.split(".")[0] == "delta_sim" and not _runnable(module):
            wrong.append(f"{command!r}: `python -m {module}` has nothing to run")
    assert not wrong, f"{doc.name}: " + "; ".join(wrong)


def test_the_readme_shows_commands_and_fits_on_a_few_screens() -> None:
    readme = ROOT / "README.md"
    assert len(_commands(readme)) >= 10
    assert len(readme.read_text().splitlines()) <= 250


def test_the_checks_fail_on_a_broken_link_and_an_unknown_flag(tmp_path: Path) -> None:
    doc = tmp_path / "X.md"
    doc.write_text(
        "[a](missing.md) and\n\n```bash\npython -m delta_sim run x.yaml --frobnicate\n```\n"
    )
    assert _links(doc) == ["missing.md"]
    (command,) = _commands(doc)
    assert "unrecognized arguments: --frobnicate" in (_parse(shlex.split(command)[3:]) or "")


def test_the_architecture_page_lists_every_module_under_its_subpackage() -> None:
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    listed = {
        (pkg, module)
        for pkg, body in re.findall(r"^## `(\w+)/`\n(.*?)(?=^## |\Z)", page, re.M | re.S)
        for module in re.findall(r"^\| `(\w+\.py)` \|", body, re.M)
    }
    package = ROOT / "delta_sim"
    modules = {(p.parent.name, p.name) for p in package.glob("*/*.py") if p.name != "__init__.py"}
    assert listed == modules, (
        f"missing: {sorted(modules - listed)}; gone: {sorted(listed - modules)}"
    )
