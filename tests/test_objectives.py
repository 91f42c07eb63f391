"""Tuning objectives: `reference_match` against the median relative error written out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from delta_sim.study.objectives import OBJECTIVES, check_objective
from delta_sim.study.schema import ObjectiveSection


def _row(name: str, kind: str, iae, ref, status="complete", disturbed=False) -> dict:
    return {
        "controller": name,
        "kind": kind,
        "disturbed": disturbed,
        "iae_rad": list(iae),
        "reference_iae_rad": list(ref),
        "status": status,
        "peak_torque_nm": [1.0, 2.0, 3.0],
    }


ROWS = [
    _row("pd", "pd", [0.05, 0.04, 0.06], [0.0487, 0.0484, 0.0501]),
    _row("pid", "pid", [0.01, 0.02, 0.009], [0.0089, 0.0078, 0.0082]),
    _row("pd_disturbed", "pd", [0.9, 1.2, 0.7], [0.9494, 0.7993, 0.9695], disturbed=True),
]


def test_reference_match_is_the_median_relative_error_of_the_fitted_runs() -> None:
    objective = OBJECTIVES["reference_match"]
    spec = ObjectiveSection(name="reference_match", fitted_runs=["pd", "pd_disturbed"])
    check_objective(spec)
    rel = [
        abs(m - r) / r
        for row in ROWS
        for m, r in zip(row["iae_rad"], row["reference_iae_rad"], strict=True)
    ]
    fitted = rel[:3] + rel[6:]
    assert objective(ROWS, spec) == pytest.approx(float(np.median(fitted)), rel=1e-14)
    every = ObjectiveSection(name="reference_match")
    assert objective(ROWS, every) == pytest.approx(float(np.median(rel)), rel=1e-14)


def test_reference_match_adds_the_penalty_and_weights() -> None:
    objective = OBJECTIVES["reference_match"]
    spec = ObjectiveSection(name="reference_match", diverged_penalty=7.0)
    rows = [*ROWS[:2], {**ROWS[2], "status": "diverged"}]
    weighted = ObjectiveSection(name="reference_match", weights={"peak_torque_nm": 0.5})
    base = objective(ROWS, ObjectiveSection(name="reference_match"))
    assert objective(rows, spec) == pytest.approx(base + 7.0)
    assert objective(ROWS, weighted) == pytest.approx(base + 3 * 0.5 * 3.0)


def test_reference_match_names_a_fitted_run_without_references() -> None:
    spec = ObjectiveSection(name="reference_match", fitted_runs=["fuzzy_pd"])
    with pytest.raises(ValueError, match="fuzzy_pd"):
        OBJECTIVES["reference_match"](ROWS, spec)
