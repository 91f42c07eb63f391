"""Verified atomic output: a full disk or a failing writer never replaces a good result.

The real test mounts a small tmpfs (the tests run as root on the project's machines; elsewhere
they are skipped with the reason) and fills it so that the second run's write fails at several
points of the .rrd and at the .metrics.json; the earlier files must come out byte-identical,
no temporary file may be left, and the command must exit 4 naming the file and the cause.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from delta_sim.cli.main import main
from delta_sim.experiment import runner as experiment
from delta_sim.recording import read_recording
from delta_sim.runtime import atomic
from tests import disks

ROOT = Path(__file__).parent.parent
SCENARIO = ROOT / "scenarios" / "faults.yaml"
PAGE = disks.PAGE


def test_failing_writer_keeps_the_earlier_file_and_leaves_no_temporary(tmp_path) -> None:
    target = tmp_path / "result.json"
    target.write_bytes(b"earlier")

    def write(tmp: Path) -> int:
        tmp.write_bytes(b"half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(atomic.OutputError, match=r"cannot write .*result.json: No space left"):
        atomic.write_atomic(target, write)
    assert target.read_bytes() == b"earlier"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_a_short_file_or_a_failed_check_is_never_renamed_into_place(tmp_path) -> None:
    target = tmp_path / "x.bin"
    target.write_bytes(b"earlier")
    with pytest.raises(atomic.OutputError, match="3 bytes on disk instead of the 10 written"):
        atomic.write_atomic(target, lambda tmp: tmp.write_bytes(b"abc") and 10)

    def bad(tmp: Path) -> None:
        raise OSError(errno.EIO, "footer missing")

    with pytest.raises(atomic.OutputError, match="footer missing"):
        atomic.write_atomic(target, lambda tmp: tmp.write_bytes(b"abc"), bad)
    assert target.read_bytes() == b"earlier"
    assert [p.name for p in tmp_path.iterdir()] == ["x.bin"]
    atomic.write_bytes_atomic(target, b"new")
    assert target.read_bytes() == b"new"


def test_staged_files_are_listed_until_committed_so_an_interrupt_can_remove_them(
    tmp_path,
) -> None:
    staged = atomic.stage_bytes(tmp_path / "a.json", b"{}")
    assert staged.tmp.is_file() and staged.tmp.parent == tmp_path
    atomic.discard_live()
    assert not staged.tmp.exists() and not (tmp_path / "a.json").exists()
    staged = atomic.stage_bytes(tmp_path / "a.json", b"{}")
    atomic.commit([staged])
    atomic.discard_live()
    assert (tmp_path / "a.json").read_bytes() == b"{}"


@pytest.fixture
def small_disk(tmp_path) -> Iterator[Path]:
    """A 6 MiB tmpfs of its own, unmounted afterwards."""
    with disks.small_disk(tmp_path) as mount_point:
        yield mount_point


_fill_to = disks.fill_to


def _check_failed_write(
    err: str, rrd: Path, js: Path, before: tuple[bytes, bytes], out: Path
) -> str:
    """The one-line error of a failed write, after checking the earlier files are untouched."""
    line = err.strip().splitlines()[-1]
    assert line.startswith("delta_sim: error: cannot write "), err
    assert str(rrd) in line or str(js) in line, line
    assert "No space left on device" in line or "full" in line or "shut down" in line, line
    assert (rrd.read_bytes(), js.read_bytes()) == before
    assert sorted(p.name for p in out.iterdir()) == [js.name, rrd.name]
    return line


def test_a_full_disk_at_any_point_of_the_write_exits_4_and_keeps_earlier_files(
    small_disk, capsys, monkeypatch
) -> None:
    out = small_disk / "runs"
    args = ["run", str(SCENARIO), "--out", str(out), "--duration", "0.3", "--no-progress"]
    assert main(args) == 0
    rrd, js = out / "faults.rrd", out / "faults.metrics.json"
    before = rrd.read_bytes(), js.read_bytes()
    rrd_pages = -(-len(before[0]) // PAGE)
    capsys.readouterr()
    # Free space at which the second write runs out: none, and inside the .rrd (several points).
    cases = [0, PAGE, *(int(f * rrd_pages) * PAGE for f in (0.1, 0.3, 0.6, 0.9))]
    for free in cases:
        filler = _fill_to(small_disk, free)
        assert main(args) == 4, free
        _check_failed_write(capsys.readouterr().err, rrd, js, before, out)
        filler.unlink()
    # Room for the .rrd but not the .metrics.json: the disk fills once the .rrd is staged. (A new
    # .rrd is not the same size as the first, new recording id and times compressed, so a free
    # space chosen in advance from the first file's size cannot hit this case reliably.)
    stage_metrics = experiment.stage_bytes

    def fill_then_stage(path: Path, data: bytes) -> atomic.StagedFile:
        _fill_to(small_disk, 0)
        return stage_metrics(path, data)

    monkeypatch.setattr(experiment, "stage_bytes", fill_then_stage)
    assert main(args) == 4
    line = _check_failed_write(capsys.readouterr().err, rrd, js, before, out)
    assert str(js) in line, line
    (small_disk / "filler").unlink()
    monkeypatch.undo()
    assert read_recording(rrd).runs.keys() == {"pd", "pid"}
    # With room again the same command replaces both files.
    assert main(args) == 0
    assert rrd.read_bytes() != before[0]
