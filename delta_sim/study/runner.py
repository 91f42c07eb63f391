"""Runs a study: its variants (or tuning trials) on an executor, then the Parquet and summary.

Files in the output folder, for study NAME:
- NAME.rows.jsonl: the journal of finished rows, written as tasks finish (resume reads it);
- NAME.optuna.journal: the Optuna study of a tune study (JournalStorage);
- NAME.parquet: one row per run, written atomically once every run is done;
- NAME.summary.json: the printed summary's numbers, and how long this invocation took
  (`timing`: wall seconds, the runs it simulated and their rate).
Rerunning the same command with the same folder resumes; after a finished study it only
rewrites the Parquet and summary from the journal.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from delta_sim.experiment.runner import OutputError, _writable_dir, run_scenario
from delta_sim.experiment.scenario import parse_scenario
from delta_sim.study import journal as study_journal
from delta_sim.study.executors import Executor
from delta_sim.study.report import parquet_rows, study_metadata, summarize, timing, write_pair
from delta_sim.study.schema import StudyError
from delta_sim.study.spec import Study
from delta_sim.study.tasks import (
    Interrupted,
    Row,
    RowJournal,
    RunTask,
    evaluate,
    progress_bar,
    run_task,
    runs_per_task_for,
)

__all__ = ["StudyOutcome", "record_runs", "run_study", "select_runs"]


@dataclass
class StudyOutcome:
    """What one `study` produced."""

    study: Study
    rows: list[Row]
    summary: dict[str, Any]
    parquet_path: Path
    summary_path: Path
    simulated: int


def _sort_key(row: Row) -> tuple[str, int]:
    return (row["variant"], row["position"])


def run_study(
    study: Study,
    out_dir: Path,
    executor: Executor,
    show_progress: bool | None = None,
    runs_per_task: int | None = None,
    task_fn: Callable[[RunTask], list[Row]] = run_task,
    restart: bool = False,
) -> StudyOutcome:
    """Run (or resume) the study and write its files; Interrupted on Ctrl-C (rows kept).

    restart: discard what the journals hold (also a journal of another version of the study)
    and start afresh. Raises StudyError for a journal that cannot be resumed (damaged before
    its last line, of another version of the study, trials without their rows) and
    OutputError when a file cannot be written."""
    started = time.perf_counter()
    _writable_dir(out_dir)
    tuning = study.spec.tune is not None
    journal = RowJournal(
        out_dir / f"{study.name}.rows.jsonl", study, keep_rows=tuning, restart=restart
    )
    storage = out_dir / f"{study.name}.optuna.journal"
    tune_results = None
    with contextlib.closing(journal):
        if tuning:
            _prepare_storage(storage, journal, restart)
        size = runs_per_task_for(study, executor, runs_per_task)
        if tuning:
            from delta_sim.study.tuning import total_runs, tune

            total = total_runs(study)
        else:
            total = study.count() * len(study.base.controllers)
        bar = progress_bar(total, min(len(journal.done), total), study.name, show_progress)
        simulated = 0

        def advance(rows: list[Row]) -> None:
            nonlocal simulated
            simulated += len(rows)
            bar.update(len(rows))

        try:
            with bar:
                if tuning:
                    tune_results = tune(study, storage, executor, journal, size, advance, task_fn)
                else:
                    evaluate(study, study.variants(), executor, journal, size, advance, task_fn)
        except KeyboardInterrupt:
            raise Interrupted(
                f"interrupted: {len(journal.done)} of {total} runs are finished and kept in "
                f"{journal.path}; rerun the same command (same --out) to resume"
            ) from None
        finally:
            executor.close()
        rows = sorted(journal.read(), key=_sort_key)
    summary = summarize(study, rows, tune_results)
    summary["timing"] = timing(time.perf_counter() - started, simulated, len(rows))
    parquet_path = out_dir / f"{study.name}.parquet"
    summary_path = out_dir / f"{study.name}.summary.json"
    write_pair(
        parquet_rows(study, rows), parquet_path, summary, summary_path, study_metadata(study)
    )
    return StudyOutcome(study, rows, summary, parquet_path, summary_path, simulated)


def _prepare_storage(storage: Path, journal: RowJournal, restart: bool) -> None:
    """Make the Optuna journal of a tune study ready to open, with its row journal (locked)
    open: removed on restart; else repaired at its end, and refused if it holds finished
    trials while the row journal holds no row at all."""
    if restart:
        for path in (storage, Path(f"{storage}.lock")):
            if path.exists() or path.is_symlink():
                try:
                    path.unlink()
                except OSError as exc:
                    raise OutputError(f"cannot remove {path}: {exc.strerror}") from None
                study_journal.note(f"--restart: removed {path}")
        return
    complete = study_journal.prepare_optuna(storage)
    if complete and journal.fresh:
        raise StudyError(
            f"{storage} holds {complete} finished trials but {journal.path} holds none of "
            f"their runs (it was deleted or emptied): {study_journal.AFRESH}"
        )


def select_runs(rows: Sequence[Row], which: Sequence[str]) -> list[tuple[str, Row]]:
    """Per controller, the complete runs with the lowest (best), highest (worst) and median
    (the lower middle one) IAE sum, tuning baselines left out."""
    chosen = []
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = sorted(
            (
                r
                for r in rows
                if r["controller"] == name
                and r["status"] == "complete"
                and r.get("group") != "baseline"
            ),
            key=lambda r: (r["iae_total_rad"], r["run_id"]),
        )
        if not mine:
            continue
        pick = {"best": mine[0], "worst": mine[-1], "median": mine[(len(mine) - 1) // 2]}
        chosen += [(label, pick[label]) for label in which]
    return chosen


def _variant_controllers(study: Study, group: str | None) -> tuple[str, ...] | None:
    """The controllers a row's variant was restricted to (a tuning group's), else None."""
    if group in (None, "baseline"):
        return None
    return next(g.controllers for g in study.tuning_groups() if g.name == group)


def record_runs(
    study: Study, rows: Sequence[Row], which: Sequence[str], out_dir: Path
) -> list[Path]:
    """Re-run the chosen runs from their variants (values and seed from the row) and write a
    Rerun recording of each (experiment.runner.run_scenario) into out_dir/<study>-recordings."""
    import json

    folder = out_dir / f"{study.name}-recordings"
    paths = []
    for label, row in select_runs(rows, which):
        key = f"{label}-{row['run_id'].replace('/', '-')}"
        values = json.loads(row["values_json"])
        controllers = _variant_controllers(study, row.get("group"))
        data = study.variant(key, 0, values, row["seed"], controllers=controllers).data
        data["controllers"] = [c for c in data["controllers"] if c["name"] == row["controller"]]
        scenario = parse_scenario(data, f"{study.source}: {key}")
        outcome = run_scenario(scenario, folder, study.source, show_progress=False)
        paths.append(outcome.rrd_path)
    return paths
