"""Ctrl-C and SIGTERM at any instant of a real `workspace` and `plot` (the run's own test is
tests/test_interrupts.py, a study's tests/test_study_cli.py): exit 130 / 143, one line, no
traceback, the earlier files byte-identical and no temporary file left behind, also when the
signal arrives while the new files are being written."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from delta_sim.runtime.interrupts import EXIT_SIGINT, EXIT_SIGTERM
from tests.test_interrupts import _wait_until_handled

ROOT = Path(__file__).parent.parent
SCENARIO = str(ROOT / "scenarios" / "faults.yaml")


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _command(name: str, tmp_path: Path) -> list[str]:
    if name == "workspace":
        return ["workspace", "--grid", "30", "30", "15", "--out", "out", "--no-progress"]
    return ["plot", str(tmp_path / "input" / "faults.rrd"), "--out", "out"]


@pytest.mark.parametrize(
    ("name", "instants"),
    [("workspace", (0.3, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0)), ("plot", (0.3, 1.0, 2.0, 3.0, 4.0))],
)
def test_a_signal_at_any_instant_keeps_the_earlier_files(name, instants, tmp_path) -> None:
    python = [sys.executable, "-m", "delta_sim"]
    if name == "plot":
        subprocess.run(
            [*python, "run", SCENARIO, "--out", "input", "--duration", "0.3", "--no-progress"],
            cwd=tmp_path, check=True, capture_output=True,
        )  # fmt: skip
    command = [*python, *_command(name, tmp_path)]
    first = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    out = tmp_path / "out"
    before = _files(out)
    interrupted = 0
    for k, instant in enumerate(instants):
        sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
        proc = subprocess.Popen(
            command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        _wait_until_handled(proc)
        time.sleep(instant)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=600)
        assert "Traceback" not in stderr, (instant, stderr)
        if proc.returncode == 0:  # it finished first: its files are the new earlier ones
            before = _files(out)
            continue
        interrupted += 1
        expected = EXIT_SIGINT if sig == signal.SIGINT else EXIT_SIGTERM
        assert proc.returncode == expected, (instant, sig, proc.returncode, stderr)
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("delta_sim: interrupted"), stderr
        if "after writing" in lines[0]:  # the signal came after the new set was renamed in
            assert sorted(_files(out)) == sorted(before), instant  # no temporary left
            before = _files(out)
        else:
            assert _files(out) == before, instant  # no temporary left, nothing replaced
    assert interrupted >= len(instants) // 2


SHUTDOWN = """
import atexit, os, runpy, signal, sys
atexit.register(lambda: os.kill(os.getpid(), signal.SIGTERM))  # while the interpreter ends
sys.argv = ["delta_sim", "schema"]
runpy.run_module("delta_sim", run_name="__main__", alter_sys=True)
"""


def test_a_signal_while_the_interpreter_shuts_down_leaves_the_exit_code_of_the_command(
    tmp_path,
) -> None:
    """A command that has done its work exits with its own code: a signal after it (Python
    restores the default disposition while it shuts down) neither kills it (-15) nor claims
    it was interrupted."""
    proc = subprocess.run(
        [sys.executable, "-c", SHUTDOWN], cwd=tmp_path, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    assert "interrupted" not in proc.stderr and proc.stdout.startswith("{")
