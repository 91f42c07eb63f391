"""Open a recording in the Rerun viewer: the native one on a desktop, or the web one in a browser.

Both run the `rerun` executable that rerun-sdk ships (rerun_cli/rerun, found directly: the
`rerun` console script is a Python wrapper whose child would outlive a signal sent to it).

- Native (open_viewer): needs a display. Without one (no DISPLAY or WAYLAND_DISPLAY on Linux)
  it is refused at once with what to do instead, rather than started and left to fail with a
  Rust error after the prompt is back. It listens for SDK connections on 127.0.0.1 only (Rerun's
  own default is every interface) unless told otherwise.
- Web (serve_web): Rerun's web viewer on 127.0.0.1 (again not Rerun's default, 0.0.0.0), and
  the file itself from a small HTTP server of ours on the same address, which the page loads
  by its ``?url=``. The file goes to the page as it is, blueprint included; the viewer's gRPC
  proxy (``rerun --serve-web FILE``) is not used, so no gRPC port is opened at all.
"""

from __future__ import annotations

import http.server
import importlib.util
import os
import shutil
import subprocess
import sys
import threading
import urllib.parse
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "LOCALHOST",
    "ViewerError",
    "WebViewer",
    "has_display",
    "open_viewer",
    "rerun_executable",
    "serve_web",
]

LOCALHOST = "127.0.0.1"
"""The address the viewers listen on unless the user asks for another."""
WEB_PORT = 9090
"""Rerun's default port of its web viewer (HTTP)."""
STARTUP_S = 2.0
"""How long a viewer that fails at once (no display, a port taken) takes to say so."""


class ViewerError(RuntimeError):
    """The viewer cannot be started here: the message says why and what to do instead."""


def has_display(env: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a native window can open: always on macOS and Windows; elsewhere when an X11
    (DISPLAY) or Wayland (WAYLAND_DISPLAY) display is set."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win")):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def rerun_executable() -> str:
    """The path of the rerun executable that rerun-sdk ships (else `rerun` on PATH)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        suffix = ".exe" if sys.platform.startswith("win") else ""
        exe = Path(spec.origin).parent / f"rerun{suffix}"
        if exe.is_file():
            return str(exe)
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("the rerun executable is not installed (pip install rerun-sdk)")
    return found


def _exited_at_once(proc: subprocess.Popen[bytes], what: str, wait_s: float) -> None:
    """ViewerError when proc ends within wait_s (its own message is above ours, on stderr)."""
    try:
        code = proc.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        return
    raise ViewerError(f"the {what} exited at once (exit code {code}); see its message above")


def open_viewer(
    path: Path,
    bind: str = LOCALHOST,
    *,
    env: Mapping[str, str] | None = None,
    startup_s: float = STARTUP_S,
) -> subprocess.Popen[bytes]:
    """Open the recording in Rerun's native viewer, a separate process left running; returns it.

    bind: the address its server for SDK connections listens on (Rerun's default is every
    interface). Raises ViewerError without starting anything when there is no display, and
    when the viewer exits within startup_s seconds (it says why on stderr); FileNotFoundError
    when path is no file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    if not has_display(env):
        raise ViewerError(
            "no display for Rerun's native viewer (neither DISPLAY nor WAYLAND_DISPLAY is set): "
            f"serve it to a browser with `python -m delta_sim view --web {path}`, or render "
            f"the figures with `python -m delta_sim plot {path}`"
        )
    proc = subprocess.Popen([rerun_executable(), "--bind", bind, str(path)])
    _exited_at_once(proc, "Rerun viewer", startup_s)
    return proc


def _file_handler(path: Path, name: str) -> type[http.server.BaseHTTPRequestHandler]:
    """A request handler that serves path at /name (and nothing else), readable from any
    origin: the web viewer's page comes from another port than the file."""

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if urllib.parse.urlsplit(self.path).path != f"/{name}":
                self.send_error(404, "only the recording is served here")
                return
            try:
                data = path.read_bytes()
            except OSError as exc:
                self.send_error(500, f"cannot read the recording: {exc.strerror or exc}")
                return
            self.send_response(200)
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Access-Control-Allow-Origin", "*")
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, format: str, *args: object) -> None:
            """Quiet: the terminal shows the URL and how to stop, not each request."""

    return Handler


@dataclass
class WebViewer:
    """A running web viewer: the URL to open, and stop() to end it (idempotent)."""

    url: str
    process: subprocess.Popen[bytes]
    server: http.server.ThreadingHTTPServer

    def stop(self) -> None:
        """End the viewer process and the file server, waiting for both."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.server.shutdown()
        self.server.server_close()

    def wait(self) -> int:
        """Block until the viewer process ends; its exit code (Ctrl-C: KeyboardInterrupt)."""
        return self.process.wait()


def serve_web(
    path: Path, bind: str = LOCALHOST, port: int = WEB_PORT, *, startup_s: float = STARTUP_S
) -> WebViewer:
    """Serve the recording in Rerun's web viewer on bind:port; returns the running viewer.

    The file is served from bind on a free port; the page at the returned URL loads it. Raises
    ViewerError when the viewer exits within startup_s seconds (e.g. the port is taken: it says
    so on stderr), OSError when the file server cannot listen on bind.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    name = urllib.parse.quote(path.name)
    handler = _file_handler(path, path.name)
    server = http.server.ThreadingHTTPServer((bind, 0), handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, name="delta_sim-rrd-http", daemon=True).start()
    host = f"[{bind}]" if ":" in bind else bind
    file_url = f"http://{host}:{server.server_address[1]}/{name}"
    try:
        proc = subprocess.Popen(
            [
                rerun_executable(),
                "--serve-web",
                "--bind",
                bind,
                "--web-viewer-port",
                str(port),
                file_url,
            ],
            stdout=subprocess.DEVNULL,
            env={**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "warn")},
            # Its own session: Ctrl-C reaches only us, and we stop it (stop()).
            start_new_session=True,
        )
        viewer = WebViewer(
            url=f"http://{host}:{port}/?url={urllib.parse.quote(file_url, safe='')}",
            process=proc,
            server=server,
        )
        try:
            _exited_at_once(proc, "Rerun web viewer", startup_s)
        except ViewerError:
            viewer.stop()
            raise
        return viewer
    except BaseException:
        if server.socket.fileno() >= 0:
            server.shutdown()
            server.server_close()
        raise
