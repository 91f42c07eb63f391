"""Table IV fits: each reading's best tuning trial run on all its runs and set beside the paper.

A fit study (studies/table4/*.yaml) tunes at most three parameters of one reading of Table IV
on some of its runs (the objective `reference_match`, delta_sim.study.objectives). Here the best
trial's parameters are set on the reading's base scenario with every controller (the fuzzy
runs included, which the trials did not run), those runs are simulated once, and compared with
their reference_iae_rad by delta_sim.paper.reference.reference_match: the numbers the fit was
tuned on are "fitted", the others "predicted". Beside the figures, what the fit asks of the
robot: the largest applied torque against the largest the reference itself needs (inverse
dynamics, Eq. 27), and the smallest singularity measure (kinematics.singularity, min of inverse
and direct, 0 at a singularity) along the motion the runs actually made against the reference's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from delta_sim.experiment.scenario import parse_scenario
from delta_sim.model import dynamics, kinematics
from delta_sim.paper.reference import ReferenceMatch, reference_match
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.metrics import metrics_of
from delta_sim.sim.result import RunResult
from delta_sim.study.spec import Study
from delta_sim.study.tasks import Row, time_saturated

__all__ = [
    "EDGE_MARGIN",
    "INTEGRAL_KINDS",
    "ReadingFit",
    "best_runs",
    "every_controller",
    "fit_of",
    "format_fits",
    "motion_margin",
]

EDGE_MARGIN = 0.1
"""A singularity measure below this is "near the workspace edge" (workspace.WorkspaceSpec's
default usable margin)."""


@dataclass(frozen=True)
class ReadingFit:
    """One reading's fit. parameters: the best trial's values (None: no trial completed, the
    base scenario's values are used); trials: finished trials. peak_torque_nm: largest applied
    torque of any run; reference_torque_nm: largest torque the reference needs (Eq. 27 on the
    plant's parameters). min_margin: smallest singularity measure along the runs' motion;
    reference_margin: along the reference. diverged: runs that did not complete."""

    reading: str
    study: str
    parameters: dict[str, float] | None
    trials: int
    match: ReferenceMatch
    peak_torque_nm: float
    reference_torque_nm: float
    min_margin: float
    reference_margin: float
    diverged: int

    @property
    def near_edge(self) -> bool:
        return self.min_margin < EDGE_MARGIN

    @property
    def torque_ratio(self) -> float:
        """Peak applied torque over the reference's peak torque."""
        return self.peak_torque_nm / self.reference_torque_nm

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["match"] = {k: v for k, v in asdict(self.match).items() if k != "per_run"}
        out["near_edge"] = self.near_edge
        out["torque_ratio"] = self.torque_ratio
        return out


def motion_margin(q: Any, p: Any, geometry: Any) -> float:
    """Smallest of the inverse and direct singularity measures over the samples (q, p)."""
    s = kinematics.singularity(np.asarray(q, float), np.asarray(p, float), geometry)
    return float(np.min(np.fmin(s.inverse, s.direct)))


INTEGRAL_KINDS = ("pid", "fuzzy_pid")


def every_controller(data: Mapping[str, Any], parameters: Mapping[str, float]) -> dict[str, Any]:
    """The parameters with each `controllers[*].` path spelled out per controller of data,
    `gains.ki` only on the controllers with an integral (a PD entry ignores K_I, and a fuzzy PD
    entry's upper bound for it is 0, which a tuned K_I would exceed)."""
    out: dict[str, Any] = {}
    prefix = "controllers[*]."
    for path, value in parameters.items():
        if not path.startswith(prefix):
            out[path] = value
            continue
        rest = path[len(prefix) :]
        for c in data["controllers"]:
            if rest.startswith("gains.ki") and c["kind"] not in INTEGRAL_KINDS:
                continue
            out[f"controllers[{c['name']}].{rest}"] = value
    return out


def best_runs(
    study: Study, parameters: Mapping[str, float] | None
) -> tuple[list[Row], list[RunResult], Any]:
    """The base scenario with the parameters set on every controller (every_controller),
    simulated: one row per run (its metrics, kind and reference_iae_rad, as a study row), the
    results, the scenario."""
    values = every_controller(study.base_data, parameters or {})
    variant = study.variant("best", 0, values)
    scenario = parse_scenario(variant.data, f"{study.source}: best trial")
    results = simulate_batch(scenario.jobs(), nthread=1)
    rows = []
    for spec, result in zip(variant.data["controllers"], results, strict=True):
        row: Row = metrics_of(result).to_dict()
        row.update(
            controller=spec["name"],
            kind=spec["kind"],
            reference_iae_rad=spec.get("reference_iae_rad"),
            values_json=variant.values,
            time_saturated_s=time_saturated(
                result, scenario.plant.torque_limit, 1.0 / scenario.control_rate
            ),
        )
        rows.append(row)
    return rows, results, scenario


def fit_of(
    study: Study,
    reading: str,
    parameters: Mapping[str, float] | None,
    trials: int,
    rows: Sequence[Row],
    results: Sequence[RunResult],
    scenario: Any,
) -> ReadingFit:
    """A ReadingFit from the best trial's rows and results (best_runs)."""
    tune = study.spec.tune
    fitted = tune.objective.fitted_runs if tune is not None else None
    n_parameters = len(tune.parameters) if tune is not None else 0
    match = reference_match(rows, fitted_runs=fitted, n_parameters=n_parameters)
    params = scenario.plant_spec().params
    margins, ref_margins, ref_torque = [], [], 0.0
    for result in results:
        n = result.n
        margins.append(motion_margin(result.q[:n], result.p[:n], params.geometry))
        ref_margins.append(motion_margin(result.q_d[:n], result.p_d[:n], params.geometry))
        torque = dynamics.trajectory_torques(
            scenario.reference(), result.t[:n], params, scenario.branch
        )
        ref_torque = max(ref_torque, float(np.max(np.abs(torque))))
    return ReadingFit(
        reading=reading,
        study=study.name,
        parameters=None if parameters is None else dict(parameters),
        trials=trials,
        match=match,
        peak_torque_nm=max(float(np.max(r["peak_torque_nm"])) for r in rows),
        reference_torque_nm=ref_torque,
        min_margin=min(margins),
        reference_margin=min(ref_margins),
        diverged=sum(r["status"] != "complete" for r in rows),
    )


def _ratio(pair: Sequence[float] | None) -> str:
    return "-" if pair is None else f"{pair[0]:.3f} ({pair[1]:.3f})"


def _short_path(path: str) -> str:
    return path.replace("controllers[*].gains.", "").replace("disturbances[0].", "d.")


def _params(parameters: Mapping[str, float] | None) -> str:
    if parameters is None:
        return "none completed"
    return ", ".join(f"{_short_path(k)} {v:.4g}" for k, v in parameters.items())


def format_fits(fits: Sequence[Mapping[str, Any]]) -> str:
    """The fit table (one row per reading) as printed, from ReadingFit.to_dict() mappings."""
    from delta_sim.study.report import _table

    header = [
        "reading",
        "fitted parameters",
        "trials",
        "fit/pred",
        "median",
        "max",
        "<=10%",
        "<=25%",
        "fit med",
        "pred med",
        "PID/PD und (paper)",
        "PID/PD dist (paper)",
        "j2/j1,j3 dist (paper)",
        "peak N.m (ref)",
        "min margin (ref)",
        "edge?",
    ]
    body = []
    for f in fits:
        m = f["match"]

        def med(x: float | None) -> str:
            return "-" if x is None else f"{x:.3f}"

        body.append(
            [
                f["reading"],
                _params(f["parameters"]),
                str(f["trials"]),
                f"{m['n_fitted']}/{m['n_predicted']}",
                f"{m['median_rel_error']:.3f}",
                f"{m['max_rel_error']:.3f}",
                f"{m['within_10']}/{m['n_numbers']}",
                f"{m['within_25']}/{m['n_numbers']}",
                med(m["fitted_median_rel_error"]),
                med(m["predicted_median_rel_error"]),
                _ratio(m["pid_pd_undisturbed"]),
                _ratio(m["pid_pd_disturbed"]),
                _ratio(m["j2_ratio_disturbed"]),
                f"{f['peak_torque_nm']:.2f} ({f['reference_torque_nm']:.2f})",
                f"{f['min_margin']:.3f} ({f['reference_margin']:.3f})",
                "yes" if f["near_edge"] else "no",
            ]
        )
    notes = [
        "",
        "median / max: relative error |IAE - paper| / paper over all the reading's numbers "
        "(Table IV: 24); fit/pred: numbers the fit was tuned on / numbers it predicted; "
        "fit med, pred med: median relative error of each; ratios are sums over joints, the "
        "paper's in brackets; peak: largest applied torque of any run (the reference's own "
        "peak, Eq. 27, in brackets); min margin: smallest singularity measure along the runs' "
        f"motion (along the reference in brackets); edge?: min margin < {EDGE_MARGIN}.",
    ]
    return "Table IV fits, best trial per reading on all its runs:\n" + "\n".join(
        [_table(header, body), *notes]
    )
