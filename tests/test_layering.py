"""The package's layering: each subpackage imports only what its __init__ says it may, and no
module of delta_sim imports itself back through others (no cycle, lazy imports included).

Imports are read from the source (every `import` and `from ... import` statement, also those
inside functions), so a lazy import that would close a cycle at run time is caught too.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import delta_sim

PACKAGE = Path(delta_sim.__file__).parent


def _rule(subpackage: str) -> set[str]:
    """What the subpackage's __init__ docstring says it may import: the `delta_sim.X` names of
    its "May import" paragraph ("all of delta_sim" for the command line). The docstring is the
    rule; this test holds the code to it."""
    doc = ast.get_docstring(ast.parse((PACKAGE / subpackage / "__init__.py").read_text())) or ""
    match = re.search(r"May import:?(.*?)(?:\n\n|$)", doc, re.S)
    assert match, f"delta_sim/{subpackage}/__init__.py has no 'May import' paragraph"
    if "all of delta_sim" in match.group(1):
        return SUBPACKAGES - {subpackage}
    named = set(re.findall(r"delta_sim\.(\w+)", match.group(1))) - {"_types"}
    assert named <= SUBPACKAGES, f"delta_sim/{subpackage}: unknown {named - SUBPACKAGES}"
    return named


SUBPACKAGES = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
MAY_IMPORT: dict[str, set[str]] = {name: _rule(name) for name in sorted(SUBPACKAGES)}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The delta_sim modules (or packages) this file imports, as dotted names."""
    tree = ast.parse(path.read_text(), str(path))
    package = (
        _module_name(path) if path.name == "__init__.py" else _module_name(path).rsplit(".", 1)[0]
    )
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "delta_sim"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            if module.split(".")[0] != "delta_sim":
                continue
            found.add(module)
            # `from delta_sim.model import kinematics` imports the module delta_sim.model.kinematics
            for alias in node.names:
                candidate = f"{module}.{alias.name}"
                if _exists(candidate):
                    found.add(candidate)
    return found


def _exists(module: str) -> bool:
    rel = Path(*module.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").is_file() or (PACKAGE / rel / "__init__.py").is_file()


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and (PACKAGE / parts[1]).is_dir() else None


def test_the_rules_are_a_data_flow_each_layer_only_looks_back() -> None:
    """The "may import" rules form no cycle, and the bottom layers import nothing of delta_sim."""
    assert MAY_IMPORT["compiled"] == set() and MAY_IMPORT["runtime"] == set()
    done: list[str] = []
    pending = dict(MAY_IMPORT)
    while pending:
        ready = [name for name, deps in pending.items() if deps <= set(done)]
        assert ready, f"the rules of {sorted(pending)} import each other"
        done += sorted(ready)
        for name in ready:
            del pending[name]
    assert done.index("model") < done.index("plant") < done.index("sim") < done.index("study")


def test_each_subpackage_lists_its_modules_in_all() -> None:
    for name in MAY_IMPORT:
        init = PACKAGE / name / "__init__.py"
        tree = ast.parse(init.read_text())
        declared = next(
            ast.literal_eval(n.value)
            for n in tree.body
            if isinstance(n, ast.Assign)
            and any(getattr(t, "id", "") == "__all__" for t in n.targets)
        )
        modules = {p.stem for p in (PACKAGE / name).glob("*.py") if not p.stem.startswith("_")}
        if name == "recording":  # re-exports its reader/writer API (read_recording, ...)
            continue
        assert set(declared) == modules, f"delta_sim/{name}: __all__ {declared} vs {modules}"


@pytest.mark.parametrize("subpackage", sorted(MAY_IMPORT))
def test_subpackage_imports_only_what_its_layer_allows(subpackage: str) -> None:
    allowed = MAY_IMPORT[subpackage] | {subpackage}
    wrong = []
    for module, path in _modules().items():
        if _subpackage(module) != subpackage:
            continue
        for target in sorted(_imports(path)):
            layer = _subpackage(target)
            if target in ("delta_sim", "delta_sim._types") or layer in allowed:
                continue
            wrong.append(f"{module} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle_between_modules() -> None:
    graph = {
        m: {t for t in _imports(p) if t in _modules() and t != m} for m, p in _modules().items()
    }
    # delta_sim/__init__ re-exports lazily (PEP 562, names resolved on first use): not an edge.
    graph["delta_sim"] = set()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            # importing a submodule first imports its package's __init__
            if state.get(t) == 1:
                return [*stack[stack.index(t) :], t]
            if t not in state and (cycle := visit(t)):
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module)):
            pytest.fail("import cycle: " + " -> ".join(cycle))


def test_the_import_reader_sees_lazy_imports_and_modules_imported_from_packages() -> None:
    """What the rules above rest on: runner imports the writer inside a function, and
    `from delta_sim.model import kinematics` is an import of the module kinematics."""
    runner = _imports(PACKAGE / "experiment" / "runner.py")
    assert "delta_sim.recording.writer" in runner
    assert "delta_sim.model.kinematics" in _imports(PACKAGE / "plant" / "plant.py")
