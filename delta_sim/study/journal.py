"""Append-only JSON-lines journals as a kill, a crash or a user leaves them.

A study appends to three such files: NAME.rows.jsonl (delta_sim.study.tasks.RowJournal), the
Optuna journal of a tune study (JournalFileBackend, one JSON object per line) and a suite's
best-run cache. Each record is written in one piece, so a SIGKILL or a power cut can damage
only the END of such a file: its last line cut part-way (no newline), or followed by zeros a
crashed file system gave back. scan() reads a journal and tells the two kinds of damage apart:

- the last line is incomplete: a JSON object whose newline is missing is repaired (the
  newline added), anything else is dropped (the file is truncated before it); either way one
  line says so (Repair.note) and the journal is whole again;
- any other line that is not a JSON value (or not UTF-8) cannot come from a kill: the journal
  is refused with a StudyError naming the file and the line, and how to start afresh.

The file is only changed by apply() (the caller decides when, e.g. after checking the header).
Optuna's own reader skips an incomplete last line, but its next append then glues a record to
it, and the line after that makes every later read raise JSONDecodeError: prepare_optuna()
repairs the journal before Optuna opens it, and removes the lock a kill left behind (Optuna
would wait 30 s before breaking it). The caller holds the study's row-journal lock (lock()),
so no other delta_sim process can be using that lock at the time.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import sys
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from delta_sim.runtime.atomic import OutputError
from delta_sim.study.schema import StudyError

__all__ = [
    "AFRESH",
    "Repair",
    "damaged",
    "lock",
    "note",
    "prepare_optuna",
    "scan",
]

AFRESH = "start afresh with --restart (or use another --out)"


def note(message: str) -> None:
    """Say one thing the user should know about their files, in one line on stderr."""
    print(f"delta_sim: warning: {message}", file=sys.stderr)


def damaged(path: Path, line: int, reason: str) -> StudyError:
    """The error for a journal damaged where no kill can have damaged it."""
    return StudyError(
        f"{path} line {line} is damaged ({reason}); a kill or a crash only ever cuts a "
        f"journal's last line, so the file was changed otherwise: restore or delete that "
        f"line, or {AFRESH}"
    )


@dataclass
class Repair:
    """What scan() found wrong at a journal's end: keep `size` bytes, then add `suffix`
    (a missing newline) or nothing (the incomplete last line is dropped)."""

    path: Path
    line: int
    size: int
    suffix: bytes
    dropped: int

    @property
    def note(self) -> str:
        """The one line that tells the user what was done."""
        if self.suffix:
            return (
                f"{self.path}: its last line {self.line} was cut by a kill or a crash just "
                "before its newline; completed with it"
            )
        return (
            f"{self.path}: its last line {self.line} was cut by a kill or a crash while it was "
            f"written; dropped it ({self.dropped} bytes), what it held is done again"
        )

    def apply(self, f: IO[bytes]) -> None:
        """Make the journal open as f (binary, writable) whole again, on disk (fsynced)."""
        f.flush()
        os.ftruncate(f.fileno(), self.size)
        if self.suffix:
            os.lseek(f.fileno(), 0, os.SEEK_END)
            os.write(f.fileno(), self.suffix)
        os.fsync(f.fileno())


def _decode(raw: bytes) -> tuple[Any, str | None]:
    """The JSON value of one line, or the reason it has none."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return None, "not UTF-8"
    if not text.strip():
        return None, "an empty line"
    try:
        return json.loads(text), None
    except json.JSONDecodeError as exc:
        return None, f"not JSON: {exc.msg} at column {exc.colno}"


def scan(f: IO[bytes], path: Path) -> Generator[tuple[int, Any], None, Repair | None]:
    """(line number, value) of every whole line of the journal open as f, from its start.

    The generator's return value (StopIteration.value, see read()) is the Repair the
    journal's last line needs, or None. Raises StudyError (damaged) for a bad line that is
    not the last one."""
    f.seek(0)
    offset = 0
    bad: tuple[int, int, bytes, Any, str] | None = None  # line, start, bytes, value, reason
    for line, raw in enumerate(f, start=1):
        if bad is not None:
            raise damaged(path, bad[0], bad[4])
        start, offset = offset, offset + len(raw)
        complete = raw.endswith(b"\n")
        value, reason = _decode(raw if complete else raw.rstrip(b"\0"))
        if reason is None and complete:
            yield line, value
        else:
            bad = (line, start, raw, value, reason or "no newline")
    if bad is None:
        return None
    number, start, raw, value, reason = bad
    if reason == "no newline" and isinstance(value, dict):  # whole but for its newline
        yield number, value
        return Repair(path, number, start + len(raw.rstrip(b"\0")), b"\n", 0)
    return Repair(path, number, start, b"", len(raw))


def read(f: IO[bytes], path: Path) -> tuple[list[tuple[int, Any]], Repair | None]:
    """Every whole line of the journal open as f and the repair its end needs (see scan)."""
    entries: list[tuple[int, Any]] = []
    lines = scan(f, path)
    while True:
        try:
            entries.append(next(lines))
        except StopIteration as stop:
            return entries, stop.value


def lock(fd: int, path: Path) -> None:
    """Hold the journal open as fd for this process alone (released when the process ends or
    closes any descriptor of the file); OutputError if another process, another delta_sim
    study, holds it.

    A POSIX record lock (lockf), not flock: the study's worker processes are forked and must
    not inherit it, or a worker that outlives a killed study would block its resume."""
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EACCES, errno.EAGAIN):
            raise OutputError(
                f"{path} is being written by another delta_sim process (the same study with "
                "the same --out is running): wait for it to end, or use another --out"
            ) from None
        if exc.errno not in (errno.ENOLCK, errno.EINVAL, errno.EOPNOTSUPP):
            raise  # else a file system without locks: run unlocked, as before


# Optuna's journal: the record of a trial's state change (JournalOperation.SET_TRIAL_STATE_VALUES)
# and the state of a finished trial with a value (TrialState.COMPLETE).
_SET_TRIAL_STATE, _COMPLETE = 6, 1


def prepare_optuna(path: Path) -> int:
    """Make the Optuna journal at path safe to open: its incomplete last line repaired or
    dropped (one line says so), a lock left by a kill removed (one line says so); StudyError
    naming the line if it is damaged anywhere else. Returns how many trials it records as
    complete (0 for a missing file)."""
    stale = Path(f"{path}.lock")
    if stale.is_symlink() or stale.exists():
        try:
            stale.unlink()
        except OSError as exc:
            raise OutputError(f"cannot remove the stale lock {stale}: {exc.strerror}") from None
        note(f"{stale}: removed the lock a killed study left on its Optuna journal")
    if not path.exists():
        return 0
    try:
        with path.open("r+b") as f:
            entries, repair = read(f, path)
            if repair is not None:
                repair.apply(f)
                note(repair.note)
    except OSError as exc:
        raise OutputError(f"cannot repair {path}: {exc.strerror or exc}") from None
    return sum(
        isinstance(e, dict) and e.get("op_code") == _SET_TRIAL_STATE and e.get("state") == _COMPLETE
        for _, e in entries
    )
