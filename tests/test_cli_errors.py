"""The command line's one error path: whatever a command raises, a user sees one line
`delta_sim: error: ...` on stderr and a documented exit code, never a traceback.

Every exception class delta_sim defines (found by importing every module) is raised from inside
every command and must come out as one line with the exit code this file expects for it: a new
class fails here until someone decides its code. Exceptions delta_sim does not define (a bug)
get the one-line internal error and its own code.
"""

from __future__ import annotations

import errno
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import delta_sim
from delta_sim.cli import main as cli_main
from delta_sim.cli.exits import EXIT_CODES, EXIT_INTERNAL

ROOT = Path(__file__).parent.parent

# Exception class (module.qualname) -> the exit code the command line gives it.
EXPECTED = {
    "delta_sim.runtime.atomic.OutputError": 4,
    "delta_sim.experiment.scenario.ScenarioError": 3,
    "delta_sim.study.schema.StudyError": 3,
    "delta_sim.model.kinematics.UnreachableError": 3,
    "delta_sim.identification.experiment.IdentificationError": 3,
    "delta_sim.identification.estimation.RankError": 3,
    "delta_sim.recording.reader.RecordingError": 5,
    "delta_sim.study.figures.StudyOutputError": 5,  # README: plot of a study's output
    "delta_sim.recording.viewer.ViewerError": 2,  # README: no display, viewer cannot start
    "delta_sim.study.tasks.Interrupted": 130,
}

# One argument line per command (the command itself is replaced, so nothing is read).
COMMANDS = {
    "run": ["run", "x.yaml"],
    "study": ["study", "x.yaml"],
    "inspect": ["inspect", "x.rrd"],
    "compare": ["compare", "x.rrd"],
    "plot": ["plot", "x.rrd"],
    "view": ["view", "x.rrd"],
    "validate": ["validate", "x.yaml"],
    "schema": ["schema"],
    "workspace": ["workspace"],
    "identify": ["identify", "x.yaml"],
}


def _defined_exceptions() -> list[type[BaseException]]:
    """Every exception class defined in a module of delta_sim."""
    for info in pkgutil.walk_packages(delta_sim.__path__, "delta_sim."):
        if info.name.rsplit(".", 1)[-1] != "__main__":
            importlib.import_module(info.name)
    found: dict[str, type[BaseException]] = {}
    todo: list[type[BaseException]] = [BaseException]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            todo.append(sub)
            if sub.__module__.split(".")[0] == "delta_sim":
                found[f"{sub.__module__}.{sub.__qualname__}"] = sub
    return [found[k] for k in sorted(found)]


def _name(cls: type[BaseException]) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


DEFINED = _defined_exceptions()


def test_every_exception_class_of_the_package_has_a_decided_exit_code() -> None:
    names = {_name(c) for c in DEFINED}
    assert names == set(EXPECTED), (
        f"decide the exit code of {sorted(names - set(EXPECTED))} (and drop "
        f"{sorted(set(EXPECTED) - names)})"
    )
    assert set(EXPECTED.values()) <= set(EXIT_CODES)


def _raise_from(monkeypatch, command: str, exc: BaseException) -> None:
    def raiser(args) -> int:
        raise exc

    monkeypatch.setattr(cli_main, f"cmd_{command}", raiser)


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("cls", DEFINED, ids=_name)
def test_each_package_exception_from_each_command_is_one_line_and_its_code(
    cls, command, monkeypatch, capsys
) -> None:
    _raise_from(monkeypatch, command, cls("something is wrong at line 3"))
    code = cli_main.main(COMMANDS[command])
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("delta_sim: "), line
    assert "something is wrong at line 3" in line, line
    assert code == EXPECTED[_name(cls)], line


BUGS = [
    ValueError("bad\nvalue"),
    KeyError("missing"),
    TypeError("no"),
    RuntimeError("oops"),
    AssertionError(),
    ZeroDivisionError("division by zero"),
    RecursionError("maximum recursion depth exceeded"),
    MemoryError(),
    OSError(errno.EIO, "Input/output error"),
    UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"),
]


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("exc", BUGS, ids=lambda e: type(e).__name__)
def test_an_unexpected_exception_is_one_line_internal_error(
    exc, command, monkeypatch, capsys
) -> None:
    _raise_from(monkeypatch, command, exc)
    code = cli_main.main(COMMANDS[command])
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("delta_sim: error: "), line
    assert type(exc).__name__ in line, line
    assert code == EXIT_INTERNAL, line
    if not isinstance(exc, MemoryError):
        assert "please report" in line, line


def test_a_full_disk_outside_the_atomic_writers_is_still_an_output_error(
    monkeypatch, capsys
) -> None:
    _raise_from(monkeypatch, "run", OSError(errno.ENOSPC, "No space left on device", "f.json"))
    assert cli_main.main(COMMANDS["run"]) == 4
    line = _one_line(capsys.readouterr().err)
    assert "No space left on device" in line and "f.json" in line, line


def test_the_internal_error_code_is_documented() -> None:
    assert EXIT_INTERNAL in EXIT_CODES
    assert f"| {EXIT_INTERNAL} |" in (ROOT / "README.md").read_text()


def test_an_internal_error_in_a_real_process_has_no_traceback(tmp_path) -> None:
    code = (
        "import sys\n"
        "from delta_sim.cli import main as m\n"
        "def boom(args):\n"
        "    raise ValueError('deliberate')\n"
        "m.cmd_schema = boom\n"
        "sys.exit(m.main(['schema']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True
    )
    assert proc.returncode == EXIT_INTERNAL, proc.stderr
    line = _one_line(proc.stderr)
    assert "internal error" in line and "ValueError: deliberate" in line, line


HOSTILE_FLAGS = [
    (["study", "s.yaml", "--runs-per-task", "0"], "--runs-per-task"),
    (["study", "s.yaml", "--runs-per-task", "-3"], "--runs-per-task"),
    (["study", "s.yaml", "--runs-per-task", "1e9"], "--runs-per-task"),
    (["study", "s.yaml", "--workers", "0"], "--workers"),
    (["study", "s.yaml", "--workers", "100000"], "--workers"),
    (["study", "s.yaml", "--scheduler", "foo"], "--scheduler"),
    (["plot", "x.rrd", "--dpi", "nan"], "--dpi"),
    (["plot", "x.rrd", "--dpi", "0"], "--dpi"),
    (["plot", "x.rrd", "--dpi", "1e6"], "--dpi"),
    (["run", "x.yaml", "--threads", "0"], "--threads"),
    (["run", "x.yaml", "--duration", "abc"], "--duration"),
    (["workspace", "--grid", "10", "10"], "--grid"),
    (["fly"], "fly"),
    (["run"], "scenario"),
]


@pytest.mark.parametrize(
    ("argv", "flag"), HOSTILE_FLAGS, ids=[" ".join(a) for a, _ in HOSTILE_FLAGS]
)
def test_a_bad_flag_is_one_line_naming_it_and_exit_2(argv, flag, tmp_path, capsys) -> None:
    study = tmp_path / "s.yaml"
    study.write_text(
        f"name: s\nscenario: {ROOT / 'scenarios' / 'nominal.yaml'}\n"
        "controllers: [pd]\ngrid: {duration: [0.05]}\n"
    )
    recording = tmp_path / "x.rrd"
    recording.write_bytes(b"")
    argv = [str(study) if a == "s.yaml" else str(recording) if a == "x.rrd" else a for a in argv]
    try:
        code = cli_main.main([*argv, "--out", str(tmp_path / "out")] if argv[0] != "fly"
                             and len(argv) > 1 else argv)  # fmt: skip
    except SystemExit as exc:  # argparse
        code = exc.code
    line = _one_line(capsys.readouterr().err)
    assert code == 2, line
    assert line.startswith("delta_sim: error: ") and flag in line, line
    assert not (tmp_path / "out").exists()
