"""How close a set of runs comes to the paper's 24 Table IV readings.

reference_match compares each run's measured IAE per joint (rad s) with its reference figures
(relative error |measured - reference| / |reference|), splits the numbers a fit was tuned on
from those it predicts, and gives the table's own summaries beside the measured ones: the
PID/PD ratios (sums over joints) and joint 2 over the mean of joints 1 and 3 under the
disturbance. runs_from_metrics reads the runs from a metrics.json document, paper_runs gives
Table IV itself as runs. Pure functions of their arguments: the fit studies
(delta_sim.study.objectives, delta_sim.study.reading_fit) and the command line
(delta_sim.paper.report) share them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delta_sim.paper.readings import PAPER_TABLE4, j2_ratio, per_joint

__all__ = ["ReferenceMatch", "paper_runs", "reference_match", "runs_from_metrics"]


@dataclass(frozen=True)
class ReferenceMatch:
    """A set of runs against their reference figures (Table IV), one number per run and joint.

    Relative error |measured - reference| / |reference|. fitted: the numbers a fit tuned its
    parameters on (n_parameters of them); predicted: the others, which the fit did not see.
    Ratios (sums over joints) are None when the runs lack a PD or PID entry of that kind;
    j2_ratio_disturbed is joint 2 over the mean of joints 1 and 3, summed over disturbed runs.
    Each ratio comes as (measured, paper). peak_torque_nm: the largest applied torque of any
    run (N.m) when the runs carry "peak_torque_nm", to tell a fit that needs torques beyond the
    trajectory's.
    """

    n_numbers: int
    median_rel_error: float
    max_rel_error: float
    within_10: int
    within_25: int
    n_parameters: int
    n_fitted: int
    n_predicted: int
    fitted_median_rel_error: float | None
    predicted_median_rel_error: float | None
    predicted_max_rel_error: float | None
    pid_pd_undisturbed: tuple[float, float] | None
    pid_pd_disturbed: tuple[float, float] | None
    j2_ratio_disturbed: tuple[float, float] | None
    peak_torque_nm: float | None = None
    worst: str = ""
    per_run: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    @property
    def objective(self) -> float:
        """What a fit minimises: the median relative error over the numbers it fits."""
        value = self.fitted_median_rel_error
        return self.median_rel_error if value is None else value


def _kind_sums(runs: Sequence[Mapping[str, Any]], key: str, disturbed: bool) -> dict[str, float]:
    sums: dict[str, float] = {}
    for run in runs:
        if bool(run["disturbed"]) == disturbed and run.get("kind") in ("pd", "pid"):
            sums[run["kind"]] = float(np.sum(run[key]))
    return sums


def _pid_pd(runs: Sequence[Mapping[str, Any]], disturbed: bool) -> tuple[float, float] | None:
    measured = _kind_sums(runs, "iae_rad", disturbed)
    paper = _kind_sums(runs, "reference_iae_rad", disturbed)
    if not ({"pd", "pid"} <= measured.keys()):
        return None
    return measured["pid"] / measured["pd"], paper["pid"] / paper["pd"]


def reference_match(
    runs: Sequence[Mapping[str, Any]],
    fitted_runs: Sequence[str] | None = None,
    n_parameters: int = 0,
) -> ReferenceMatch:
    """Compare runs with their reference figures.

    runs: one mapping per run with "controller" (the run's name), "iae_rad" (3 measured IAE,
    rad s), "reference_iae_rad" (3 figures or None: such runs are left out), "disturbed" (bool)
    and optionally "kind" ("pd", "pid", "fuzzy_pd", "fuzzy_pid"; needed for the PID/PD ratios)
    and "peak_torque_nm" (3 values, N.m).
    runs_from_metrics builds them from a metrics.json document. fitted_runs: the names of the
    runs whose numbers a fit was tuned on (None: all of them, so nothing is predicted);
    n_parameters: how many parameters that fit tuned. Pure: no file, no state.
    """
    used = [r for r in runs if r.get("reference_iae_rad") is not None]
    if not used:
        raise ValueError("no run has reference_iae_rad: nothing to compare")
    names = {str(r["controller"]) for r in used}
    fitted = names if fitted_runs is None else set(fitted_runs)
    unknown = sorted(fitted - names)
    if unknown:
        raise ValueError(f"fitted_runs names runs without references: {', '.join(unknown)}")
    errors: list[float] = []
    fit_err: list[float] = []
    pred_err: list[float] = []
    per_run: dict[str, tuple[float, float, float]] = {}
    worst, worst_err = "", -1.0
    for run in used:
        measured = np.asarray(run["iae_rad"], dtype=float)
        reference = np.asarray(run["reference_iae_rad"], dtype=float)
        if measured.shape != (3,) or reference.shape != (3,):
            raise ValueError(f"run {run['controller']!r}: need 3 IAE values and 3 references")
        if np.any(reference == 0.0):
            raise ValueError(f"run {run['controller']!r}: a reference of 0 has no relative error")
        rel = np.abs(measured - reference) / np.abs(reference)
        per_run[str(run["controller"])] = per_joint(rel)
        errors.extend(rel.tolist())
        (fit_err if run["controller"] in fitted else pred_err).extend(rel.tolist())
        j = int(np.argmax(rel))
        if rel[j] > worst_err:
            worst, worst_err = f"{run['controller']} joint {j + 1}", float(rel[j])
    rel_all = np.asarray(errors)
    disturbed = [r for r in used if r["disturbed"]]
    j2 = None
    if disturbed:
        measured_sum = np.sum([r["iae_rad"] for r in disturbed], axis=0)
        paper_sum = np.sum([r["reference_iae_rad"] for r in disturbed], axis=0)
        j2 = (j2_ratio(measured_sum), j2_ratio(paper_sum))
    peaks = [float(np.max(r["peak_torque_nm"])) for r in used if r.get("peak_torque_nm")]
    return ReferenceMatch(
        n_numbers=len(errors),
        median_rel_error=float(np.median(rel_all)),
        max_rel_error=float(np.max(rel_all)),
        within_10=int(np.sum(rel_all <= 0.10)),
        within_25=int(np.sum(rel_all <= 0.25)),
        n_parameters=n_parameters,
        n_fitted=len(fit_err),
        n_predicted=len(pred_err),
        fitted_median_rel_error=float(np.median(fit_err)) if fit_err else None,
        predicted_median_rel_error=float(np.median(pred_err)) if pred_err else None,
        predicted_max_rel_error=float(np.max(pred_err)) if pred_err else None,
        pid_pd_undisturbed=_pid_pd(used, disturbed=False),
        pid_pd_disturbed=_pid_pd(used, disturbed=True),
        j2_ratio_disturbed=j2,
        peak_torque_nm=max(peaks) if peaks else None,
        worst=worst,
        per_run=per_run,
    )


def runs_from_metrics(document: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The runs of a metrics.json document (`python -m delta_sim run`), each with its
    controller's kind and reference_iae_rad from the resolved scenario stored beside them."""
    controllers = {c["name"]: c for c in document["scenario"]["controllers"]}
    out = []
    for run in document["runs"]:
        spec = controllers.get(run["controller"], {})
        out.append(
            {
                "controller": run["controller"],
                "kind": spec.get("kind"),
                "disturbed": bool(spec.get("disturbed", run.get("disturbed", False))),
                "iae_rad": list(run["iae_rad"]),
                "reference_iae_rad": spec.get("reference_iae_rad"),
                "peak_torque_nm": run.get("peak_torque_nm"),
            }
        )
    return out


def paper_runs() -> list[dict[str, Any]]:
    """Table IV itself as runs (measured = reference), e.g. to check reference_match."""
    return [
        {"controller": name, "kind": r.kind, "disturbed": r.disturbed,
         "iae_rad": list(r.iae_rad), "reference_iae_rad": list(r.iae_rad)}
        for name, r in PAPER_TABLE4.items()
    ]  # fmt: skip
