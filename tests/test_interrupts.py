"""Ctrl-C and SIGTERM at any instant of a real `python -m delta_sim run`: exit 130 / 143, one
line saying "interrupted", no traceback, earlier results byte-identical, no temporary left."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from delta_sim.recording import read_recording
from delta_sim.runtime.interrupts import EXIT_SIGINT, EXIT_SIGTERM

ROOT = Path(__file__).parent.parent
SCENARIO = str(ROOT / "scenarios" / "disturbance.yaml")

# Instants (s after delta_sim's handler is installed, by the first lines of
# delta_sim/__init__.py) spread over the imports (~0.1-1 s), the model compilation and reference
# check, the simulation; signals alternate SIGINT / SIGTERM. Before the handler is installed the
# interpreter has run none of delta_sim's code and Python's own default applies: on a loaded
# machine that window lasted past 0.12 s after the start, so the instants are counted from the
# moment the process catches SIGTERM (read from /proc/PID/status), not from its start.
INSTANTS = (0.0, 0.08, 0.18, 0.33, 0.48, 0.73, 0.98, 1.28, 1.68, 2.18, 2.88)


def _wait_until_handled(proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the process catches SIGTERM (bit 15 of SigCgt in /proc/PID/status): from then on
    every signal is delta_sim's to handle."""
    status = Path(f"/proc/{proc.pid}/status")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            caught = next(
                int(line.split()[1], 16)
                for line in status.read_text().splitlines()
                if line.startswith("SigCgt:")
            )
        except (OSError, StopIteration):
            return  # no /proc here: count from the start
        if caught >> (signal.SIGTERM - 1) & 1:
            return
        time.sleep(0.001)


def _start(out: str, cwd: Path, duration: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "delta_sim", "run", SCENARIO, "--out", out, "--duration", duration],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_a_signal_at_any_instant_exits_130_or_143_and_keeps_earlier_files(tmp_path) -> None:
    first = _start("out", tmp_path, "0.2")
    assert first.wait(120) == 0, first.stderr.read() if first.stderr else ""
    out = tmp_path / "out"
    rrd, js = out / "disturbance.rrd", out / "disturbance.metrics.json"
    before = rrd.read_bytes(), js.read_bytes()
    for k, instant in enumerate(INSTANTS):
        sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
        proc = _start("out", tmp_path, "30")
        _wait_until_handled(proc)
        time.sleep(instant)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)
        expected = EXIT_SIGINT if sig == signal.SIGINT else EXIT_SIGTERM
        assert proc.returncode == expected, (instant, sig, proc.returncode, stderr)
        assert "Traceback" not in stderr, (instant, stderr)
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert lines[-1].startswith("delta_sim: interrupted"), (instant, stderr)
        assert sum("interrupted" in line for line in lines) == 1, (instant, stderr)
        assert (rrd.read_bytes(), js.read_bytes()) == before, instant
        assert sorted(p.name for p in out.iterdir()) == [js.name, rrd.name], instant
    assert read_recording(rrd).runs.keys() == {"pd", "pid", "fuzzy_pd", "fuzzy_pid"}


WRITER = """
import os, signal, sys, time
from pathlib import Path
from delta_sim.runtime import atomic
from delta_sim.runtime import interrupts
interrupts.install()
target = Path(sys.argv[1])
sig = getattr(signal, sys.argv[2])

def produce(name):
    with open(name, "wb") as fh:
        fh.write(b"x" * 100_000)
        fh.flush()
        os.kill(os.getpid(), sig)  # delivered while the new file is half written
        time.sleep(5)
        fh.write(b"y" * 100_000)

atomic.commit([atomic.stage_stream(target, produce)])
print("not interrupted")
"""


def test_a_signal_while_a_result_is_written_removes_the_temporary_and_keeps_the_old_file(
    tmp_path,
) -> None:
    target = tmp_path / "result.rrd"
    target.write_bytes(b"earlier result")
    for sig, code in (("SIGINT", EXIT_SIGINT), ("SIGTERM", EXIT_SIGTERM)):
        proc = subprocess.run(
            [sys.executable, "-c", WRITER, str(target), sig],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert proc.returncode == code, proc.stderr
        assert (
            proc.stderr.strip() == f"delta_sim: interrupted ({sig}); earlier results are unchanged"
        )
        assert "not interrupted" not in proc.stdout
        assert target.read_bytes() == b"earlier result"
        assert [p.name for p in tmp_path.iterdir()] == ["result.rrd"]


def test_a_signal_while_the_atomic_module_is_half_imported_is_still_an_interrupt() -> None:
    """The handler reads delta_sim.runtime.atomic from sys.modules: a signal that comes while
    that module is being imported finds it without its functions. Still exit 143 and the
    one-line message (it was an AttributeError, reported as an internal error, exit 70)."""
    import subprocess
    import sys

    code = (
        "import os, signal, sys, types\n"
        "from delta_sim.runtime import interrupts\n"
        "sys.modules['delta_sim.runtime.atomic'] = types.ModuleType('delta_sim.runtime.atomic')\n"
        "interrupts.install()\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "import time; time.sleep(5)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 143, done.stderr
    assert done.stderr == "delta_sim: interrupted (SIGTERM); earlier results are unchanged\n"
