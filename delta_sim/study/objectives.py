"""Tuning objectives: a registry of functions from a trial's run rows to the number it minimises.

A row is one run's metrics (the keys of metrics.json, plus time_saturated_s and the run's
reference_iae_rad when the scenario gives one) with its status. An objective receives every row
of one trial (all tuned controllers under every condition of the condition set) and the study's
`tune.objective` section. Add one with:

    @register("my_objective", label="what it measures (unit)")
    def my_objective(rows: Sequence[Row], spec: ObjectiveSection) -> float: ...

and name it in a study file (`tune.objective.name: my_objective`).
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from delta_sim.study.schema import ObjectiveSection

__all__ = [
    "LABELS",
    "OBJECTIVES",
    "WEIGHTABLE",
    "Objective",
    "Row",
    "check_objective",
    "cycle_problem",
    "iae_sum",
    "min_cycle_time",
    "reference_match",
    "register",
]

Row = Mapping[str, Any]
Objective = Callable[[Sequence[Row], ObjectiveSection], float]

OBJECTIVES: dict[str, Objective] = {}
LABELS: dict[str, str] = {}
"""Objective name -> what its value is, with its unit: the metric name Optuna's dashboard shows."""

WEIGHTABLE = {
    "peak_torque_nm": "largest applied torque over the three joints (N.m)",
    "time_saturated_s": "time any joint's command exceeded the torque limit (s)",
    "max_abs_error_rad": "largest joint error over the three joints (rad)",
    "cartesian_rms_m": "RMS Cartesian error of the platform (m)",
}


def register(name: str, label: str | None = None) -> Callable[[Objective], Objective]:
    """Add an objective to the registry under name; label says what its value is (unit)."""

    def add(function: Objective) -> Objective:
        OBJECTIVES[name] = function
        LABELS[name] = label or name
        return function

    return add


def check_objective(spec: ObjectiveSection) -> None:
    """KeyError naming an unknown objective or weight and the closest known one."""
    if spec.name not in OBJECTIVES:
        close = difflib.get_close_matches(spec.name, list(OBJECTIVES), n=1)
        hint = f" (closest: {close[0]!r})" if close else ""
        raise KeyError(f"unknown objective {spec.name!r}{hint}; known: {', '.join(OBJECTIVES)}")
    for key in spec.weights:
        if key not in WEIGHTABLE:
            close = difflib.get_close_matches(key, list(WEIGHTABLE), n=1)
            hint = f" (closest: {close[0]!r})" if close else ""
            raise KeyError(f"unknown weight {key!r}{hint}; known: {', '.join(WEIGHTABLE)}")


def _scalar(row: Row, key: str) -> float:
    value = row[key]
    return float(max(value)) if isinstance(value, (list, tuple)) else float(value)


@register("iae_sum", label="IAE sum over the condition set (rad s)")
def iae_sum(rows: Sequence[Row], spec: ObjectiveSection) -> float:
    """Sum over runs of the IAE summed over the three joints (Eq. 36, rad s), plus each weighted
    metric, plus diverged_penalty per run that did not complete."""
    total = 0.0
    for row in rows:
        total += float(row["iae_total_rad"])
        total += sum(w * _scalar(row, key) for key, w in spec.weights.items())
        if row["status"] != "complete":
            total += spec.diverged_penalty
    return total


@register("reference_match", label="median relative error against Table IV (1)")
def reference_match(rows: Sequence[Row], spec: ObjectiveSection) -> float:
    """Median relative error of every fitted run's IAE per joint against its reference_iae_rad
    (Table IV), by delta_sim.paper.reference.reference_match over `spec.fitted_runs` (None: all
    runs with references); plus each weighted metric and diverged_penalty per run that did not
    complete (summed over runs, as in iae_sum)."""
    from delta_sim.paper.reference import reference_match as match

    value = match(rows, fitted_runs=spec.fitted_runs).objective
    for row in rows:
        value += sum(w * _scalar(row, key) for key, w in spec.weights.items())
        if row["status"] != "complete":
            value += spec.diverged_penalty
    return value


def cycle_problem(row: Row) -> str | None:
    """The first constraint of the minimum-cycle study a pick-and-place run breaks, or None:
    it completed (no divergence), every cycle was completed within the run, the platform
    settled within settle_tolerance at every pick and place before the dwell ended, and no
    joint's command reached the torque limit."""
    if row["status"] != "complete":
        return "diverged"
    if row.get("cycle_time_s") is None:
        return "not a pick_place run"
    if row["cycles_completed"] < 1:
        return "no cycle completed within the run"
    if not row["settled"]:
        return "not settled within the dwell"
    if row["torque_limit_time_s"] > 0:
        return "torque limit reached"
    return None


@register("min_cycle_time", label="cycle time if every constraint holds (s)")
def min_cycle_time(rows: Sequence[Row], spec: ObjectiveSection) -> float:
    """The longest cycle time (s) over the trial's runs if every run meets every constraint
    (cycle_problem); otherwise diverged_penalty plus the picks per second of the fastest run,
    so that among infeasible trials the slower ones (nearer feasibility) rank better. Meant
    for a tune study over trajectory.scale: the shortest cycle each controller holds."""
    if all(cycle_problem(row) is None for row in rows):
        return max(float(row["cycle_time_s"]) for row in rows)
    fastest = max(float(row.get("picks_per_minute") or 0.0) for row in rows)
    return spec.diverged_penalty + fastest / 60.0
