"""Ctrl-C and SIGTERM at any instant: a one-line message, exit 130 (SIGINT) or 143 (SIGTERM).

Installed by ``python -m delta_sim`` before anything heavy is imported (see delta_sim/__init__.py
and __main__.py), so an interrupt during the imports of mujoco, rerun and numpy, the model
compilation, the simulation or the writing ends the command the same way: no traceback, no
``ImportError: initialization failed`` from inside an extension module, and no signal lost.

The handler does not raise into whatever is running (an exception inside an extension's
initialisation or a rerun call is what turned interrupts into tracebacks). It removes the temporary
files staged by delta_sim.runtime.atomic (earlier results are only ever replaced by a rename, which
atomic.commit performs with these signals blocked), writes one line to stderr and ends the process
with os._exit. Only the standard library is imported here.

Code that handles an interrupt itself (a study keeps its finished rows and says how to resume)
runs inside ``raising()``: there SIGINT and SIGTERM raise KeyboardInterrupt in the main thread,
as Python's default SIGINT handler does, and the signal received is kept for the exit code.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType

__all__ = ["EXIT_SIGINT", "EXIT_SIGTERM", "Caught", "finished", "install", "raising"]

EXIT_SIGINT = 128 + signal.SIGINT  # 130
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143


def _handler(signum: int, frame: FrameType | None) -> None:
    # getattr: the signal may come while atomic itself is being imported (in sys.modules,
    # its functions not yet defined); an AttributeError here ended a command as an internal
    # error (exit 70) instead of an interrupt.
    atomic = sys.modules.get("delta_sim.runtime.atomic")
    discard = getattr(atomic, "discard_live", None)
    committed = getattr(atomic, "committed", None)
    written = []
    if discard is not None and committed is not None:
        discard()
        written = committed()
    name = "SIGTERM" if signum == signal.SIGTERM else "SIGINT"
    if written:  # results replaced already (each file whole: old or new, never a mix)
        what = (
            f"interrupted ({name}) after writing {len(written)} new files (the last "
            f"{written[-1]}); the others are unchanged"
        )
    else:
        what = f"interrupted ({name}); earlier results are unchanged"
    try:
        os.write(2, f"delta_sim: {what}\n".encode())
    finally:
        os._exit(128 + signum)


def finished() -> None:
    """The command has done its work: SIGINT and SIGTERM are ignored from now on.

    Python puts the default disposition back for its own handlers while the interpreter shuts
    down, so a signal in that last instant killed a command whose files were all written (exit
    -15 and no message); an ignored signal is left ignored, and the command's exit code
    stands."""
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)


def install() -> None:
    """Make SIGINT and SIGTERM end the process cleanly (idempotent; main thread only).

    Called only by the command line. It also sets MUJOCO_GL=disable unless the user set it:
    the command line never renders with MuJoCo, and MuJoCo's default OpenGL probe imports glfw,
    which starts a child Python to read the GLFW version; interrupted at that moment, the
    child outlived us and printed a BrokenPipeError traceback onto our stderr.
    """
    os.environ.setdefault("MUJOCO_GL", "disable")
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)


@dataclass
class Caught:
    """The signal that interrupted a raising() block (None while none has)."""

    signum: int | None = None

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT (also when none was caught), 143 for SIGTERM."""
        return 128 + (signal.SIGINT if self.signum is None else self.signum)


@contextmanager
def raising() -> Iterator[Caught]:
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt (main thread only; from
    another thread the handlers are left as they are); the earlier handlers are back after it."""
    caught = Caught()
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        caught.signum = signum
        raise KeyboardInterrupt

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in old:
        signal.signal(s, handler)
    try:
        yield caught
    finally:
        for s, previous in old.items():
            signal.signal(s, previous)
