"""Study tasks: variants packed into tasks of bounded size, the worker function, a journal of rows.

variants -> tasks (at most runs_per_task runs each) -> executor (run_tasks: retry once) ->
run_task on a worker: parse each variant, Scenario.jobs(), one simulate_batch call for the
whole task, metrics_of each result, signals dropped -> rows -> the journal (one JSON line per
run, fsynced as each task finishes; a kill can cut only its last line, see
delta_sim.study.journal). Rerunning a study skips every run the journal holds, so
an interrupted study resumes where it stopped; runs recorded as failed are tried again.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from tqdm import tqdm

from delta_sim.experiment.scenario import parse_scenario
from delta_sim.runtime.atomic import OutputError
from delta_sim.runtime.heap import cap_heap_growth
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.metrics import metrics_of
from delta_sim.sim.result import RunResult
from delta_sim.study import journal
from delta_sim.study.executors import Executor, TaskFailure, run_tasks
from delta_sim.study.schema import StudyError
from delta_sim.study.spec import Study, Variant

__all__ = [
    "AUTO_RUNS_PER_TASK",
    "AUTO_RUN_STEPS_PER_TASK",
    "Interrupted",
    "Row",
    "RowJournal",
    "RunTask",
    "auto_runs_per_task",
    "evaluate",
    "failed_rows",
    "pack_tasks",
    "progress_bar",
    "run_task",
    "runs_per_task_for",
    "time_saturated",
]

Row = dict[str, Any]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a study: done runs are in the journal; message says how to resume."""


@dataclass(frozen=True)
class RunTask:
    """Variants simulated together in one simulate_batch call on one worker. nthread: threads
    of that call (1 on a pool of one process per core)."""

    study: str
    variants: tuple[Variant, ...]
    nthread: int | None = 1

    @property
    def runs(self) -> int:
        return sum(len(v.controllers) for v in self.variants)


def time_saturated(result: RunResult, torque_limit: float, control_period: float) -> float:
    """Time (s) during which some joint's command exceeded the torque limit (was clipped)."""
    command = np.abs(result.tau_command[: result.n])
    return float(np.count_nonzero(np.any(command > torque_limit, axis=1)) * control_period)


def _row(task: RunTask, variant: Variant, controller: dict[str, Any]) -> Row:
    row: Row = {
        "study": task.study,
        "run_id": f"{variant.key}/{controller['name']}",
        "variant": variant.key,
        "position": variant.controllers.index(controller["name"]),
        **variant.columns,
        **variant.values,
        "controller": controller["name"],
        "kind": controller["kind"],
        "seed": variant.data["seed"],
        "values_json": json.dumps(variant.values, sort_keys=True),
        "reference_iae_rad": controller.get("reference_iae_rad"),
    }
    return row


def run_task(task: RunTask) -> list[Row]:
    """Simulate every run of the task (one batch) and return one row per run: metrics only.
    The process that runs tasks (a worker, or this one) gets runtime.heap.cap_heap_growth."""
    cap_heap_growth()
    jobs, meta = [], []
    for variant in task.variants:
        # Validated with every check when the study made the variant (Study.variant).
        scenario = parse_scenario(
            variant.data, f"{task.study}: variant {variant.key}", {"trusted": True}
        )
        for controller, job in zip(variant.data["controllers"], scenario.jobs(), strict=True):
            jobs.append(job)
            meta.append((variant, controller, scenario))
    results = simulate_batch(jobs, nthread=task.nthread)
    rows = []
    for (variant, controller, scenario), result in zip(meta, results, strict=True):
        metrics = metrics_of(result, scenario.cycle_spec()).to_dict()
        del metrics["controller"]
        row = _row(task, variant, controller)
        row.update(metrics)
        row["time_saturated_s"] = time_saturated(
            result, scenario.plant.torque_limit, 1.0 / scenario.control_rate
        )
        row["error"] = ""
        rows.append(row)
    return rows


def failed_rows(task: RunTask, failure: TaskFailure) -> list[Row]:
    """One row per run of a task that failed on every attempt: status failed and the error."""
    rows = []
    for variant in task.variants:
        for controller in variant.data["controllers"]:
            row = _row(task, variant, controller)
            row.update(status="failed", complete=False, error=failure.error)
            rows.append(row)
    return rows


def pack_tasks(
    study: str, variants: Iterable[Variant], runs_per_task: int, nthread: int | None = 1
) -> Iterator[RunTask]:
    """Group consecutive variants into tasks of at most runs_per_task runs (at least one
    variant per task), lazily."""
    chunk: list[Variant] = []
    runs = 0
    for variant in variants:
        n = len(variant.controllers)
        if chunk and runs + n > runs_per_task:
            yield RunTask(study, tuple(chunk), nthread)
            chunk, runs = [], 0
        chunk.append(variant)
        runs += n
    if chunk:
        yield RunTask(study, tuple(chunk), nthread)


_STATUSES = ("complete", "diverged", "failed")


class RowJournal:
    """Finished rows of a study, one JSON line each, appended and fsynced as tasks finish.

    The first line holds the study's fingerprint: a journal of a different study (another
    file, or this one edited) is refused instead of being mixed in. The last row of a run id
    wins (a failed run tried again and completed replaces its failed row). A last line cut by
    a kill is repaired or dropped, saying so in one line; damage anywhere else is refused
    naming the line (delta_sim.study.journal). The file is locked for this process while
    open: a second study writing into the same journal is refused. restart: empty it first
    (--restart), whatever it held. fresh: no row was read (a new, emptied or header-only
    journal)."""

    def __init__(
        self, path: Path, study: Study, keep_rows: bool = False, restart: bool = False
    ) -> None:
        self.path = path
        self.keep_rows = keep_rows
        self.done: set[str] = set()
        self.rows: dict[str, Row] = {}
        self.fresh = True
        self._header = {"study": study.name, "fingerprint": study.fingerprint()}
        flags = os.O_RDWR | os.O_CREAT | os.O_APPEND | getattr(os, "O_CLOEXEC", 0)
        try:
            self._fd = os.open(path, flags, 0o666)
        except OSError as exc:
            raise OutputError(f"cannot write the journal {path}: {exc.strerror or exc}") from None
        try:
            journal.lock(self._fd, path)
            if restart and os.fstat(self._fd).st_size:
                os.ftruncate(self._fd, 0)
                journal.note(f"--restart: emptied {path}, the study starts afresh")
            self._load()
            if not os.fstat(self._fd).st_size:
                self._write([self._header])
        except OutputError:  # another process holds the journal (journal.lock)
            os.close(self._fd)
            raise
        except OSError as exc:
            os.close(self._fd)
            raise OutputError(f"cannot write the journal {path}: {exc.strerror or exc}") from None
        except BaseException:
            os.close(self._fd)
            raise

    def _reader(self) -> IO[bytes]:
        """A buffered reader on the journal's own descriptor: closing it must not close the
        descriptor (that would drop the lock, see journal.lock)."""
        return open(self._fd, "rb", closefd=False)

    def _check_header(self, value: Any) -> None:
        if not (isinstance(value, dict) and set(value) == set(self._header)):
            raise journal.damaged(self.path, 1, "not the header of a study journal")
        if value != self._header:
            raise StudyError(
                f"{self.path} holds results of another version of study "
                f"{value.get('study')!r} (the study file or its scenario changed): "
                f"{journal.AFRESH}"
            )

    def _row(self, line: int, value: Any) -> Row:
        if not (
            isinstance(value, dict)
            and isinstance(value.get("run_id"), str)
            and value.get("status") in _STATUSES
        ):
            raise journal.damaged(self.path, line, "not a row of a study: no run_id and status")
        return value

    def _entries(self) -> Iterator[tuple[int, Row]]:
        """(line, row) of every row; the header checked on the way; the end repaired (once
        the whole file has been read, so a refused journal is never changed)."""
        with self._reader() as f:
            lines = journal.scan(f, self.path)
            while True:
                try:
                    number, value = next(lines)
                except StopIteration as stop:
                    repair: journal.Repair | None = stop.value
                    break
                if number == 1:
                    self._check_header(value)
                else:
                    yield number, self._row(number, value)
            if repair is not None:
                repair.apply(f)
                journal.note(repair.note)

    def _load(self) -> None:
        for _, row in self._entries():
            self.fresh = False
            self._remember(row)

    def _remember(self, row: Row) -> None:
        if row["status"] == "failed":
            self.done.discard(row["run_id"])
        else:
            self.done.add(row["run_id"])
        if self.keep_rows:
            self.rows[row["run_id"]] = row

    def _write(self, records: Sequence[dict[str, Any]]) -> None:
        """Append records in one piece and fsync; on failure cut the file back to what it
        held, so a full disk leaves no partial line, and raise the OSError."""
        data = b"".join((json.dumps(r) + "\n").encode("utf-8") for r in records)
        size = os.fstat(self._fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view) :]
            os.fsync(self._fd)
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, size)
            raise

    def append(self, rows: Sequence[Row]) -> None:
        """Append the rows of a finished task; OutputError (rows kept so far) if it fails."""
        try:
            self._write(rows)
        except OSError as exc:
            raise OutputError(
                f"cannot append to {self.path}: {exc.strerror or exc}; the runs finished "
                "before are kept in it: make room, then rerun the same command to resume"
            ) from None
        for row in rows:
            self._remember(row)

    def read(self) -> Iterator[Row]:
        """Every row, the last one per run id, in journal order of first appearance."""
        latest: dict[str, Row] = {}
        for _, row in self._entries():
            latest[row["run_id"]] = row
        yield from latest.values()

    def close(self) -> None:
        os.close(self._fd)


def progress_bar(total: int, initial: int, desc: str, show: bool | None) -> tqdm:
    """Runs done, rate and ETA on stderr (shown on a terminal unless show says otherwise)."""
    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit="run",
        disable=None if show is None else not show,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def evaluate(
    study: Study,
    variants: Iterable[Variant],
    executor: Executor,
    journal: RowJournal,
    runs_per_task: int,
    on_rows: Callable[[list[Row]], None] | None = None,
    task_fn: Callable[[RunTask], list[Row]] = run_task,
) -> int:
    """Run every variant run not yet in the journal; returns the number of runs simulated.

    on_rows is called with each finished task's rows (progress). task_fn is run_task unless a
    test injects a failing one.
    """
    nthread = 1 if executor.workers > 1 else None

    def todo() -> Iterator[Variant]:
        for variant in variants:
            if not all(r in journal.done for r in variant.run_ids):
                yield variant

    simulated = 0
    tasks = pack_tasks(study.name, todo(), runs_per_task, nthread)
    for task, outcome in run_tasks(executor, task_fn, tasks):
        rows = failed_rows(task, outcome) if isinstance(outcome, TaskFailure) else outcome
        rows = [r for r in rows if r["run_id"] not in journal.done]
        journal.append(rows)
        simulated += len(rows)
        if on_rows is not None:
            on_rows(rows)
    return simulated


AUTO_RUNS_PER_TASK = 64
"""Most runs of an automatic task. The loop's cost per batch step that does not grow with its
runs (the compiled call's ~90 arguments, the Python between two physics steps: 50-70 us,
from the costs per run of tasks of 8, 32 and 128 runs in docs/performance.md) is then about
1 us per run-step."""
AUTO_RUN_STEPS_PER_TASK = 2**18
"""Most run-steps (runs x control steps) of an automatic task. A worker holds about 200 B per
run-step of its task (signals, gains) and about 1.8 MB per run (its MuJoCo model and data):
64 runs of 4 s took 164 MB over the worker's 257 MB of imports and kernels, 16 runs of 16 s
82 MB (measured 2026-12-25)."""


def auto_runs_per_task(runs: int, steps_per_run: int, workers: int) -> int:
    """The automatic task size: AUTO_RUNS_PER_TASK runs, fewer for long runs
    (AUTO_RUN_STEPS_PER_TASK) and for small studies (at least two tasks per worker, so
    that no worker waits at the end while another runs a large last task)."""
    size = min(AUTO_RUNS_PER_TASK, AUTO_RUN_STEPS_PER_TASK // max(1, steps_per_run))
    return max(1, min(size, math.ceil(runs / (2 * max(1, workers)))))


def runs_per_task_for(study: Study, executor: Executor, requested: int | None) -> int:
    """The task size: the CLI's value, else the study's ("auto": auto_runs_per_task); a fixed
    size is capped so every worker gets work."""
    size = requested or study.spec.runs_per_task
    tune = study.spec.tune
    if size == "auto":
        base = study.base
        steps = round(base.duration * base.control_rate) + 1
        if tune is None:
            runs = study.runs()
        else:  # what one ask batch of trials evaluates at once
            largest = max(len(g.controllers) for g in study.tuning_groups())
            runs = tune.batch * tune.condition_count * largest
        return auto_runs_per_task(runs, steps, executor.workers)
    if tune is None:
        runs = study.count() * len(study.base.controllers)
        size = min(size, max(1, math.ceil(runs / executor.workers)))
    return size
