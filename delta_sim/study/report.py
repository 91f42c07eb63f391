"""What a study produced: summary statistics, paired bootstrap comparisons, Parquet and JSON.

Statistics are over the runs that completed (a diverged run's IAE stops when it stopped, so
it is counted, not averaged). The Monte Carlo comparison is paired: controllers a and b on the
same samples (same plant, same noise seed), the mean of IAE_b - IAE_a over the samples where
both completed, with a percentile bootstrap confidence interval resampling samples. Each
entry of a summary's "paired" list says so: {"a": ..., "b": ..., "diff": "b - a", "mean_diff":
...}, so a negative mean_diff means b (the later controller of the scenario) has the lower IAE.
"""

from __future__ import annotations

import errno
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from delta_sim.runtime import atomic
from delta_sim.study.spec import Study

__all__ = [
    "UNITS",
    "describe",
    "format_summary",
    "paired_bootstrap",
    "parquet_rows",
    "ran_value",
    "stage_parquet",
    "study_metadata",
    "summarize",
    "timing",
    "write_pair",
    "write_parquet",
]

Row = Mapping[str, Any]


def describe(values: Sequence[float]) -> dict[str, float | int]:
    """n, mean, std (ddof 1), p5, p50, p95 of values (NaN where undefined)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return {
            "n": 0,
            "mean": math.nan,
            "std": math.nan,
            "p5": math.nan,
            "p50": math.nan,
            "p95": math.nan,
        }
    p5, p50, p95 = np.percentile(x, [5, 50, 95])
    return {
        "n": int(x.size),
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "p5": float(p5),
        "p50": float(p50),
        "p95": float(p95),
    }


def paired_bootstrap(
    a: Sequence[float],
    b: Sequence[float],
    resamples: int = 10_000,
    seed: int = 0,
    level: float = 0.95,
) -> dict[str, float | int]:
    """Mean of b - a over paired samples, its percentile bootstrap CI at `level`, and the
    fraction of samples where b < a (b better for an error measure)."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    if d.size == 0:
        return {
            "n": 0,
            "mean_diff": math.nan,
            "ci_low": math.nan,
            "ci_high": math.nan,
            "b_better": math.nan,
        }
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    for start in range(0, resamples, 1000):
        stop = min(resamples, start + 1000)
        idx = rng.integers(0, d.size, size=(stop - start, d.size))
        means[start:stop] = d[idx].mean(axis=1)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return {
        "n": int(d.size),
        "mean_diff": float(d.mean()),
        "ci_low": float(low),
        "ci_high": float(high),
        "b_better": float(np.mean(d < 0)),
    }


def _controllers(rows: Iterable[Row]) -> list[str]:
    names: dict[str, None] = {}
    for r in sorted(rows, key=lambda r: r["position"]):
        names.setdefault(r["controller"], None)
    return list(names)


def _per_controller(rows: Sequence[Row]) -> dict[str, dict[str, Any]]:
    out = {}
    for name in _controllers(rows):
        mine = [r for r in rows if r["controller"] == name]
        out[name] = {
            "runs": len(mine),
            "complete": sum(r["status"] == "complete" for r in mine),
            "diverged": sum(r["status"] == "diverged" for r in mine),
            "failed": sum(r["status"] == "failed" for r in mine),
            "iae_total_rad": describe(
                [r["iae_total_rad"] for r in mine if r["status"] == "complete"]
            ),
        }
    return out


def _paired(rows: Sequence[Row], seed: int) -> list[dict[str, Any]]:
    by: dict[str, dict[str, float]] = {}
    for r in rows:
        if r["status"] == "complete":
            by.setdefault(r["controller"], {})[r["variant"]] = r["iae_total_rad"]
    out = []
    for a, b in combinations(_controllers(rows), 2):
        shared = sorted(set(by.get(a, {})) & set(by.get(b, {})))
        stats = paired_bootstrap([by[a][k] for k in shared], [by[b][k] for k in shared], seed=seed)
        out.append({"a": a, "b": b, "diff": "b - a", **stats})
    return out


def _grid(study: Study, rows: Sequence[Row]) -> list[dict[str, Any]]:
    paths = list(study.spec.grid or {})
    points: dict[str, dict[str, Any]] = {}
    for r in sorted(rows, key=lambda r: (r["variant"], r["position"])):
        point = points.setdefault(
            r["variant"], {"values": {p: r.get(p) for p in paths}, "runs": {}}
        )
        point["runs"][r["controller"]] = {
            "status": r["status"],
            "iae_total_rad": r.get("iae_total_rad"),
            "duration_s": r.get("duration_s"),
            "peak_torque_nm": max(r.get("peak_torque_nm") or [math.nan]),
            "time_saturated_s": r.get("time_saturated_s"),
        }
    return list(points.values())


def _tuning(study: Study, rows: Sequence[Row], results: Sequence[Any]) -> dict[str, Any]:
    baseline = [r for r in rows if r.get("group") == "baseline"]
    base_iae = {
        name: sum(r["iae_total_rad"] for r in baseline if r["controller"] == name)
        for name in _controllers(baseline)
    }
    groups = {}
    tuned_iae = dict(base_iae)
    for res in results:
        per_run = {
            f"{r['controller']}@{r['condition']}": r.get("iae_total_rad") for r in res.best_rows
        }
        base_runs = {
            f"{r['controller']}@{r['condition']}": r.get("iae_total_rad")
            for r in baseline
            if r["controller"] in res.group.controllers
        }
        for name in res.group.controllers:
            tuned_iae[name] = sum(
                r["iae_total_rad"] for r in res.best_rows if r["controller"] == name
            )
        hand = {p: _hand_value(study, p, res.group.controllers[0]) for p in res.best_params}
        groups[res.group.name] = {
            "controllers": list(res.group.controllers),
            "trials": res.trials,
            "best_trial": res.best_trial,
            "best_value": res.best_value,
            "best_params": res.best_params,
            "hand_params": hand,
            "best_iae_total_rad": per_run,
            "hand_iae_total_rad": base_runs,
        }
    return {
        "groups": groups,
        "ordering_hand": sorted(base_iae, key=lambda n: -base_iae[n]),
        "ordering_tuned": sorted(tuned_iae, key=lambda n: -tuned_iae[n]),
        "iae_sum_hand": base_iae,
        "iae_sum_tuned": tuned_iae,
    }


def _hand_value(study: Study, path: str, controller: str) -> Any:
    """The base scenario's value at a tuned path (`controllers[*]` read at the tuned controller,
    any other `[*]` at its first element: they were all set to the same value)."""
    from delta_sim.study.paths import get_path

    try:
        return get_path(
            study.base_data,
            path.replace("controllers[*]", f"controllers[{controller}]").replace("[*]", "[0]"),
        )
    except KeyError:
        return None


def summarize(
    study: Study, rows: Sequence[Row], tune_results: Sequence[Any] | None = None
) -> dict[str, Any]:
    """The content of <study>.summary.json."""
    trial_rows = [r for r in rows if r.get("group") not in (None, "baseline")]
    summary: dict[str, Any] = {
        "study": study.name,
        "description": study.spec.description.strip(),
        "kind": study.spec.kind,
        "source": study.source,
        "runs": len(rows),
        "status": {
            s: sum(r["status"] == s for r in rows) for s in ("complete", "diverged", "failed")
        },
        "per_controller": _per_controller(trial_rows if study.spec.tune else rows),
        "integrators": _integrators(study, rows),
    }
    if study.spec.random is not None:
        summary["paired"] = _paired(rows, study.spec.random.seed)
    if study.spec.grid is not None:
        summary["grid"] = _grid(study, rows)
    if study.spec.tune is not None:
        summary["tuning"] = _tuning(study, rows, tune_results or [])
    return summary


def _integrators(study: Study, rows: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Runs per physics integrator that ran them: the base scenario's plant.integrator, or the
    value a variant set (a sweep over integrators, a study that sets the fast one)."""
    base = str(study.base_data["plant"]["integrator"])
    counts: dict[str, int] = {}
    for row in rows:
        values = row.get("values_json") or {}
        if isinstance(values, str):
            values = json.loads(values)
        name = str(values.get("plant.integrator", base))
        counts[name] = counts.get(name, 0) + 1
    return dict(sorted(counts.items()))


def timing(wall_s: float, simulated: int, runs: int) -> dict[str, Any]:
    """How long one invocation of a study took, for its summary's `timing`: wall_s (s, from
    its start to its rows being read back, the files not included), runs_simulated (what it
    ran: a resumed study skips the finished runs), runs (every row of the study) and
    runs_per_s = runs_simulated / wall_s."""
    return {
        "wall_s": float(wall_s),
        "runs_simulated": int(simulated),
        "runs": int(runs),
        "runs_per_s": float(simulated / wall_s) if wall_s > 0 else math.nan,
    }


def _timing_line(t: Mapping[str, Any]) -> str:
    """The summary's footer: what this invocation ran, in how long, at what rate."""
    if not t["runs_simulated"]:
        return f"simulated no run in {t['wall_s']:.1f} s (every run was finished before)"
    resumed = t["runs_simulated"] < t["runs"]
    return (
        f"simulated {t['runs_simulated']} runs in {t['wall_s']:.1f} s "
        f"({t['runs_per_s']:.2f} runs/s)"
        + (f"; the other {t['runs'] - t['runs_simulated']} were finished before" if resumed else "")
    )


def _f(x: Any, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _table(header: list[str], body: list[list[str]]) -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(header)
    ]

    def line(cells: list[str]) -> str:
        pairs = enumerate(zip(cells, widths, strict=True))
        return "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in pairs)

    return "\n".join([line(header), line(["-" * w for w in widths]), *(line(r) for r in body)])


def format_summary(summary: Mapping[str, Any]) -> str:
    """The printed summary of a study."""
    out = [
        f"study {summary['study']} ({summary['kind']}): {summary['runs']} runs, "
        + ", ".join(f"{n} {s}" for s, n in summary["status"].items())
    ]
    body = [
        [
            name,
            str(c["runs"]),
            str(c["diverged"]),
            str(c["failed"]),
            *(_f(c["iae_total_rad"][k]) for k in ("mean", "std", "p5", "p50", "p95")),
        ]
        for name, c in summary["per_controller"].items()
    ]
    out += [
        "",
        "IAE sum over the three joints (Eq. 36, rad s), complete runs:",
        _table(
            ["controller", "runs", "diverged", "failed", "mean", "std", "p5", "p50", "p95"], body
        ),
    ]
    if "paired" in summary:
        body = [
            [
                f"{p['b']} - {p['a']}",
                str(p["n"]),
                _f(p["mean_diff"]),
                f"[{_f(p['ci_low'])}, {_f(p['ci_high'])}]",
                _f(p["b_better"], 3),
            ]
            for p in summary["paired"]
        ]
        out += [
            "",
            "paired on the same samples: IAE sum difference, 95 % bootstrap CI "
            "(negative: the first is better)",
            _table(["difference", "n", "mean", "95 % CI", "frac. first better"], body),
        ]
    if "grid" in summary:
        names = list(summary["per_controller"])
        paths = list(summary["grid"][0]["values"]) if summary["grid"] else []
        body = []
        for point in summary["grid"]:
            cells = [", ".join(_short(point["values"][p]) for p in paths)]
            for name in names:
                run = point["runs"].get(name)
                if run is None:
                    cells.append("-")
                elif run["status"] == "complete":
                    cells.append(_f(run["iae_total_rad"]))
                else:
                    cells.append(f"{run['status']} at {_f(run['duration_s'], 2)} s")
            body.append(cells)
        out += [
            "",
            "IAE sum per grid point (rad s; a diverged run shows when it stopped):",
            _table([" / ".join(paths), *names], body),
        ]
        body = []
        for point in summary["grid"]:
            cells = [", ".join(_short(point["values"][p]) for p in paths)]
            for name in names:
                run = point["runs"].get(name) or {}
                cells.append(
                    f"{_f(run.get('peak_torque_nm'), 2)} / {_f(run.get('time_saturated_s'), 3)}"
                )
            body.append(cells)
        out += [
            "",
            "peak applied torque (N.m) / time a command exceeded the torque limit (s):",
            _table([" / ".join(paths), *names], body),
        ]
    if "tuning" in summary:
        t = summary["tuning"]
        for name, g in t["groups"].items():
            out += [
                "",
                f"tuned {name} ({g['trials']} trials, best trial {g['best_trial']}, "
                f"objective {_f(g['best_value'])}):",
            ]
            body = [[p, _f(g["hand_params"].get(p)), _f(v)] for p, v in g["best_params"].items()]
            out.append(_table(["parameter", "hand", "tuned"], body))
            body = [
                [k, _f(g["hand_iae_total_rad"].get(k)), _f(v)]
                for k, v in g["best_iae_total_rad"].items()
            ]
            out.append(_table(["run@condition", "IAE hand", "IAE tuned"], body))
        body = [[n, _f(t["iae_sum_hand"][n]), _f(t["iae_sum_tuned"][n])] for n in t["iae_sum_hand"]]
        out += [
            "",
            "IAE sum over the condition set per controller:",
            _table(["controller", "hand", "tuned"], body),
            "ordering (worst first), hand gains:  " + " > ".join(t["ordering_hand"]),
            "ordering (worst first), tuned gains: " + " > ".join(t["ordering_tuned"]),
        ]
    if "integrators" in summary:
        ran = ", ".join(f"{name} ({n} runs)" for name, n in summary["integrators"].items())
        out += ["", f"physics integrator: {ran}"]
    if "timing" in summary:
        out += ["", _timing_line(summary["timing"])]
    return "\n".join(out)


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)


UNITS = {
    "iae_rad": "rad s",
    "iae_total_rad": "rad s",
    "reference_iae_rad": "rad s",
    "max_abs_error_rad": "rad",
    "rms_error_rad": "rad",
    "cartesian_rms_m": "m",
    "cartesian_max_m": "m",
    "peak_torque_nm": "N.m",
    "max_loop_closure_m": "m",
    "time_saturated_s": "s",
    "duration_s": "s",
}
"""Unit of each metric column (SI; IAE is Eq. 36's integral of |e|, rad s)."""


def study_metadata(study: Study) -> dict[str, Any]:
    """What a table of a study's rows needs to be read on its own: the study, its file and
    fingerprint, the base scenario as run, the package versions and the columns' units."""
    from delta_sim.experiment.runner import package_versions

    return {
        "study": study.name,
        "study_file": study.source,
        "fingerprint": study.fingerprint(),
        "base_scenario": study.base_data,
        "versions": package_versions(),
        "units": UNITS,
    }


def ran_value(study: Study, values: Mapping[str, Any], path: str, controller: str) -> Any:
    """The one number a run of `controller` had at field path `path` (a tuned parameter) on
    the base scenario with `values` set; None where the path selects no entry of that
    controller (`controllers[pid].gains.ki` on pd's run) or several different numbers (per-joint
    gains that differ, under `gains.kp[*]` or a tuned `gains.kp` set as one number)."""
    from delta_sim.study.paths import apply_values, get_all, parse_path

    data = apply_values(study.base_data, values)
    names = [c["name"] for c in data["controllers"]]
    steps = parse_path(path)
    if steps[0] == "controllers" and len(steps) > 1 and isinstance(steps[1], int):
        if not -len(names) <= steps[1] < len(names) or names[steps[1]] != controller:
            return None
        path = re.sub(r"^controllers(\[\s*-?\d+\s*\]|\.\d+)", "controllers[*]", path)
    data["controllers"] = [c for c in data["controllers"] if c["name"] == controller]
    try:
        found = get_all(data, path)
    except KeyError:
        return None
    numbers = [v for v in found if isinstance(v, int | float) and not isinstance(v, bool)]
    if not found or len(numbers) < len(found) or len(set(numbers)) != 1:
        return None
    return float(numbers[0])


def parquet_rows(study: Study, rows: Sequence[Row]) -> list[dict[str, Any]]:
    """The rows as the study's Parquet holds them (copies; the journal keeps what ran):

    - reference_iae_rad, the paper's Table IV figures of 4 s runs
      (delta_sim.paper.readings.TABLE4_DURATION), only on rows whose scenario lasted that long
      (a diverged run of such a scenario keeps them); None on the others, whose IAE is not
      comparable with them;
    - the baseline rows of a tune study carry the value of each tuned parameter they ran
      (ran_value: the hand gains), where a trial's rows carry the trial's.
    """
    from delta_sim.paper.readings import TABLE4_DURATION

    base_duration = float(study.base_data["duration"])
    tuned = list(study.spec.tune.parameters) if study.spec.tune is not None else []
    out = []
    for r in rows:
        row = dict(r)
        values = json.loads(row["values_json"]) if row.get("values_json") else {}
        duration = float(values.get("duration", base_duration))
        if not math.isclose(duration, TABLE4_DURATION, rel_tol=1e-9):
            row["reference_iae_rad"] = None
        if row.get("group") == "baseline":
            for path in tuned:
                if row.get(path) is None:
                    row[path] = ran_value(study, values, path, row["controller"])
        out.append(row)
    return out


def stage_parquet(
    rows: Sequence[Row], path: Path, metadata: Mapping[str, Any] | None = None
) -> atomic.StagedFile:
    """One row per run, written to a verified temporary file beside path, not yet renamed
    into place (delta_sim.runtime.atomic: commit it with the summary). Lists (per joint) are
    list<double> columns; private keys (starting with _) are left out. `metadata` (JSON-able,
    e.g. study_metadata) goes into the schema's metadata under b"delta_sim", and each metric
    column carries its unit as field metadata b"unit" (pyarrow, polars and duckdb read both)."""
    names: dict[str, None] = {}
    for r in rows:
        for k in r:
            if not k.startswith("_"):
                names.setdefault(k, None)
    columns = {k: [r.get(k) for r in rows] for k in names}
    table = pa.table(columns) if rows else pa.table({"run_id": pa.array([], pa.string())})
    fields = [
        f.with_metadata({b"unit": UNITS[f.name].encode()}) if f.name in UNITS else f
        for f in table.schema
    ]
    schema = pa.schema(fields)
    if metadata is not None:
        schema = schema.with_metadata({b"delta_sim": json.dumps(metadata, default=str).encode()})
    table = pa.Table.from_arrays(table.columns, schema=schema)

    def verify(tmp: Path) -> None:
        try:
            whole = pq.read_metadata(tmp).num_rows == table.num_rows
        except Exception as exc:  # pyarrow's errors on a damaged file
            raise OSError(errno.EIO, f"the written file does not read back ({exc})") from None
        if not whole:
            raise OSError(errno.EIO, "the written file does not hold every row")

    return atomic.stage(path, lambda tmp: pq.write_table(table, tmp), verify)


def write_parquet(
    rows: Sequence[Row], path: Path, metadata: Mapping[str, Any] | None = None
) -> Path:
    """stage_parquet, renamed into place at once; returns path."""
    atomic.commit([stage_parquet(rows, path, metadata)])
    return path


def write_pair(
    rows: Sequence[Row],
    parquet_path: Path,
    summary: dict[str, Any],
    summary_path: Path,
    metadata: Mapping[str, Any] | None = None,
) -> None:
    """The Parquet table and the summary JSON, both staged before either is renamed into
    place, so they always belong together; atomic.OutputError (earlier pair unchanged)."""
    staged = [stage_parquet(rows, parquet_path, metadata)]
    try:
        text = json.dumps(summary, indent=2) + "\n"
        staged.append(atomic.stage_bytes(summary_path, text.encode("utf-8")))
        atomic.commit(staged)
    except BaseException:
        for f in staged:
            f.discard()
        raise
