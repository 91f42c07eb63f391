"""Screenshots of a web page in headless Chromium, for the tests of `view --web`.

Chromium's ``--screenshot`` with ``--virtual-time-budget`` shoots Rerun's web viewer while it
still says "Loading Application Bundle": compiling the viewer's WebAssembly takes real seconds
that virtual time does not wait for. So the page is driven over the DevTools protocol instead,
on the pipe Chromium opens with ``--remote-debugging-pipe`` (file descriptors 3 and 4, one
JSON message per NUL-terminated record; the standard library is enough): load the page, wait
real time, capture. Outside hosts are mapped away (the page links web fonts) and Chromium runs
with a fresh profile and without its background services.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["chromium", "screenshot"]


def chromium() -> str | None:
    """The Chromium executable (Debian's package `chromium`), or None when none is installed."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class _Pipe:
    """The DevTools protocol over Chromium's debugging pipe: commands and their replies."""

    def __init__(self, write_fd: int, read_fd: int) -> None:
        self.write_fd, self.read_fd = write_fd, read_fd
        self.next_id, self.buffer = 0, b""

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        """Send one command and return its result (events before the reply are dropped)."""
        self.next_id += 1
        message: dict[str, Any] = {"id": self.next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self.write_fd, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self.buffer:
                data = os.read(self.read_fd, 1 << 20)
                if not data:
                    raise RuntimeError(f"Chromium closed its debugging pipe during {method}")
                self.buffer += data
            record, self.buffer = self.buffer.split(b"\0", 1)
            reply = json.loads(record)
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return dict(reply.get("result", {}))


def screenshot(
    url: str,
    out: Path,
    wait_s: float = 40.0,
    size: tuple[int, int] = (1600, 1000),
    until: Callable[[bytes], bool] | None = None,
    every_s: float = 10.0,
) -> Path:
    """Load url in headless Chromium and write a PNG of it to out: after wait_s seconds of real
    time, or, given until, as soon as until(png bytes) holds for a shot taken every every_s
    seconds (the last shot when wait_s passes first)."""
    exe = chromium()
    if exe is None:
        raise FileNotFoundError("Chromium is not installed")
    # Our ends: we write commands to w_cmd, read replies from r_out; Chromium reads fd 3 and
    # writes fd 4.
    r_cmd, w_cmd = os.pipe()
    r_out, w_out = os.pipe()
    with tempfile.TemporaryDirectory(prefix="delta_sim_chromium_") as profile:
        args = [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            # The page is never on screen: keep its timers and frames running all the same.
            "--disable-background-timer-throttling",
            "--disable-renderer-backgrounding",
            "--disable-backgrounding-occluded-windows",
            f"--user-data-dir={profile}",
            f"--window-size={size[0]},{size[1]}",
            "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
            "--remote-debugging-pipe",
            "--enable-logging=stderr",
            "about:blank",
        ]

        def child_fds() -> None:
            # Above 9 first, so neither end is overwritten when it already is fd 3 or 4.
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (r_cmd, w_out)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        # close_fds=False: it would close fds 3 and 4 after preexec_fn; every other fd of
        # ours is non-inheritable (PEP 446), so nothing else leaks into Chromium.
        proc = subprocess.Popen(
            args,
            stdout=subprocess.DEVNULL,
            stderr=open(os.environ.get("DELTA_SIM_CHROMIUM_LOG", os.devnull), "ab"),  # noqa: SIM115
            preexec_fn=child_fds,
            close_fds=False,
        )
        os.close(r_cmd)
        os.close(w_out)
        try:
            pipe = _Pipe(w_cmd, r_out)
            targets = pipe.call("Target.getTargets")["targetInfos"]
            page = next(t["targetId"] for t in targets if t["type"] == "page")
            session = pipe.call("Target.attachToTarget", targetId=page, flatten=True)["sessionId"]
            pipe.call(
                "Emulation.setDeviceMetricsOverride",
                session,
                width=size[0],
                height=size[1],
                deviceScaleFactor=1,
                mobile=False,
            )
            pipe.call("Emulation.setFocusEmulationEnabled", session, enabled=True)
            pipe.call("Page.enable", session)
            pipe.call("Page.bringToFront", session)
            pipe.call("Page.navigate", session, url=url)
            start = time.monotonic()
            while True:
                left = wait_s - (time.monotonic() - start)
                time.sleep(max(0.0, left if until is None else min(every_s, left)))
                data = pipe.call("Page.captureScreenshot", session, format="png")["data"]
                png = base64.b64decode(data)
                if until is None or until(png) or time.monotonic() - start >= wait_s:
                    out = Path(out)
                    out.write_bytes(png)
                    return out
        finally:
            os.close(w_cmd)
            os.close(r_out)
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
