"""Every command that writes (run, run --plot, plot, study, study --record, workspace) under an
--out it cannot write: a file, a read-only folder, a full disk. Each exits 4 with one line
naming what could not be written, and the results of an earlier run are byte-identical after
it; with room again the same command succeeds. The disks are small tmpfs mounts of their own
(tests/disks.py: root only, skipped elsewhere)."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml

from delta_sim.cli.main import main
from tests import disks

ROOT = Path(__file__).parent.parent
SCENARIO = str(ROOT / "scenarios" / "faults.yaml")
BASE = str(ROOT / "scenarios" / "disturbance.yaml")


def _study(folder: Path) -> Path:
    data = {
        "name": "of",
        "scenario": BASE,
        "set": {"duration": 0.1, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd", "pid"],
        "grid": {"disturbances[0].magnitude[*]": [0.0, 1.0, 2.0]},
        "runs_per_task": 2,
    }
    path = folder / "of.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _commands(home: Path) -> dict[str, Callable[[Path], list[str]]]:
    """Command name -> its arguments for an output folder (inputs live in home)."""
    study = _study(home)
    return {
        "run": lambda out: ["run", SCENARIO, "--out", str(out), "--duration", "0.2",
                            "--no-progress"],
        "run --plot": lambda out: ["run", SCENARIO, "--out", str(out), "--duration", "0.2",
                                   "--no-progress", "--plot"],
        "plot": lambda out: ["plot", str(home / "input" / "faults.rrd"), "--out", str(out),
                             "--only", "fig8", "iae"],
        "study": lambda out: ["study", str(study), "--out", str(out), "--workers", "1",
                              "--no-progress"],
        "study --record": lambda out: ["study", str(study), "--out", str(out), "--workers", "1",
                                       "--no-progress", "--record", "best"],
        "workspace": lambda out: ["workspace", "--grid", "8", "8", "4", "--out", str(out),
                                  "--no-progress"],
    }  # fmt: skip


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("inputs")
    args = ["run", SCENARIO, "--out", str(folder / "input"), "--duration", "0.2", "--no-progress"]
    assert main(args) == 0
    return folder


COMMANDS = ["run", "run --plot", "plot", "study", "study --record", "workspace"]


def _files(folder: Path) -> dict[str, bytes]:
    """Every file under folder (names relative to it) with its bytes; a study summary without
    its `timing` block, which describes the invocation that wrote it (wall time, runs it
    simulated) rather than the results: a failed attempt whose results equal those on disk may
    leave the summary rewritten with its own timing, and that is not a mix of results."""
    if not folder.is_dir():
        return {}
    out = {}
    for p in sorted(folder.rglob("*")):
        if not p.is_file() or p.name == "filler":
            continue
        data = p.read_bytes()
        if p.name.endswith(".summary.json"):
            summary = json.loads(data)
            summary.pop("timing", None)
            data = json.dumps(summary, sort_keys=True).encode()
        out[str(p.relative_to(folder))] = data
    return out


def _one_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("delta_sim: ")]
    errors = [line for line in lines if line.startswith("delta_sim: error: ")]
    assert len(errors) == 1 and "Traceback" not in err, err
    return errors[0]


@pytest.mark.parametrize("command", COMMANDS)
def test_an_out_that_is_a_file_exits_4(command, home, tmp_path, capsys) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("mine")
    for out in (blocker, blocker / "sub"):
        capsys.readouterr()
        assert main(_commands(home)[command](out)) == 4, command
        line = _one_error(capsys.readouterr().err)
        assert str(blocker) in line, line
    assert blocker.read_text() == "mine"


@pytest.fixture
def disk(tmp_path) -> Iterator[Path]:
    with disks.small_disk(tmp_path, "16m") as mount_point:
        yield mount_point


@pytest.mark.parametrize("command", COMMANDS)
def test_a_read_only_out_exits_4_and_keeps_the_earlier_results(command, home, disk, capsys) -> None:
    args = _commands(home)[command](disk / "out")
    assert main(args) == 0, capsys.readouterr().err
    before = _files(disk)
    assert before
    capsys.readouterr()
    with disks.read_only(disk):
        assert main(args) == 4, command
        line = _one_error(capsys.readouterr().err)
        assert "Read-only file system" in line or "not a writable folder" in line, line
    assert _files(disk) == before


# Extra arguments that change what a command writes, so that a write that fails part-way
# would leave a mix of old and new files that differ (a study writes the same files again).
VARIANTS = {
    "run": ["--duration", "0.25"],
    "run --plot": ["--duration", "0.25"],
    "plot": ["--dpi", "90"],
    "study": [],
    "study --record": [],
    "workspace": ["--payload", "0.1"],
}


@pytest.mark.parametrize("command", COMMANDS)
def test_a_full_disk_exits_4_and_keeps_the_earlier_results(command, home, disk, capsys) -> None:
    """The disk runs out at several points of the writing: none left, one page, then from a
    tenth of what the command writes to all of it (the last files of a set, or only the last
    one, fail to fit): never a mix of earlier and new files. Each attempt writes other
    results than those on the disk (VARIANTS)."""
    base = _commands(home)[command](disk / "out")
    variants = [base, base + VARIANTS[command]]
    on_disk = 0
    assert main(variants[on_disk]) == 0, capsys.readouterr().err
    before = _files(disk)
    pages = sum(-(-len(data) // disks.PAGE) for data in before.values())
    capsys.readouterr()
    failed = 0
    for free in sorted({0, 1, *(int(f * pages) for f in (0.1, 0.3, 0.5, 0.7, 0.9, 0.97))}):
        filler = disks.fill_to(disk, free * disks.PAGE)
        code = main(variants[1 - on_disk])
        err = capsys.readouterr().err
        filler.unlink()
        if code == 0:  # what this command writes fit in the room left
            on_disk = 1 - on_disk
            before = _files(disk)
            continue
        failed += 1
        assert code == 4, err
        line = _one_error(err)
        assert "No space left on device" in line or "bytes free" in line, line
        assert _files(disk) == before, (free, pages)
    assert failed >= 2
    assert main(variants[1 - on_disk]) == 0  # with room again, the same command succeeds


def test_a_disk_that_fills_during_a_study_keeps_every_finished_run(home, disk, capsys) -> None:
    """Room for the journal's header and a few rows: the study stops with exit 4, its journal
    whole (no partial line), and the same command resumes once there is room."""
    args = _commands(home)["study"](disk / "out")
    (disk / "out").mkdir()
    filler = disks.fill_to(disk, disks.PAGE)
    assert main(args) == 4
    line = _one_error(capsys.readouterr().err)
    assert "of.rows.jsonl" in line and "rerun the same command" in line, line
    journal = disk / "out" / "of.rows.jsonl"
    kept = [json.loads(raw) for raw in journal.read_text().splitlines()]  # every line whole
    assert 1 <= len(kept) < 1 + 6
    filler.unlink()
    assert main(args) == 0
    rows = [json.loads(raw) for raw in journal.read_text().splitlines()[1:]]
    assert sorted(r["run_id"] for r in rows) == sorted({r["run_id"] for r in rows})
    assert len(rows) == 6


@pytest.mark.parametrize("command", ["run", "plot", "study", "workspace"])
def test_a_disk_that_fills_after_the_first_file_is_renamed_never_mixes_old_and_new(
    command, home, disk, tmp_path, capsys, monkeypatch
) -> None:
    """A set of files (a run's .rrd and metrics, the figures, a study's Parquet and summary,
    the workspace's JSON, PNGs and recording) is replaced all together or not at all: the disk
    filling up right after one of them is renamed into place must not leave the others old."""
    import os

    base = _commands(home)[command](disk / "out")
    assert main(base) == 0, capsys.readouterr().err
    before = _files(disk)
    rename = os.replace
    filled: list[Path] = []

    def rename_then_fill(src, dst) -> None:  # type: ignore[no-untyped-def]
        rename(src, dst)
        if not filled and Path(dst).parent == disk / "out":
            filled.append(disks.fill_to(disk, 0))

    monkeypatch.setattr(os, "replace", rename_then_fill)
    code = main(base + VARIANTS[command])
    monkeypatch.undo()
    err = capsys.readouterr().err
    for filler in filled:
        filler.unlink()
    after = _files(disk)
    if code == 0:  # every file was staged before the first rename: all of them are new
        reference = tmp_path / "reference"
        assert main(_commands(home)[command](reference / "out") + VARIANTS[command]) == 0
        expected = _files(reference)
        assert set(after) == set(expected)
        for name, data in expected.items():  # a recording's id is new every time
            assert name.endswith(".rrd") or after[name] == data, name
    else:
        assert code == 4, err
        assert after == before
