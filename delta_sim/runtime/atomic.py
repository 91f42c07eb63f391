"""Verified atomic output files: a result on disk is either the earlier one or a complete new one.

Every output file is first written to a temporary file beside its final name (``stage``), then
flushed to the device (fsync) and verified (its size is what was written, and a format check
such as "the .rrd reads back" passes). Only then are the staged files renamed into place
(``commit``, several files in one go so a pair such as ``x.rrd`` + ``x.metrics.json`` is never
half replaced) and their folder fsynced, so the renames survive a power cut too. Any failure
while staging (OSError such as ENOSPC, a writer's RuntimeError, a failed check) removes the
temporary file, leaves the earlier files byte-identical and raises OutputError naming the file
and the cause.

The temporary files that exist at any moment are listed in ``_LIVE`` so an interrupt handler
(delta_sim.runtime.interrupts) can remove them before the process ends, and the files renamed
into place in ``_COMMITTED`` so that it can say whether results were already replaced: those
lists are the process-wide state here, and they are what a signal handler needs.
"""

from __future__ import annotations

import errno
import fcntl
import os
import signal
import tempfile
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "OutputError",
    "StagedFile",
    "commit",
    "committed",
    "discard_live",
    "stage",
    "stage_bytes",
    "stage_stream",
    "write_atomic",
    "write_bytes_atomic",
]

# Temporary files currently staged by this process (see the module docstring), and the files
# it has renamed into place (so an interrupt can say that results were replaced).
_LIVE: set[Path] = set()
_COMMITTED: list[Path] = []
_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class OutputError(OSError):
    """An output file cannot be written; the message names the file and the cause."""


@dataclass
class StagedFile:
    """A complete, fsynced and verified temporary file waiting to be renamed onto path."""

    path: Path
    tmp: Path

    def discard(self) -> None:
        """Remove the temporary file (the file at path is untouched)."""
        _unlink(self.tmp)


def _unlink(tmp: Path) -> None:
    with suppress(OSError):
        tmp.unlink(missing_ok=True)
    _LIVE.discard(tmp)


def committed() -> list[Path]:
    """The files this process has renamed into place so far, in order."""
    return list(_COMMITTED)


def discard_live() -> None:
    """Remove every temporary file this process has staged and not committed (for a signal
    handler that is about to end the process)."""
    for tmp in list(_LIVE):
        _unlink(tmp)


def _cause(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        return exc.strerror or os.strerror(exc.errno)
    return str(exc) or type(exc).__name__


def _free_bytes(folder: Path) -> int | None:
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _fsync_file(path: Path) -> int:
    """fsync path; returns its size in bytes."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
        return os.fstat(fd).st_size
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    except OSError as exc:  # some file systems cannot fsync a directory; nothing to gain there
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def _permissions(tmp: Path) -> None:
    """Give the temporary file the mode a plain open() would (0o666 minus the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)


def stage(
    path: Path,
    write: Callable[[Path], int | None],
    verify: Callable[[Path], None] | None = None,
) -> StagedFile:
    """Write path's new content to a temporary file beside it, fsync and verify it.

    write(tmp) writes the whole file at tmp and may return the number of bytes it wrote
    (checked against the size on disk). verify(tmp), if given, raises (any exception) when the
    file is not what it should be. Raises OutputError naming path and the cause; the
    temporary file is then gone and path untouched.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    _LIVE.add(tmp)
    try:
        written = write(tmp)
        if not tmp.is_file():
            raise OSError(errno.EIO, "the writer produced no file")
        _permissions(tmp)
        size = _fsync_file(tmp)
        if written is not None and size != written:
            raise OSError(errno.EIO, f"{size} bytes on disk instead of the {written} written")
        if verify is not None:
            verify(tmp)
    except (OSError, RuntimeError) as exc:
        hint = _full_hint(path)  # before the temporary file frees its space
        _unlink(tmp)
        raise OutputError(f"cannot write {path}: {_cause(exc)}{hint}") from None
    except BaseException:
        _unlink(tmp)
        raise
    return StagedFile(path, tmp)


def _full_hint(path: Path) -> str:
    free = _free_bytes(path.parent)
    if free is not None and free < 1 << 20:
        return f" ({free} bytes free on its device)"
    return ""


class _Drain(threading.Thread):
    """Copies everything written into a named pipe to a file with os.write, counting bytes.

    The first OSError (ENOSPC, EIO, ...) is kept and the rest of the stream is read and
    dropped, so the producer on the other end never blocks and never sees the error.
    """

    def __init__(self, fifo: Path, fd: int) -> None:
        super().__init__(name="delta_sim-output-drain", daemon=True)
        self.fifo, self.fd = fifo, fd
        self.written = 0
        self.error: OSError | None = None

    def run(self) -> None:
        with open(self.fifo, "rb", buffering=0) as src:
            with suppress(OSError, AttributeError):  # fewer, larger reads: less GIL hand-off
                fcntl.fcntl(src.fileno(), fcntl.F_SETPIPE_SZ, 1 << 20)
            while block := src.read(1 << 23):
                if self.error is not None:
                    continue
                try:
                    view = memoryview(block)
                    while view:
                        n = os.write(self.fd, view)
                        view = view[n:]
                        self.written += n
                except OSError as exc:
                    self.error = exc

    def finish(self, timeout: float) -> None:
        """Wait for the end of the stream; unblocks the reader if no producer ever opened it."""
        with suppress(OSError):
            os.close(os.open(self.fifo, os.O_WRONLY | os.O_NONBLOCK))
        self.join(timeout)
        if self.is_alive():
            raise OSError(errno.ETIMEDOUT, "the writer did not finish its stream")


def stage_stream(
    path: Path,
    produce: Callable[[Path], None],
    verify: Callable[[Path], None] | None = None,
    timeout: float = 600.0,
) -> StagedFile:
    """stage() for a writer that only takes a file name (e.g. rerun's file sink).

    produce(name) writes the whole file to name, which is a named pipe: this module copies
    the stream into the temporary file itself, so a full disk is an OSError here, with the
    exact byte count, and never an error path of the producer's (rerun-sdk 0.41 can hang in
    ``save`` when its file writer hits ENOSPC). timeout (s): how long to wait for the stream to
    end once produce has returned.
    """

    def write(tmp: Path) -> int:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            with tempfile.TemporaryDirectory(prefix="delta_sim-") as folder:
                fifo = Path(folder) / "stream"
                os.mkfifo(fifo, 0o600)
                drain = _Drain(fifo, fd)
                drain.start()
                try:
                    produce(fifo)
                finally:
                    drain.finish(timeout)
        finally:
            os.close(fd)
        if drain.error is not None:
            raise drain.error
        return drain.written

    return stage(path, write, verify)


def _write_bytes(tmp: Path, data: bytes) -> int:
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
    finally:
        os.close(fd)
    return len(data)


def stage_bytes(path: Path, data: bytes) -> StagedFile:
    """stage() for content already in memory; verified by reading it back."""

    def verify(tmp: Path) -> None:
        if tmp.read_bytes() != data:
            raise OSError(errno.EIO, "the file read back differs from what was written")

    return stage(path, lambda tmp: _write_bytes(tmp, data), verify)


@contextmanager
def _signals_blocked() -> Iterator[None]:
    """Defer SIGINT and SIGTERM while files are renamed, so a set is never half replaced."""
    can_block = hasattr(signal, "pthread_sigmask")
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS) if can_block else None
    try:
        yield
    finally:
        if can_block and old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def commit(files: Sequence[StagedFile]) -> None:
    """Rename every staged file onto its path, then fsync their folders.

    Signals are deferred during the renames (they are delivered right after). On failure the
    files not yet renamed are discarded and OutputError is raised.
    """
    done = 0
    try:
        with _signals_blocked():
            for f in files:
                os.replace(f.tmp, f.path)
                _LIVE.discard(f.tmp)
                _COMMITTED.append(f.path)
                done += 1
        for folder in dict.fromkeys(f.path.parent for f in files):
            _fsync_dir(folder)
    except OSError as exc:
        failed = files[min(done, len(files) - 1)].path
        for f in files[done:]:
            f.discard()
        raise OutputError(f"cannot write {failed}: {_cause(exc)}") from None


def write_atomic(
    path: Path,
    write: Callable[[Path], int | None],
    verify: Callable[[Path], None] | None = None,
) -> Path:
    """Stage one file (see stage) and commit it; returns path."""
    commit([stage(path, write, verify)])
    return Path(path)


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write data to path atomically, verified; returns path."""
    commit([stage_bytes(path, data)])
    return Path(path)
