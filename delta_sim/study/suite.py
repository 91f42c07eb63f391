"""Runs a suite: its studies one after another into one folder, then the combined report.

Each study writes its own files (delta_sim.study.runner) and resumes on its own. With
`report: table4` the suite then runs each study's best trial on all the runs of its base
scenario (delta_sim.study.reading_fit) and writes, for suite NAME:
- NAME.parquet: one row per run of those best trials (column `reading`: the study's base
  scenario name; `study`: the study's name);
- NAME.summary.json: per study, the fit (parameters, the comparison with the reference
  figures, peak torque, singularity margins).
The best runs are cached in NAME.best.jsonl by study and parameters, so rerunning a finished
suite only rewrites the files. With `report: cycle_time` it checks each study's fastest cycle
per controller (delta_sim.study.cycle_time) and writes NAME.parquet, NAME.summary.json (one
row per controller and payload) and NAME.png (cycle time against payload).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delta_sim.runtime.atomic import OutputError
from delta_sim.study import journal
from delta_sim.study.executors import Executor
from delta_sim.study.report import format_summary, write_pair
from delta_sim.study.runner import StudyOutcome, run_study
from delta_sim.study.spec import Study, Suite
from delta_sim.study.tasks import Row

__all__ = ["SuiteOutcome", "format_suite", "run_suite"]


@dataclass
class SuiteOutcome:
    """What one suite produced: each study's outcome and the combined report (if any)."""

    suite: Suite
    outcomes: list[StudyOutcome]
    summary: dict[str, Any] = field(default_factory=dict)
    parquet_path: Path | None = None
    summary_path: Path | None = None


def _best(outcome: StudyOutcome) -> tuple[dict[str, float] | None, int]:
    """Best trial's parameters of a tune study (None if no trial completed) and its trials."""
    groups = outcome.summary["tuning"]["groups"]
    (group,) = groups.values()
    params = group["best_params"] or None
    return params, int(group["trials"])


def _cached(path: Path, restart: bool = False) -> dict[str, dict[str, Any]]:
    """The best-run cache by key: its cut last line repaired or dropped (said in one line),
    damage elsewhere refused naming the line (delta_sim.study.journal); emptied on restart."""
    if not path.exists():
        return {}
    out = {}
    try:
        with path.open("r+b") as f:
            if restart:
                f.truncate(0)
                journal.note(f"--restart: emptied {path}")
                return {}
            entries, repair = journal.read(f, path)
            for number, entry in entries:
                if not (isinstance(entry, dict) and {"key", "fit", "rows"} <= set(entry)):
                    raise journal.damaged(path, number, "not an entry of a best-run cache")
                out[entry["key"]] = entry
            if repair is not None:
                repair.apply(f)
                journal.note(repair.note)
    except OSError as exc:
        raise OutputError(f"cannot read or repair {path}: {exc.strerror or exc}") from None
    return out


def _table4(
    suite: Suite, outcomes: list[StudyOutcome], out_dir: Path, restart: bool = False
) -> tuple[dict, list[Row]]:
    from delta_sim.study.reading_fit import best_runs, fit_of

    cache_path = out_dir / f"{suite.name}.best.jsonl"
    cache = _cached(cache_path, restart)
    fits, rows = [], []
    for study, outcome in zip(suite.studies, outcomes, strict=True):
        params, trials = _best(outcome)
        key = json.dumps({"study": study.fingerprint(), "params": params}, sort_keys=True)
        entry = cache.get(key)
        if entry is None:
            best_rows, results, scenario = best_runs(study, params)
            fit = fit_of(study, study.base.name, params, trials, best_rows, results, scenario)
            entry = {"key": key, "fit": fit.to_dict(), "rows": best_rows}
            with cache_path.open("a", encoding="utf-8") as f:
                f.write(json.dumps(entry) + "\n")
        fits.append(entry["fit"])
        for row in entry["rows"]:
            rows.append({"reading": entry["fit"]["reading"], "study": study.name, **row})
    for row in rows:
        if isinstance(row.get("values_json"), dict):
            row["values_json"] = json.dumps(row["values_json"], sort_keys=True)
    return {"suite": suite.name, "report": "table4", "fits": fits}, rows


def run_suite(
    suite: Suite,
    out_dir: Path,
    make_executor: Callable[[], Executor],
    show_progress: bool | None = None,
    runs_per_task: int | None = None,
    on_study: Callable[[Study, StudyOutcome], None] | None = None,
    restart: bool = False,
) -> SuiteOutcome:
    """Run (or resume) every study of the suite (each on a fresh executor), then the report;
    restart: every study and the best-run cache start afresh (run_study)."""
    outcomes = []
    for study in suite.studies:
        outcome = run_study(
            study, out_dir, make_executor(), show_progress, runs_per_task, restart=restart
        )
        outcomes.append(outcome)
        if on_study is not None:
            on_study(study, outcome)
    result = SuiteOutcome(suite, outcomes)
    if suite.spec.report == "table4":
        summary, rows = _table4(suite, outcomes, out_dir, restart)
        result.summary = summary
        result.parquet_path = out_dir / f"{suite.name}.parquet"
        result.summary_path = out_dir / f"{suite.name}.summary.json"
        write_pair(rows, result.parquet_path, summary, result.summary_path)
    elif suite.spec.report == "cycle_time":
        from delta_sim.study.cycle_time import answers, write_cycle_figure

        found = [
            a.to_dict()
            for study, outcome in zip(suite.studies, outcomes, strict=True)
            for a in answers(study, outcome.summary["tuning"])
        ]
        result.summary = {"suite": suite.name, "report": "cycle_time", "answers": found}
        result.parquet_path = out_dir / f"{suite.name}.parquet"
        result.summary_path = out_dir / f"{suite.name}.summary.json"
        write_pair(found, result.parquet_path, result.summary, result.summary_path)
        write_cycle_figure(found, out_dir / f"{suite.name}.png")
    return result


def format_suite(outcome: SuiteOutcome, with_studies: bool = True) -> str:
    """Each study's printed summary (if with_studies), then the suite's report."""
    from delta_sim.study.reading_fit import format_fits

    parts = [format_summary(o.summary) for o in outcome.outcomes] if with_studies else []
    if outcome.summary.get("report") == "table4":
        parts.append(format_fits(outcome.summary["fits"]))
    if outcome.summary.get("report") == "cycle_time":
        from delta_sim.study.cycle_time import format_answers

        parts.append(format_answers(outcome.summary["answers"]))
    return "\n\n".join(parts)
