"""Resuming a study from the journals a kill, a crash or a user left behind.

A SIGKILL (or a power cut) during a write can cut the last line of NAME.rows.jsonl, of the
Optuna journal of a tune study or of a suite's best-run cache: the same command drops that line,
says so in one line and finishes with every run exactly once. A journal damaged anywhere else,
or one written by another version of the study, is refused with a one-line error (exit 3)
naming the file and the line, and saying how to start afresh (--restart or another --out).
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from delta_sim.cli.main import main

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")


def write_study(folder: Path, name: str = "rs", duration: float = 0.1, **extra) -> Path:
    data = {
        "name": name,
        "scenario": BASE,
        "set": {"duration": duration, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd", "pid"],
        "grid": {"disturbances[0].magnitude[*]": [0.0, 1.0, 2.0]},
        "runs_per_task": 2,
        **extra,
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def write_tune_study(folder: Path, name: str = "rt") -> Path:
    data = {
        "name": name,
        "scenario": BASE,
        "set": {"duration": 0.1, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd"],
        "tune": {
            "controllers": ["pd"],
            "trials": 4,
            "batch": 2,
            "n_startup_trials": 2,
            "seed": 5,
            "parameters": {"controllers[*].gains.kp": {"low": 20.0, "high": 400.0, "log": True}},
        },
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def study_args(study: Path, out: Path, *extra: str) -> list[str]:
    return ["study", str(study), "--out", str(out), "--workers", "1", "--no-progress", *extra]


def _one_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("delta_sim: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("delta_sim: error: "), err
    return lines[0]


def _parquet_ids(path: Path) -> list[str]:
    return [r["run_id"] for r in pq.read_table(path).to_pylist()]


def _cut(path: Path, keep: int) -> bytes:
    """Cut the file to its first `keep` bytes (what a kill during a write leaves); returns the
    bytes it had."""
    data = path.read_bytes()
    path.write_bytes(data[:keep])
    return data


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, Path, bytes]:
    """A study run to its end once: (study file, its output folder, its journal's bytes)."""
    folder = tmp_path_factory.mktemp("finished")
    study = write_study(folder)
    assert main(study_args(study, folder / "out")) == 0
    return study, folder / "out", (folder / "out" / "rs.rows.jsonl").read_bytes()


def _copy(finished, tmp_path: Path) -> tuple[Path, Path, Path]:
    study, _, journal = finished
    mine = tmp_path / "out"
    mine.mkdir()
    (mine / "rs.rows.jsonl").write_bytes(journal)
    return study, mine, mine / "rs.rows.jsonl"


@pytest.mark.parametrize("where", ["mid_row", "row_without_newline", "mid_header", "nul_tail"])
def test_a_cut_last_line_is_dropped_in_one_line_and_every_run_is_there_once(
    where, finished, tmp_path, capsys
) -> None:
    study, out, journal = _copy(finished, tmp_path)
    data = journal.read_bytes()
    lines = data.splitlines(keepends=True)
    whole = len(data) - len(lines[-1])
    if where == "mid_row":  # the kill cut the last row half-way
        _cut(journal, whole + len(lines[-1]) // 2)
    elif where == "row_without_newline":
        _cut(journal, len(data) - 1)
    elif where == "mid_header":  # killed while writing the very first line
        _cut(journal, len(lines[0]) // 2)
    else:  # a power cut: the file's last blocks read back as zeros
        journal.write_bytes(data[: whole + 10] + b"\0" * 300)
    capsys.readouterr()
    assert main(study_args(study, out)) == 0
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if "rs.rows.jsonl" in line]
    assert len(notes) == 1 and notes[0].startswith("delta_sim: warning: "), err
    assert "cut" in notes[0] and "line" in notes[0], notes[0]
    assert "Traceback" not in err
    ids = _parquet_ids(out / "rs.parquet")
    assert len(ids) == len(set(ids)) == 6
    rows = [json.loads(line) for line in journal.read_text().splitlines()]  # every line whole
    assert len(rows) == 1 + 6
    assert main(study_args(study, out)) == 0  # once repaired, nothing more is said or run
    assert "warning" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("line", "content", "reason"),
    [
        (3, b'{"run_id": "g00001/pd", "stat\n', "not JSON"),
        (2, b"\xff\xfe garbage\n", "not UTF-8"),
        (4, b"[1, 2, 3]\n", "not a row"),
        (3, b'{"status": "complete"}\n', "not a row"),
        (1, b'{"fingerprint": 3}\n', "not the header"),
    ],
)
def test_a_journal_damaged_before_its_last_line_is_refused_naming_the_line(
    line, content, reason, finished, tmp_path, capsys
) -> None:
    study, out, journal = _copy(finished, tmp_path)
    lines = journal.read_bytes().splitlines(keepends=True)
    lines[line - 1] = content
    journal.write_bytes(b"".join(lines))
    before = journal.read_bytes()
    capsys.readouterr()
    assert main(study_args(study, out)) == 3
    error = _one_error(capsys.readouterr().err)
    assert f"{journal} line {line}" in error and reason in error, error
    assert "--restart" in error, error
    assert journal.read_bytes() == before  # nothing is repaired behind the user's back
    assert not (out / "rs.parquet").exists()


def test_a_journal_that_is_only_zeros_or_a_folder_is_handled(finished, tmp_path, capsys) -> None:
    study, out, journal = _copy(finished, tmp_path)
    journal.write_bytes(b"\0" * 4096)  # a crash right after the file was created
    assert main(study_args(study, out)) == 0
    assert len(_parquet_ids(out / "rs.parquet")) == 6
    journal.unlink()
    journal.mkdir()
    capsys.readouterr()
    assert main(study_args(study, out)) == 4
    assert str(journal) in _one_error(capsys.readouterr().err)


def test_a_study_whose_file_changed_is_refused_with_exit_3_and_restart_starts_afresh(
    finished, tmp_path, capsys
) -> None:
    study, out, journal = _copy(finished, tmp_path)
    data = yaml.safe_load(study.read_text())
    data["set"]["duration"] = 0.15
    edited = tmp_path / "rs.yaml"
    edited.write_text(yaml.safe_dump(data))
    before = journal.read_bytes()
    capsys.readouterr()
    assert main(study_args(edited, out)) == 3
    error = _one_error(capsys.readouterr().err)
    assert "holds results of another version of study 'rs'" in error, error
    assert "--restart" in error and "--out" in error, error
    assert journal.read_bytes() == before
    assert main(study_args(edited, out, "--restart")) == 0
    rows = pq.read_table(out / "rs.parquet").to_pylist()
    assert len(rows) == 6 and {r["duration_s"] for r in rows} == {0.15}
    assert main(study_args(edited, out)) == 0  # the new journal resumes as usual


def test_two_studies_cannot_write_one_journal_at_once(finished, tmp_path, capsys) -> None:
    import subprocess
    import sys

    study, out, journal = _copy(finished, tmp_path)
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import fcntl, sys, time\n"
         f"f = open({str(journal)!r}, 'ab')\n"
         "fcntl.lockf(f, fcntl.LOCK_EX)\n"
         "print('locked', flush=True)\n"
         "time.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        capsys.readouterr()
        assert main(study_args(study, out)) == 4
        error = _one_error(capsys.readouterr().err)
        assert "another" in error and str(journal) in error, error
    finally:
        holder.kill()
        holder.wait()
    assert main(study_args(study, out)) == 0


@pytest.fixture(scope="module")
def tuned(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("tuned")
    study = write_tune_study(folder)
    assert main(study_args(study, folder / "out")) == 0
    return study, folder / "out"


def _tune_copy(tuned, tmp_path: Path) -> tuple[Path, Path]:
    study, out = tuned
    mine = tmp_path / "out"
    mine.mkdir()
    for name in ("rt.rows.jsonl", "rt.optuna.journal"):
        (mine / name).write_bytes((out / name).read_bytes())
    return study, mine


def _summary(out: Path) -> dict:
    return json.loads((out / "rt.summary.json").read_text())


@pytest.mark.parametrize("keep_last", [0.5, 1.0])
def test_a_cut_last_line_of_the_optuna_journal_is_dropped_and_the_tuning_finishes(
    keep_last, tuned, tmp_path, capsys
) -> None:
    study, out = _tune_copy(tuned, tmp_path)
    optuna_journal = out / "rt.optuna.journal"
    data = optuna_journal.read_bytes()
    last = data.splitlines(keepends=True)[-1]
    cut = len(data) - len(last) + int(len(last) * keep_last) - (1 if keep_last == 1.0 else 0)
    _cut(optuna_journal, cut)
    capsys.readouterr()
    assert main(study_args(study, out)) == 0
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if "rt.optuna.journal" in line]
    assert len(notes) == 1 and notes[0].startswith("delta_sim: warning: "), err
    assert "Traceback" not in err
    for line in optuna_journal.read_bytes().splitlines():
        json.loads(line)  # every line whole: Optuna can append and replay
    summary = _summary(out)
    assert summary["tuning"]["groups"]["pd"]["trials"] == 4
    ids = _parquet_ids(out / "rt.parquet")
    assert len(ids) == len(set(ids)) == 1 + 4  # baseline + 4 trials, each once
    assert main(study_args(study, out)) == 0
    assert "warning" not in capsys.readouterr().err


def test_an_optuna_journal_damaged_inside_is_refused_naming_the_line(
    tuned, tmp_path, capsys
) -> None:
    study, out = _tune_copy(tuned, tmp_path)
    optuna_journal = out / "rt.optuna.journal"
    lines = optuna_journal.read_bytes().splitlines(keepends=True)
    lines[2] = lines[2][:10] + b"\n"
    optuna_journal.write_bytes(b"".join(lines))
    capsys.readouterr()
    assert main(study_args(study, out)) == 3
    error = _one_error(capsys.readouterr().err)
    assert f"{optuna_journal} line 3" in error and "--restart" in error, error


def test_a_stale_optuna_lock_left_by_a_kill_does_not_hold_the_resume(
    tuned, tmp_path, capsys
) -> None:
    import time

    study, out = _tune_copy(tuned, tmp_path)
    lock = out / "rt.optuna.journal.lock"
    lock.symlink_to(out / "rt.optuna.journal")  # what JournalFileSymlinkLock leaves on SIGKILL
    capsys.readouterr()
    start = time.monotonic()
    assert main(study_args(study, out)) == 0
    assert time.monotonic() - start < 20  # Optuna alone waits 30 s before it breaks the lock
    assert not lock.exists() and not lock.is_symlink()
    notes = [line for line in capsys.readouterr().err.splitlines() if "lock" in line]
    assert len(notes) == 1 and notes[0].startswith("delta_sim: warning: "), notes


def test_trials_without_their_rows_are_refused(tuned, tmp_path, capsys) -> None:
    study, out = _tune_copy(tuned, tmp_path)
    (out / "rt.rows.jsonl").unlink()
    capsys.readouterr()
    assert main(study_args(study, out)) == 3
    error = _one_error(capsys.readouterr().err)
    assert "rt.optuna.journal" in error and "--restart" in error, error
    assert main(study_args(study, out, "--restart")) == 0
    assert _summary(out)["tuning"]["groups"]["pd"]["trials"] == 4
