"""Small disks of their own for output tests: a tmpfs mounted for the test (root only; the tests
that need one are skipped elsewhere, with the reason), filled to an exact free space, or made
read-only. Root ignores a folder's permissions, so a read-only folder is a read-only mount."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

PAGE = 4096


@contextmanager
def small_disk(folder: Path, size: str = "6m") -> Iterator[Path]:
    """A tmpfs of `size` mounted at folder/disk, unmounted afterwards (pytest.skip if it
    cannot be mounted)."""
    mount_point = folder / "disk"
    mount_point.mkdir()
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount_point)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {proc.stderr.strip()}")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", "-l", str(mount_point)], check=False)


def free_bytes(folder: Path) -> int:
    st = os.statvfs(folder)
    return st.f_bavail * st.f_frsize


def fill_to(folder: Path, free: int) -> Path:
    """Leave exactly `free` bytes (a whole number of pages) on folder's device."""
    filler = folder / "filler"
    filler.write_bytes(b"")
    with open(filler, "wb") as fh:
        fh.write(b"\0" * (free_bytes(folder) - free))
    assert free_bytes(folder) == free
    return filler


@contextmanager
def read_only(mount_point: Path) -> Iterator[None]:
    """The tmpfs at mount_point remounted read-only for the block, then read-write again."""
    subprocess.run(["mount", "-o", "remount,ro", str(mount_point)], check=True)
    try:
        yield
    finally:
        subprocess.run(["mount", "-o", "remount,rw", str(mount_point)], check=True)
