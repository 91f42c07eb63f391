"""`view` and `run --view`: the native viewer refused without a display (with what to do
instead) and bound to 127.0.0.1; `view --web`: Rerun's web viewer on 127.0.0.1 serving the
file, stopped by Ctrl-C, and the paper's tabs seen in a real browser (headless Chromium)."""

from __future__ import annotations

import io
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from delta_sim.cli.main import main

ROOT = Path(__file__).parent.parent
TABS = (
    "Summary",
    "Fig. 7 joint motion",
    "Fig. 8 tracking",
    "Fig. 9 gains",
    "3D",
    "Cartesian and loop closure",
    "Disturbance and saturation",
)
"""The blueprint's tabs, in order (delta_sim/recording/blueprint.py)."""


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("view")
    scenario = ROOT / "scenarios" / "disturbance.yaml"
    assert (
        main(["run", str(scenario), "--out", str(out), "--duration", "0.3", "--no-progress"]) == 0
    )
    return out / "disturbance.rrd"


class _FakePopen:
    """Stands in for the viewer process: records its command line; exits with code (None:
    keeps running)."""

    started: ClassVar[list[list[str]]] = []

    def __init__(self, args: list[str], code: int | None = None, **kwargs: object) -> None:
        _FakePopen.started.append(list(args))
        self.code = code

    def wait(self, timeout: float | None = None) -> int:
        if self.code is None:
            raise subprocess.TimeoutExpired("rerun", timeout or 0)
        return self.code


@pytest.fixture
def fake_viewer(monkeypatch) -> list[list[str]]:
    _FakePopen.started = []
    monkeypatch.setattr(subprocess, "Popen", _FakePopen)
    return _FakePopen.started


def test_view_without_a_display_says_what_to_do_instead(
    recording, fake_viewer, monkeypatch, capsys
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert main(["view", str(recording)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("delta_sim: error: no display"), line
    assert f"view --web {recording}" in line and f"plot {recording}" in line, line
    assert fake_viewer == []  # nothing started that would fail after the prompt is back


def test_run_view_without_a_display_is_refused_before_the_run(
    tmp_path, fake_viewer, monkeypatch, capsys
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    scenario = ROOT / "scenarios" / "disturbance.yaml"
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--duration", "0.1", "--view"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("delta_sim: error: --view needs a display") and "view --web" in line
    assert not out.exists() and fake_viewer == []


def test_native_viewer_listens_on_localhost_unless_told_otherwise(
    recording, fake_viewer, monkeypatch
) -> None:
    monkeypatch.setenv("DISPLAY", ":99")
    assert main(["view", str(recording)]) == 0
    assert main(["view", str(recording), "--bind", "0.0.0.0"]) == 0
    first, second = fake_viewer
    assert first[first.index("--bind") + 1] == "127.0.0.1" and first[-1] == str(recording)
    assert second[second.index("--bind") + 1] == "0.0.0.0"
    assert Path(first[0]).name.startswith("rerun")  # the executable, not a Python wrapper


def test_a_viewer_that_fails_at_once_is_reported(recording, monkeypatch, capsys) -> None:
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(subprocess, "Popen", lambda args, **kw: _FakePopen(args, code=1))
    assert main(["view", str(recording)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert "exited at once (exit code 1)" in line, line


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on port (Linux)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.rsplit(":", 1)
            if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                found.add(address)
    return found


class _Served:
    """`python -m delta_sim view --web FILE` in a process of its own, and the URL it printed."""

    def __init__(self, recording: Path, port: int) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "delta_sim", "view", "--web", str(recording), "--port",
             str(port)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert self.proc.stdout is not None
        self.first = self.proc.stdout.readline()
        assert "open http://" in self.first, self.first + self.proc.stderr.read()
        self.url = self.first.split("open ", 1)[1].strip()

    def interrupt(self) -> tuple[int, str, str]:
        """Ctrl-C: the exit code and the rest of stdout and stderr."""
        self.proc.send_signal(signal.SIGINT)
        out, err = self.proc.communicate(timeout=30)
        return self.proc.returncode, out, err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def test_view_web_serves_the_file_on_localhost_and_stops_on_ctrl_c(recording) -> None:
    port = _free_port()
    served = _Served(recording, port)
    try:
        page = urllib.parse.urlsplit(served.url)
        assert page.hostname == "127.0.0.1" and page.port == port
        file_url = urllib.parse.parse_qs(page.query)["url"][0]
        assert urllib.parse.urlsplit(file_url).hostname == "127.0.0.1"
        with urllib.request.urlopen(file_url, timeout=30) as reply:
            assert reply.read() == recording.read_bytes()
            assert reply.headers["Access-Control-Allow-Origin"] == "*"
        for _ in range(60):  # the viewer's page
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as reply:
                    assert b"<html" in reply.read().lower()
                break
            except OSError:
                time.sleep(0.5)
        else:
            pytest.fail("the web viewer's page never answered")
        if sys.platform.startswith("linux"):
            loopback = {"0100007F", "0000000000000000FFFF00000100007F"}
            for p in (port, urllib.parse.urlsplit(file_url).port):
                assert _listening_addresses(int(p or 0)) <= loopback
                assert _listening_addresses(int(p or 0))
        code, out, err = served.interrupt()
    finally:
        served.kill()
    assert code == 0, err
    assert "stopped serving" in out and "Traceback" not in err, err
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=2):
        pass


def _ink_runs(png: bytes, rows: tuple[int, int] = (40, 60), gap: int = 12) -> list[tuple[int, int]]:
    """Horizontal runs of non-background pixels in a band of rows (x from, x to), runs closer
    than gap pixels merged: each tab of a tab bar is one run (its icon and label)."""
    from PIL import Image

    band = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)[rows[0] : rows[1]]
    background = np.median(band.reshape(-1, 3), axis=0)
    ink = np.flatnonzero((np.abs(band - background).sum(axis=2) > 60).any(axis=0))
    runs: list[list[int]] = []
    for x in ink:
        if runs and x - runs[-1][1] <= gap:
            runs[-1][1] = int(x)
        else:
            runs.append([int(x), int(x)])
    return [(a, b) for a, b in runs]


def shows_the_paper_tabs(png: bytes) -> bool:
    """Whether a 1600x1000 screenshot of Rerun's web viewer shows the blueprint's tab bar: in
    the band just under the top bar, exactly seven runs of ink from the left edge (no sources
    panel: the blueprint collapses it), wider for longer titles ("3D" the narrowest, the two
    26-character titles the widest). Rerun's automatic layout draws the sources panel there and
    each view's own title bar (15 runs and more); its loading screen, the panel alone."""
    runs = _ink_runs(png)
    if len(runs) != len(TABS) or runs[0][0] > 40:
        return False
    widths = [b - a for a, b in runs]
    lengths = [len(t) for t in TABS]
    return bool(
        widths.index(min(widths)) == lengths.index(min(lengths))
        and set(np.argsort(widths)[-2:]) == set(np.argsort(lengths)[-2:])
    )


def test_view_web_shows_the_paper_tabs_in_chromium(recording, tmp_path) -> None:
    """A real browser: headless Chromium loads the page `view --web` prints and, once the file
    is in, its screenshot shows the paper's tabs (the PNG is kept under
    DELTA_SIM_SCREENSHOTS when set, to look at)."""
    from tests.browser import chromium, screenshot

    if chromium() is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium); CI installs it")
    served = _Served(recording, _free_port())
    try:
        out = Path(os.environ.get("DELTA_SIM_SCREENSHOTS", tmp_path)) / "view_web.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        screenshot(served.url, out, wait_s=300, until=shows_the_paper_tabs)
        code, _, err = served.interrupt()
    finally:
        served.kill()
    assert shows_the_paper_tabs(out.read_bytes()), f"no tab bar of the paper's tabs in {out}"
    assert code == 0, err
