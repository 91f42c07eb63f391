"""Progress bars as a user sees them: on a terminal (a real pseudo-terminal, its size set) a
study shows runs done of the total with the rate and the time left; when stderr is a pipe or a
file (CI, `2> log`), no command draws a bar at all."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import threading
from pathlib import Path

import yaml

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
# What tqdm draws and nothing else prints: the carriage return it redraws with, its block
# characters, and its "n/total [elapsed<left, rate]" block.
BAR = re.compile(r"\r|[\u2588-\u258f]|\d+/\d+ \[\d\d:\d\d<|/s\]")


def _study(folder: Path) -> Path:
    data = {
        "name": "bar",
        "scenario": BASE,
        "set": {"duration": 0.1, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd", "pid"],
        "grid": {"disturbances[0].magnitude[*]": [0.0, 0.5, 1.0]},
        "runs_per_task": 2,
    }
    path = folder / "bar.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "delta_sim", *args]


def _on_a_terminal(command: list[str]) -> tuple[int, str, str]:
    """Run command with stderr on a pseudo-terminal of 120 x 24; exit code, stdout, terminal."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    proc = subprocess.Popen(command, env=ENV, stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    seen: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                return
            if not chunk:
                return
            seen.append(chunk)

    reader = threading.Thread(target=drain)
    reader.start()
    out, _ = proc.communicate(timeout=600)
    reader.join(timeout=60)
    os.close(master)
    return proc.returncode, out, b"".join(seen).decode("utf-8", "replace")


def test_a_study_on_a_terminal_shows_runs_done_rate_and_time_left(tmp_path) -> None:
    code, out, terminal = _on_a_terminal(
        _cli("study", str(_study(tmp_path)), "--out", str(tmp_path / "out"), "--workers", "1")
    )
    assert code == 0, terminal
    # The last redraw: every run of the 6 done, the elapsed time, none left, the rate in runs/s.
    last = terminal.replace("\r\n", "\n").split("\r")[-1]
    assert re.search(r"bar: 100%.*\| 6/6 \[\d\d:\d\d<00:00, +\d+(\.\d+)?run/s\]", last), last
    # Before the first task finished: 0 of 6, time left and rate unknown yet.
    assert re.search(r"0/6 \[00:00<\?, \?run/s\]", terminal), terminal
    assert not BAR.search(out)  # the bar is on stderr only, never in the printed summary


def test_piped_output_has_no_bar(tmp_path) -> None:
    commands = [
        _cli("study", str(_study(tmp_path)), "--out", str(tmp_path / "study"), "--workers", "1"),
        _cli("run", str(ROOT / "scenarios" / "nominal.yaml"), "--duration", "1.5", "--out",
             str(tmp_path / "run")),
        _cli("workspace", "--grid", "6", "6", "4", "--no-recording", "--out",
             str(tmp_path / "workspace")),
    ]  # fmt: skip
    for command in commands:
        done = subprocess.run(command, env=ENV, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        assert not BAR.search(done.stderr), (command[3], done.stderr)
        assert not BAR.search(done.stdout), (command[3], done.stdout)
