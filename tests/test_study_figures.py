"""A study's figures against its own data: three tiny studies are run (a Monte Carlo, a sweep
in which some runs diverge, a tuning) and each figure's content is compared with what the
Parquet table and the study file hold, computed here without delta_sim: the box plot's medians,
the paired differences, the sweep's x values and diverged crosses, the tuning history's
objective values and the importances' parameters. Then `plot` on a Parquet file and a folder,
and the errors a user can meet."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pyarrow.parquet as pq
import pytest

from delta_sim.cli.main import main
from delta_sim.study.executors import SerialExecutor
from delta_sim.study.figures import (
    feasible_limits,
    iae_distribution,
    iae_sweep,
    read_study_output,
    tuning_figures,
)
from delta_sim.study.runner import run_study
from delta_sim.study.spec import parse_study

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")
SHORT = {"duration": 0.3, "disturbances[0].profile.start": 0.05}
MAGNITUDES = [0.0, 1.0, 12.0]  # 12 N.m makes both controllers diverge within 0.3 s
STUDIES = {
    "mc": {
        "name": "mc",
        "scenario": BASE,
        "set": {**SHORT, "duration": 0.2},
        "controllers": ["pd", "pid", "fuzzy_pid"],
        "random": {
            "samples": 5,
            "seed": 3,
            "parameters": {
                "plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.3},
                "disturbances[0].magnitude[*]": {"dist": "uniform", "low": 0.0, "high": 1.5},
            },
        },
    },
    "sweep": {
        "name": "sweep",
        "scenario": BASE,
        "set": SHORT,
        "controllers": ["pd", "fuzzy_pid"],
        "grid": {"disturbances[0].magnitude[*]": MAGNITUDES},
    },
    "tn": {
        "name": "tn",
        "scenario": BASE,
        "set": {**SHORT, "duration": 0.1},
        "controllers": ["pd", "pid"],
        "tune": {
            "controllers": ["pd"],
            "trials": 4,
            "batch": 2,
            "n_startup_trials": 2,
            "seed": 5,
            "parameters": {
                "controllers[*].gains.kp": {"low": 20.0, "high": 400.0, "log": True},
                "controllers[*].gains.kd": {"low": 4.0, "high": 60.0, "log": True},
            },
        },
    },
}


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("studies")
    for name, data in STUDIES.items():
        run_study(parse_study(data, f"<{name}>"), folder, SerialExecutor(), show_progress=False)
    return folder


def _rows(outputs: Path, name: str) -> list[dict]:
    return pq.read_table(outputs / f"{name}.parquet").to_pylist()


def test_box_plot_medians_are_the_parquets_medians_and_the_pairs_its_differences(outputs):
    rows = _rows(outputs, "mc")
    fig = iae_distribution(read_study_output(outputs / "mc.parquet"))
    box, pairs = fig.axes
    names = ["pd", "pid", "fuzzy_pid"]
    for name in names:
        (median,) = [line for line in box.get_lines() if line.get_gid() == f"{name}:median"]
        iae = [r["iae_total_rad"] for r in rows if r["controller"] == name]
        assert len(iae) == 5
        assert np.allclose(median.get_ydata(), np.median(iae), rtol=1e-12)
    labels = [t.get_text().split("\n")[0] for t in box.get_xticklabels()]
    assert labels == ["PD", "PID", "Fuzzy-PID"]
    # Each pair's point: the mean over the samples of IAE_b - IAE_a, from the rows.
    by = {(r["controller"], r["variant"]): r["iae_total_rad"] for r in rows}
    samples = sorted({r["variant"] for r in rows})
    summary = json.loads((outputs / "mc.summary.json").read_text())
    for a, b in [("pd", "pid"), ("pd", "fuzzy_pid"), ("pid", "fuzzy_pid")]:
        (point,) = [line for line in pairs.get_lines() if line.get_gid() == f"{b}-{a}:mean_diff"]
        mean = np.mean([by[(b, s)] - by[(a, s)] for s in samples])
        assert point.get_xdata()[0] == pytest.approx(mean, rel=1e-12)
        # Its interval: the summary's bootstrap bounds, around the mean.
        entry = next(p for p in summary["paired"] if (p["a"], p["b"]) == (a, b))
        (ci,) = [c for c in pairs.collections if c.get_gid() == f"{b}-{a}:ci"]
        (segment,) = ci.get_segments()
        assert np.allclose(segment[:, 0], [entry["ci_low"], entry["ci_high"]], rtol=1e-12)
        assert entry["ci_low"] < mean < entry["ci_high"]
    plt.close("all")


def test_sweep_x_values_are_the_grid_and_crosses_the_diverged_runs(outputs):
    rows = _rows(outputs, "sweep")
    path = "disturbances[0].magnitude[*]"
    diverged = [r for r in rows if r["status"] == "diverged"]
    assert {r[path] for r in diverged} == {12.0}  # the study diverges where it should
    fig = iae_sweep(read_study_output(outputs / "sweep.parquet"))
    (ax,) = fig.axes
    assert ax.get_xlabel() == path
    for name in ("pd", "fuzzy_pid"):
        lines = {line.get_gid(): line for line in ax.get_lines()}
        complete = sorted(
            (r for r in rows if r["controller"] == name and r["status"] == "complete"),
            key=lambda r: r[path],
        )
        assert list(lines[f"{name}:complete"].get_xdata()) == [
            m for m in MAGNITUDES if any(r[path] == m for r in complete)
        ]
        assert list(lines[f"{name}:complete"].get_ydata()) == [r["iae_total_rad"] for r in complete]
        mine = [r for r in diverged if r["controller"] == name]
        cross = lines[f"{name}:diverged"]
        assert list(cross.get_xdata()) == [r[path] for r in mine]
        assert list(cross.get_ydata()) == [r["iae_total_rad"] for r in mine]
        texts = {t.get_text() for t in ax.texts}
        assert {f"{r['duration_s']:.2f} s" for r in mine} <= texts
        assert all(r["duration_s"] < 0.3 for r in mine)
    plt.close("all")


def test_tuning_history_is_each_trials_objective_and_importances_its_parameters(outputs):
    rows = _rows(outputs, "tn")
    figures = dict(tuning_figures(read_study_output(outputs / "tn.parquet")))
    assert set(figures) == {"tuning_history_pd", "tuning_importances_pd"}
    # Objective iae_sum: the trial's IAE sums added over its runs (here one condition, one run).
    per_trial: dict[int, float] = {}
    for r in rows:
        if r["group"] == "pd":
            per_trial[r["trial"]] = per_trial.get(r["trial"], 0.0) + r["iae_total_rad"]
    assert sorted(per_trial) == [0, 1, 2, 3]
    (ax,) = figures["tuning_history_pd"].axes
    (points,) = [c for c in ax.collections if c.get_label().startswith("IAE sum")]
    xy = points.get_offsets()
    assert list(xy[:, 0]) == sorted(per_trial)
    assert np.allclose(xy[:, 1], [per_trial[t] for t in sorted(per_trial)], rtol=1e-12)
    (ax,) = figures["tuning_importances_pd"].axes
    labels = {t.get_text() for t in ax.get_yticklabels()}
    assert labels == set(STUDIES["tn"]["tune"]["parameters"])
    plt.close("all")


def test_plot_writes_each_studys_figures_from_a_parquet_or_a_folder(outputs, tmp_path, capsys):
    assert main(["plot", str(outputs / "mc.parquet"), "--out", str(tmp_path / "one")]) == 0
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == ["iae_distribution.png"]
    folder = tmp_path / "all"
    shutil.copytree(outputs, folder)
    assert main(["plot", str(folder), "--format", "svg"]) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in (folder / "sweep_figures").iterdir()) == ["iae_sweep.svg"]
    assert sorted(p.name for p in (folder / "tn_figures").iterdir()) == [
        "tuning_history_pd.svg",
        "tuning_importances_pd.svg",
    ]
    assert "wrote 2 figures of study tn" in printed
    assert main(["plot", str(folder / "tn.parquet"), "--only", "tuning_history"]) == 0
    assert [p.name for p in (folder / "tn_figures").glob("*.png")] == ["tuning_history_pd.png"]


def test_plot_errors_name_what_is_wrong(outputs, tmp_path, capsys):
    assert main(["plot", str(outputs / "mc.parquet"), "--only", "fig8"]) == 2
    assert "unknown study figure fig8" in capsys.readouterr().err
    alone = tmp_path / "alone.parquet"
    shutil.copy(outputs / "mc.parquet", alone)
    assert main(["plot", str(alone)]) == 5
    assert "no alone.summary.json beside it" in capsys.readouterr().err
    workspace = tmp_path / "ws"
    workspace.mkdir()
    (workspace / "workspace.json").write_text("{}")
    assert main(["plot", str(workspace)]) == 5
    assert "is the output of `workspace`" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "missing.parquet")]) == 5
    assert "missing.parquet: no such file" in capsys.readouterr().err
    broken = tmp_path / "broken.parquet"
    broken.write_bytes(b"not parquet")
    shutil.copy(outputs / "mc.summary.json", tmp_path / "broken.summary.json")
    assert main(["plot", str(broken)]) == 5
    assert "not a readable Parquet file" in capsys.readouterr().err


def test_a_tuning_history_leaves_the_diverged_trials_penalties_above_its_axis() -> None:
    """Limits from the trials without diverged runs alone, with 8 % margins (worked out by
    hand); nothing to change when no trial diverged or every one did."""
    scored = [(0.30, False), (101.0, True), (0.10, False), (0.20, False), (100.5, True)]
    lo, hi = feasible_limits(scored)
    assert lo == pytest.approx(0.10 - 0.016) and hi == pytest.approx(0.30 + 0.016)
    assert feasible_limits([(0.3, False), (0.1, False)]) is None
    assert feasible_limits([(100.0, True)]) is None
    assert feasible_limits([(2.0, False), (100.0, True)]) == pytest.approx((1.84, 2.16))
