"""The Table IV fit report: a small suite (two readings, two trials, 1.5 s runs) run through the
CLI, its printed and summary figures recomputed by hand from the Parquet rows, the re-run best
trial compared with the trial's own rows, and the singularity margins with the workspace
analysis (which computes them from the platform position through its own IK)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from delta_sim.cli.main import main
from delta_sim.workspace.measures import evaluate
from delta_sim.workspace.spec import WorkspaceSpec

ROOT = Path(__file__).parent.parent
CONVENTIONAL = ["pd", "pid", "pd_disturbed", "pid_disturbed"]


def _fit_study(folder: Path, reading: str, own: dict) -> str:
    data = {
        "name": f"fit_{reading}",
        "scenario": str(ROOT / "scenarios" / "table4" / f"{reading}.yaml"),
        "set": {"duration": 1.5, "disturbances[0].profile.start": 0.5},
        "runs_per_task": 4,
        "tune": {
            "controllers": CONVENTIONAL,
            "mode": "joint",
            "trials": 2,
            "batch": 2,
            "n_startup_trials": 2,
            "seed": 3,
            "objective": {"name": "reference_match", "fitted_runs": CONVENTIONAL},
            "parameters": {
                "controllers[*].gains.kp": {"low": 40.0, "high": 170.0, "log": True},
                **own,
            },
        },
    }
    path = folder / f"fit_{reading}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path.name


@pytest.fixture(scope="module")
def suite_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("suite")
    studies = [
        _fit_study(folder, "mass_scale", {"model.mass_scale": {"low": 0.9, "high": 1.1}}),
        _fit_study(folder, "on_trajectory", {"controllers[*].gains.ki": {"low": 1, "high": 20}}),
    ]
    suite = folder / "suite.yaml"
    suite.write_text(yaml.safe_dump({"name": "suite", "report": "table4", "studies": studies}))
    out = folder / "out"
    capsys_out = folder / "printed.txt"
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(["study", str(suite), "--out", str(out), "--workers", "1", "--no-progress"])
    capsys_out.write_text(buffer.getvalue())
    return code, buffer.getvalue(), out


def _by_hand(rows: list[dict], fitted: list[str]) -> dict:
    rel = {
        r["controller"]: np.abs(np.subtract(r["iae_rad"], r["reference_iae_rad"]))
        / np.abs(r["reference_iae_rad"])
        for r in rows
    }
    every = np.concatenate(list(rel.values()))
    fit = np.concatenate([rel[n] for n in fitted])
    pred = np.concatenate([rel[n] for n in rel if n not in fitted])

    def total(name: str) -> float:
        return float(sum(next(r["iae_rad"] for r in rows if r["controller"] == name)))

    disturbed = [r for r in rows if r["controller"].endswith("_disturbed")]
    j = np.sum([r["iae_rad"] for r in disturbed], axis=0)
    return {
        "n_numbers": every.size,
        "median_rel_error": float(np.median(every)),
        "max_rel_error": float(np.max(every)),
        "within_10": int(np.sum(every <= 0.10)),
        "within_25": int(np.sum(every <= 0.25)),
        "n_fitted": fit.size,
        "n_predicted": pred.size,
        "fitted_median_rel_error": float(np.median(fit)),
        "predicted_median_rel_error": float(np.median(pred)),
        "undisturbed": total("pid") / total("pd"),
        "disturbed": total("pid_disturbed") / total("pd_disturbed"),
        "j2": float(j[1] / ((j[0] + j[2]) / 2)),
        "peak": max(max(r["peak_torque_nm"]) for r in rows),
    }


def test_suite_summary_equals_the_figures_recomputed_from_the_parquet_rows(suite_run) -> None:
    code, printed, out = suite_run
    assert code == 0
    rows = pq.read_table(out / "suite.parquet").to_pylist()
    summary = json.loads((out / "suite.summary.json").read_text())
    assert [f["reading"] for f in summary["fits"]] == ["mass_scale", "on_trajectory"]
    for fit in summary["fits"]:
        mine = [r for r in rows if r["reading"] == fit["reading"]]
        assert len(mine) == 8
        hand = _by_hand(mine, CONVENTIONAL)
        m = fit["match"]
        assert (m["n_numbers"], m["n_fitted"], m["n_predicted"]) == (24, 12, 12)
        assert m["n_parameters"] == 2
        for key in ("median_rel_error", "max_rel_error", "fitted_median_rel_error"):
            assert m[key] == pytest.approx(hand[key], rel=1e-12)
        assert m["predicted_median_rel_error"] == pytest.approx(hand["predicted_median_rel_error"])
        assert (m["within_10"], m["within_25"]) == (hand["within_10"], hand["within_25"])
        assert m["pid_pd_undisturbed"][0] == pytest.approx(hand["undisturbed"], rel=1e-12)
        assert m["pid_pd_disturbed"][0] == pytest.approx(hand["disturbed"], rel=1e-12)
        assert m["j2_ratio_disturbed"][0] == pytest.approx(hand["j2"], rel=1e-12)
        assert fit["peak_torque_nm"] == pytest.approx(hand["peak"], rel=1e-12)
        line = next(x for x in printed.splitlines() if x.startswith(fit["reading"] + " "))
        assert f"{hand['median_rel_error']:.3f}" in line and "12/12" in line
        assert f"{hand['within_25']}/24" in line


def test_best_trial_rerun_equals_the_trials_own_rows(suite_run) -> None:
    _, _, out = suite_run
    rows = pq.read_table(out / "suite.parquet").to_pylist()
    for study in ("fit_mass_scale", "fit_on_trajectory"):
        summary = json.loads((out / f"{study}.summary.json").read_text())
        best = summary["tuning"]["groups"]["joint"]["best_trial"]
        trial = [
            r
            for r in pq.read_table(out / f"{study}.parquet").to_pylist()
            if r.get("trial") == best and r.get("group") == "joint"
        ]
        rerun = {r["controller"]: r for r in rows if r["study"] == study}
        assert len(trial) == 4
        for r in trial:
            assert rerun[r["controller"]]["iae_rad"] == r["iae_rad"]


def test_reference_margin_equals_the_workspace_measure_along_eq37(suite_run) -> None:
    from delta_sim.model.trajectory import paper_eq37

    _, _, out = suite_run
    fit = json.loads((out / "suite.summary.json").read_text())["fits"][0]
    t = np.arange(0.0, 1.5, 0.001)
    maps = evaluate(paper_eq37()(t).p, WorkspaceSpec())
    along = float(np.min(np.fmin(maps.inverse, maps.direct)))
    assert fit["reference_margin"] == pytest.approx(along, rel=1e-3)
    assert 0 < fit["min_margin"] <= 1


def test_a_cut_or_damaged_best_run_cache_is_repaired_or_refused(suite_run, tmp_path, capsys):
    """suite.best.jsonl is a journal like a study's (delta_sim.study.journal): its cut last
    line is dropped with one warning and redone; a damaged first line is refused, exit 3."""
    import shutil

    _, _, out = suite_run
    mine = tmp_path / "out"
    shutil.copytree(out, mine)
    suite = out.parent / "suite.yaml"
    cache = mine / "suite.best.jsonl"
    data = cache.read_bytes()
    lines = data.splitlines(keepends=True)
    assert len(lines) == 2
    cache.write_bytes(data[: len(lines[0]) + len(lines[1]) // 2])
    args = ["study", str(suite), "--out", str(mine), "--workers", "1", "--no-progress"]
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if "suite.best.jsonl" in line]
    assert len(notes) == 1 and notes[0].startswith("delta_sim: warning: "), err
    assert [json.loads(line)["key"] for line in cache.read_text().splitlines()] == [
        json.loads(line)["key"] for line in lines
    ]
    cache.write_bytes(b"{oops\n" + lines[1])
    assert main(args) == 3
    err = capsys.readouterr().err
    assert f"{cache} line 1 is damaged" in err and "Traceback" not in err, err
