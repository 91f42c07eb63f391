"""Summary statistics against their definitions written out, and the paired bootstrap against
normal theory on synthetic samples."""

from __future__ import annotations

import math
import re
import statistics
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest

from delta_sim.study.report import (
    describe,
    format_summary,
    paired_bootstrap,
    ran_value,
    summarize,
)
from delta_sim.study.spec import load_study, parse_study

ROOT = Path(__file__).resolve().parents[1]


def _percentile(sorted_x: list[float], q: float) -> float:
    """Linear interpolation between closest ranks (position q/100 * (n - 1))."""
    pos = q / 100 * (len(sorted_x) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_x) - 1)
    return sorted_x[lo] + (pos - lo) * (sorted_x[hi] - sorted_x[lo])


def test_describe_matches_the_definitions() -> None:
    x = [0.31, 0.12, 0.77, 0.45, 0.29, 0.50, 0.08]
    d = describe(x)
    s = sorted(x)
    assert d["n"] == 7
    assert d["mean"] == pytest.approx(statistics.fmean(x), rel=1e-15)
    assert d["std"] == pytest.approx(statistics.stdev(x), rel=1e-14)
    for q in (5, 50, 95):
        assert d[f"p{q}"] == pytest.approx(_percentile(s, q), rel=1e-14)
    assert math.isnan(describe([])["mean"])


def test_paired_bootstrap_agrees_with_normal_theory() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(1.0, 0.3, 400)
    b = a - 0.05 + rng.normal(0.0, 0.1, 400)  # b better by 0.05 on average, paired
    r = paired_bootstrap(a, b, resamples=20_000, seed=1)
    d = b - a
    half = 1.959964 * d.std(ddof=1) / math.sqrt(d.size)
    assert r["mean_diff"] == pytest.approx(d.mean(), rel=1e-12)
    assert r["ci_low"] == pytest.approx(d.mean() - half, abs=0.1 * half)
    assert r["ci_high"] == pytest.approx(d.mean() + half, abs=0.1 * half)
    assert r["b_better"] == pytest.approx(np.mean(d < 0), rel=1e-15)


def test_the_bootstrap_interval_covers_the_true_mean_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(8)
    hits = 0
    trials = 200
    for i in range(trials):
        a = rng.exponential(1.0, 60)
        b = a + rng.normal(0.2, 0.5, 60)
        r = paired_bootstrap(a, b, resamples=1000, seed=i)
        hits += r["ci_low"] <= 0.2 <= r["ci_high"]
    # Binomial(200, 0.95): 4 sigma band; percentile intervals undercover slightly at n = 60.
    assert 0.95 * trials - 4 * math.sqrt(trials * 0.95 * 0.05) - 4 <= hits <= trials


def test_the_summary_pairs_controllers_as_b_minus_a_with_the_known_sign_and_size() -> None:
    """Synthetic rows of a Monte Carlo study with a known answer: over 50 samples, "slow" has an
    IAE 0.3 rad s above "fast" on every sample (plus sample noise shared by both), "tie" equals
    "fast" exactly; one sample of "slow" diverged (left out of its pairs only)."""
    study = load_study(ROOT / "studies" / "robustness.yaml")
    rng = np.random.default_rng(2)
    base = rng.uniform(0.5, 2.0, 50)
    rows, position = [], {"fast": 0, "slow": 1, "tie": 2}
    for k, value in enumerate(base):
        for name, iae in (("fast", value), ("slow", value + 0.3), ("tie", value)):
            status = "diverged" if (name == "slow" and k == 7) else "complete"
            rows.append({"variant": k, "controller": name, "position": position[name],
                         "status": status, "iae_total_rad": iae})  # fmt: skip
    paired = {(p["a"], p["b"]): p for p in summarize(study, rows)["paired"]}
    assert set(paired) == {("fast", "slow"), ("fast", "tie"), ("slow", "tie")}
    for p in paired.values():
        assert p["diff"] == "b - a"
    slower = paired["fast", "slow"]
    assert slower["n"] == 49
    # Every sample's difference is 0.3: mean and both ends of the interval are 0.3; "slow" is
    # never better.
    assert slower["mean_diff"] == pytest.approx(0.3, abs=1e-12)
    assert slower["ci_low"] == pytest.approx(0.3, abs=1e-12)
    assert slower["ci_high"] == pytest.approx(0.3, abs=1e-12)
    assert slower["b_better"] == 0.0
    faster = paired["slow", "tie"]
    assert faster["n"] == 49 and faster["mean_diff"] == pytest.approx(-0.3, abs=1e-12)
    assert faster["b_better"] == 1.0
    tie = paired["fast", "tie"]
    assert tie["n"] == 50 and tie["mean_diff"] == 0.0 and tie["b_better"] == 0.0
    # The text table labels each difference as b - a.
    text = format_summary(summarize(study, rows))
    assert "slow - fast" in text and "fast - slow" not in text


def test_paired_bootstrap_takes_b_minus_a_on_unequal_skewed_samples() -> None:
    a = [1.0, 2.0, 4.0, 8.0]
    b = [1.5, 2.0, 3.0, 9.0]  # differences 0.5, 0, -1, 1: mean 0.125, b better on one of four
    r = paired_bootstrap(a, b, resamples=2000, seed=3)
    assert r["n"] == 4
    assert r["mean_diff"] == pytest.approx(0.125, abs=1e-15)
    assert r["b_better"] == 0.25
    assert -1.0 <= r["ci_low"] <= 0.125 <= r["ci_high"] <= 1.0


def _grid_rows() -> list[dict]:
    """Two grid points of disturbance_sweep.yaml's path, PD and PID: PID diverges at the
    second one after 0.42 s."""
    path = "disturbances[0].magnitude[*]"
    rows = []
    for variant, value in ((0, 0.5), (1, 2.0)):
        for position, name in enumerate(("pd", "pid")):
            diverged = (variant, name) == (1, "pid")
            rows.append({
                "variant": variant, "controller": name, "position": position, path: value,
                "status": "diverged" if diverged else "complete",
                "iae_total_rad": 0.1 * (variant + 1) + 0.01 * position,
                "duration_s": 0.42 if diverged else 4.0,
                "peak_torque_nm": [1.0 + variant, -3.5 * position, 0.25],
                "time_saturated_s": 0.002 * position,
            })  # fmt: skip
    return rows


def test_the_grid_summary_lists_every_point_with_each_controllers_run() -> None:
    study = load_study(ROOT / "studies" / "disturbance_sweep.yaml")
    rows = _grid_rows()
    summary = summarize(study, rows[::-1])  # row order does not matter
    assert "paired" not in summary and "tuning" not in summary
    assert summary["runs"] == 4
    assert summary["status"] == {"complete": 3, "diverged": 1, "failed": 0}
    counts = {name: {k: c[k] for k in ("runs", "complete", "diverged", "failed")}
              for name, c in summary["per_controller"].items()}  # fmt: skip
    assert counts == {"pd": {"runs": 2, "complete": 2, "diverged": 0, "failed": 0},
                      "pid": {"runs": 2, "complete": 1, "diverged": 1, "failed": 0}}  # fmt: skip
    assert summary["per_controller"]["pid"]["iae_total_rad"]["n"] == 1
    path = "disturbances[0].magnitude[*]"
    assert summary["grid"] == [
        {"values": {path: 0.5}, "runs": {
            "pd": {"status": "complete", "iae_total_rad": 0.1, "duration_s": 4.0,
                   "peak_torque_nm": 1.0, "time_saturated_s": 0.0},
            "pid": {"status": "complete", "iae_total_rad": 0.11, "duration_s": 4.0,
                    "peak_torque_nm": 1.0, "time_saturated_s": 0.002}}},
        {"values": {path: 2.0}, "runs": {
            "pd": {"status": "complete", "iae_total_rad": 0.2, "duration_s": 4.0,
                   "peak_torque_nm": 2.0, "time_saturated_s": 0.0},
            "pid": {"status": "diverged", "iae_total_rad": 0.21000000000000002,
                    "duration_s": 0.42, "peak_torque_nm": 2.0, "time_saturated_s": 0.002}}},
    ]  # fmt: skip
    text = format_summary(summary)
    expected = "\n".join([
        "study disturbance_sweep (grid): 4 runs, 3 complete, 1 diverged, 0 failed",
        "",
        "IAE sum over the three joints (Eq. 36, rad s), complete runs:",
        "controller  runs  diverged  failed    mean     std      p5     p50     p95",
        "----------  ----  --------  ------  ------  ------  ------  ------  ------",
        "pd             2         0       0  0.1500  0.0707  0.1050  0.1500  0.1950",
        "pid            2         1       0  0.1100  0.0000  0.1100  0.1100  0.1100",
        "",
        "IAE sum per grid point (rad s; a diverged run shows when it stopped):",
        "disturbances[0].magnitude[*]      pd                 pid",
        "----------------------------  ------  ------------------",
        "0.5                           0.1000              0.1100",
        "2                             0.2000  diverged at 0.42 s",
        "",
        "peak applied torque (N.m) / time a command exceeded the torque limit (s):",
        "disturbances[0].magnitude[*]            pd           pid",
        "----------------------------  ------------  ------------",
        "0.5                           1.00 / 0.000  1.00 / 0.002",
        "2                             2.00 / 0.000  2.00 / 0.002",
        "",
        "physics integrator: RK4 (4 runs)",
    ])  # fmt: skip
    assert text == expected, text


def test_the_tuning_summary_sets_tuned_beside_hand_values_and_orders_worst_first() -> None:
    study = load_study(ROOT / "studies" / "tune_paper.yaml")
    baseline = [
        {"group": "baseline", "controller": c, "condition": cond, "position": i,
         "variant": 0, "status": "complete", "iae_total_rad": iae}
        for i, (c, cond, iae) in enumerate([
            ("pd", "undisturbed", 0.3), ("pd", "disturbed", 0.5),
            ("pid", "undisturbed", 0.5), ("pid", "disturbed", 0.4),
        ])
    ]  # fmt: skip
    best_rows = [
        {"controller": "pd", "condition": "undisturbed", "iae_total_rad": 0.05},
        {"controller": "pd", "condition": "disturbed", "iae_total_rad": 0.15},
    ]
    result = SimpleNamespace(
        group=SimpleNamespace(name="pd", controllers=("pd",)), trials=64, best_trial=17,
        best_value=0.2, best_params={"controllers[*].gains.kp": 900.0}, best_rows=best_rows,
    )  # fmt: skip
    pid_result = SimpleNamespace(
        group=SimpleNamespace(name="pid", controllers=("pid",)), trials=8, best_trial=3,
        best_value=0.7, best_rows=[
            {"controller": "pid", "condition": "undisturbed", "iae_total_rad": 0.3},
            {"controller": "pid", "condition": "disturbed", "iae_total_rad": 0.4},
        ],
        # the hand values: pid's own ki (pd has none), the first magnitude of the disturbance
        best_params={"controllers[*].gains.ki": 20.0, "disturbances[0].magnitude[*]": 0.5},
    )  # fmt: skip
    trial = {"group": "pd", "controller": "pd", "position": 0, "variant": 1,
             "status": "complete", "iae_total_rad": 0.2}  # fmt: skip
    summary = summarize(study, [*baseline, trial], [result, pid_result])
    # per controller: the trials only (the baseline is the hand-gain reference)
    assert list(summary["per_controller"]) == ["pd"]
    assert summary["per_controller"]["pd"]["runs"] == 1
    tuning = summary["tuning"]
    assert tuning["iae_sum_hand"] == {"pd": pytest.approx(0.8), "pid": pytest.approx(0.9)}
    assert tuning["iae_sum_tuned"] == {"pd": pytest.approx(0.2), "pid": pytest.approx(0.7)}
    # worst (largest IAE) first, not by name
    assert tuning["ordering_hand"] == ["pid", "pd"]
    assert tuning["ordering_tuned"] == ["pid", "pd"]
    base = study.base_data
    pid_hand = tuning["groups"]["pid"]["hand_params"]
    assert pid_hand == {
        "controllers[*].gains.ki": base["controllers"][1]["gains"]["ki"],
        "disturbances[0].magnitude[*]": base["disturbances"][0]["magnitude"][0],
    }
    assert pid_hand["controllers[*].gains.ki"] is not None
    assert pid_hand["disturbances[0].magnitude[*]"] is not None
    hand_kp = study.base_data["controllers"][0]["gains"]["kp"]
    assert tuning["groups"]["pd"] == {
        "controllers": ["pd"], "trials": 64, "best_trial": 17, "best_value": 0.2,
        "best_params": {"controllers[*].gains.kp": 900.0},
        "hand_params": {"controllers[*].gains.kp": hand_kp},
        "best_iae_total_rad": {"pd@undisturbed": 0.05, "pd@disturbed": 0.15},
        "hand_iae_total_rad": {"pd@undisturbed": 0.3, "pd@disturbed": 0.5},
    }  # fmt: skip
    text = format_summary(summary)
    assert (
        "\n\ntuned pd (64 trials, best trial 17, objective 0.2000):\n"
        "parameter                   hand     tuned\n"
        "-----------------------  -------  --------\n"
        f"controllers[*].gains.kp  {hand_kp:.4f}  900.0000\n"
        "run@condition   IAE hand  IAE tuned\n"
        "--------------  --------  ---------\n"
        "pd@undisturbed    0.3000     0.0500\n"
        "pd@disturbed      0.5000     0.1500\n"
    ) in text, text
    assert (
        "\n\nIAE sum over the condition set per controller:\n"
        "controller    hand   tuned\n"
        "----------  ------  ------\n"
        "pd          0.8000  0.2000\n"
        "pid         0.9000  0.7000\n"
        "ordering (worst first), hand gains:  pid > pd\n"
        "ordering (worst first), tuned gains: pid > pd"
    ) in text, text


def test_parquet_holds_one_row_per_run_without_private_keys(tmp_path) -> None:
    import pyarrow.parquet as pq

    from delta_sim.study.report import write_parquet

    rows = [
        {"run_id": "0/pd", "iae_rad": [0.1, 0.2, 0.3], "status": "complete", "_private": 1},
        {"run_id": "0/pid", "iae_rad": [0.4, 0.5, 0.6], "status": "diverged", "extra": 2.5},
    ]
    path = write_parquet(rows, tmp_path / "s.parquet")
    assert path == tmp_path / "s.parquet"
    table = pq.read_table(path)
    assert table.column_names == ["run_id", "iae_rad", "status", "extra"]
    assert table.to_pylist() == [
        {"run_id": "0/pd", "iae_rad": [0.1, 0.2, 0.3], "status": "complete", "extra": None},
        {"run_id": "0/pid", "iae_rad": [0.4, 0.5, 0.6], "status": "diverged", "extra": 2.5},
    ]
    assert [p.name for p in tmp_path.iterdir()] == ["s.parquet"]  # no temporary file left
    empty = pq.read_table(write_parquet([], tmp_path / "empty.parquet"))
    assert empty.num_rows == 0 and empty.column_names == ["run_id"]
    assert empty.schema.field("run_id").type == pa.string()


def test_parquet_is_written_beside_its_path_with_the_umask_and_replaced_whole(
    tmp_path, monkeypatch
) -> None:
    """Written to a hidden temporary file in the same folder (so the rename is atomic and no
    *.parquet glob sees a partial file), with the mode a new file gets under the umask; a
    failed write leaves the earlier file and no temporary."""
    import os

    import pyarrow.parquet as pq

    from delta_sim.study import report

    path = tmp_path / "s.parquet"
    report.write_parquet([{"run_id": "a"}], path)
    written: list[str] = []
    real = pq.write_table

    def spy(table, where):
        written.append(where)
        real(table, where)

    monkeypatch.setattr(report.pq, "write_table", spy)
    old = os.umask(0o022)
    try:
        report.write_parquet([{"run_id": "b"}], path)
    finally:
        os.umask(old)
    (tmp,) = written
    assert Path(tmp).parent == tmp_path
    # hidden, and not matched by a *.parquet glob (runtime.atomic's staging names)
    assert Path(tmp).name.startswith(".s.parquet.") and not Path(tmp).name.endswith(".parquet")
    assert (path.stat().st_mode & 0o777) == 0o644
    assert pq.read_table(path).column("run_id").to_pylist() == ["b"]

    def broken(table, where):
        Path(where).write_bytes(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(report.pq, "write_table", broken)
    with pytest.raises(OSError, match="No space"):
        report.write_parquet([{"run_id": "c"}], path)
    assert [p.name for p in tmp_path.iterdir()] == ["s.parquet"]
    assert pq.read_table(path).column("run_id").to_pylist() == ["b"]


def test_a_controller_without_a_complete_run_pairs_with_no_samples_and_lists_show_whole() -> None:
    study = load_study(ROOT / "studies" / "robustness.yaml")
    rows = [
        {"variant": k, "controller": name, "position": i, "iae_total_rad": 1.0 + k,
         "status": ("failed" if k == 2 else "diverged") if name == "bad" else "complete"}
        for k in range(3) for i, name in enumerate(("good", "bad"))
    ]  # fmt: skip
    bad = summarize(study, rows)["per_controller"]["bad"]
    assert (bad["runs"], bad["complete"], bad["diverged"], bad["failed"]) == (3, 0, 2, 1)
    assert bad["iae_total_rad"]["n"] == 0
    (pair,) = summarize(study, rows)["paired"]
    assert (pair["a"], pair["b"], pair["n"]) == ("good", "bad", 0)
    assert math.isnan(pair["mean_diff"]) and math.isnan(pair["ci_low"])
    first_bad = [{**r, "position": 1 - r["position"]} for r in rows]  # the first has none
    (pair,) = summarize(study, first_bad)["paired"]
    assert (pair["a"], pair["b"], pair["n"]) == ("bad", "good", 0)
    # A grid point's list and integer values print whole, floats to 4 significant digits.
    grid = load_study(ROOT / "studies" / "disturbance_sweep.yaml")
    path = "disturbances[0].magnitude[*]"
    summary = summarize(grid, [{**r, path: [0.123456, 2], "variant": 0} for r in rows[:2]])
    assert "\n[0.1235, 2]  " in format_summary(summary)


def test_paired_bootstrap_is_the_percentile_bootstrap_written_out() -> None:
    """Up to 1000 resamples are one draw: B x n indices uniform on the n samples from
    default_rng(seed), each row's mean of b - a, and the (1 - level)/2 and (1 + level)/2
    percentiles of those B means; the defaults are 10,000 resamples, seed 0, level 0.95."""
    rng = np.random.default_rng(12)
    a, b = rng.exponential(1.0, 25), rng.exponential(1.2, 25)
    d = b - a
    for level in (0.95, 0.5):
        idx = np.random.default_rng(7).integers(0, 25, size=(1000, 25))
        means = d[idx].mean(axis=1)
        low, high = np.percentile(means, [50 * (1 - level), 50 * (1 + level)])
        r = paired_bootstrap(a, b, resamples=1000, seed=7, level=level)
        assert r["ci_low"] == pytest.approx(low, rel=1e-12)
        assert r["ci_high"] == pytest.approx(high, rel=1e-12)
    assert paired_bootstrap(a, b) == paired_bootstrap(a, b, resamples=10_000, seed=0, level=0.95)
    assert paired_bootstrap(a, b, seed=3) == paired_bootstrap(a, b, seed=3)  # seeded


def test_every_resample_of_a_constant_difference_has_that_mean() -> None:
    # level 1: the interval is the smallest and largest of all 2500 resample means (three
    # blocks of up to 1000), each of which must be 0.3.
    a = np.linspace(0.0, 1.0, 9)
    r = paired_bootstrap(a, a + 0.3, resamples=2500, seed=1, level=1.0)
    assert r["ci_low"] == pytest.approx(0.3, abs=1e-12)
    assert r["ci_high"] == pytest.approx(0.3, abs=1e-12)
    # Two samples, differences 1 and 0: every sample is drawn, so some resample is all 1s
    # (probability 1/4 each) and some all 0s.
    r = paired_bootstrap([0.0, 0.0], [1.0, 0.0], resamples=2000, seed=2, level=1.0)
    assert (r["ci_low"], r["ci_high"]) == (0.0, 1.0)
    assert r["mean_diff"] == 0.5 and r["b_better"] == 0.0


def test_paired_bootstrap_of_one_and_of_no_sample() -> None:
    r = paired_bootstrap([1.0], [0.75], resamples=100)
    assert r == {"n": 1, "mean_diff": -0.25, "ci_low": -0.25, "ci_high": -0.25, "b_better": 1.0}
    r = paired_bootstrap([], [])
    assert list(r) == ["n", "mean_diff", "ci_low", "ci_high", "b_better"]
    assert r["n"] == 0 and all(math.isnan(r[k]) for k in list(r)[1:])


def test_the_summary_header_and_its_printed_numbers() -> None:
    from delta_sim.study.report import _f

    study = load_study(ROOT / "studies" / "robustness.yaml")
    rng = np.random.default_rng(5)
    rows = [
        {"variant": k, "controller": name, "position": i, "status": "complete",
         "iae_total_rad": float(rng.uniform(0.5, 1.5)) + 0.2 * i}
        for k in range(20) for i, name in enumerate(("pd", "pid"))
    ]  # fmt: skip
    summary = summarize(study, rows)
    assert summary["study"] == "robustness" and summary["kind"] == "random"
    assert summary["description"] == study.spec.description.strip()
    assert summary["source"] == study.source
    # The paired comparison uses the study's seed: the same rows give the same interval.
    (pair,) = summary["paired"]
    again = paired_bootstrap(
        [r["iae_total_rad"] for r in rows if r["controller"] == "pd"],
        [r["iae_total_rad"] for r in rows if r["controller"] == "pid"],
        seed=study.spec.random.seed,
    )
    assert {k: pair[k] for k in again} == again
    line = (
        rf"pid - pd\s+20\s+{pair['mean_diff']:.4f}\s+\[{pair['ci_low']:.4f}, "
        rf"{pair['ci_high']:.4f}\]\s+{pair['b_better']:.3f}$"
    )
    text = format_summary(summary)
    assert re.search(line, text, re.M), text
    assert (
        "\n\npaired on the same samples: IAE sum difference, 95 % bootstrap CI "
        "(negative: the first is better)\n"
        "difference   n    mean            95 % CI  frac. first better\n"
        "----------  --  ------  -----------------  ------------------\n"
    ) in text, text
    # No rows: empty tables still print their header.
    empty = format_summary(summarize(study, []))
    assert "controller  runs  diverged  failed  mean  std  p5  p50  p95" in empty
    assert (_f(None), _f(math.nan), _f(3), _f(0.5), _f(0.5, 2)) == ("-", "-", "3", "0.5000", "0.50")


def test_a_grid_point_without_a_controllers_run_shows_a_dash_and_no_rows_no_points() -> None:
    study = load_study(ROOT / "studies" / "disturbance_sweep.yaml")
    rows = [r for r in _grid_rows() if (r["variant"], r["controller"]) != (1, "pid")]
    text = format_summary(summarize(study, rows))
    assert re.search(r"^2 +0\.2000 +-$", text, re.M), text
    assert re.search(r"^2 +2\.00 / 0\.000 +- / -$", text, re.M), text
    empty = summarize(study, [])
    assert empty["grid"] == []
    assert "IAE sum per grid point" in format_summary(empty)


def test_ran_value_is_the_one_number_a_run_had_at_a_tuned_path() -> None:
    """Against the scenario file's own gains: `[*]` read at the run's controller, an index or a
    name only for that controller, the values set first, and no single number -> None."""
    import yaml

    base = Path(__file__).parent.parent / "scenarios" / "disturbance.yaml"
    hand = {c["name"]: c["gains"] for c in yaml.safe_load(base.read_text())["controllers"]}
    study = parse_study(
        {
            "name": "rv",
            "scenario": str(base),
            "set": {"duration": 0.1},
            "controllers": ["pd", "pid"],
            "grid": {"plant.payload": [0.0]},
        },
        "<rv>",
    )
    assert ran_value(study, {}, "controllers[*].gains.kp", "pd") == hand["pd"]["kp"]
    assert ran_value(study, {}, "controllers[*].gains.kd", "pid") == hand["pid"]["kd"]
    assert ran_value(study, {}, "controllers[pid].gains.ki", "pid") == hand["pid"]["ki"]
    assert ran_value(study, {}, "controllers.1.gains.ki", "pid") == hand["pid"]["ki"]
    assert ran_value(study, {}, "controllers[1].gains.ki", "pd") is None  # not pd's entry
    assert ran_value(study, {}, "controllers[pid].gains.ki", "pd") is None
    assert ran_value(study, {}, "controllers[*].gains.ki", "pd") == 0.0  # a PD's K_I, as resolved
    assert (
        ran_value(study, {"controllers[*].gains.kd": 7.0}, "controllers[*].gains.kd", "pd") == 7.0
    )
    # One joint's gain changed: the run had no single K_P.
    changed = {"controllers[pd].gains.kp[1]": 90.0}
    assert ran_value(study, changed, "controllers[*].gains.kp", "pd") is None
    assert ran_value(study, changed, "controllers[*].gains.kp[0]", "pd") == hand["pd"]["kp"]
    assert ran_value(study, {}, "plant.payload", "pd") == 0.0


def test_a_grid_of_two_paths_names_both_and_prints_each_points_two_values() -> None:
    mag = "disturbances[0].magnitude[*]"
    study = parse_study(
        {
            "name": "two",
            "scenario": str(ROOT / "scenarios" / "disturbance.yaml"),
            "controllers": ["pd", "pid"],
            "grid": {"plant.payload": [0.0, 0.1], mag: [0.5, 1.5]},
        },
        "<two paths>",
    )
    points = [(0.0, 0.5), (0.0, 1.5), (0.1, 0.5), (0.1, 1.5)]  # the grid's order
    rows = [
        {"variant": k, "controller": name, "position": i, "status": "complete",
         "iae_total_rad": 1.0 + k + i, "plant.payload": payload, mag: m,
         "peak_torque_nm": [2.0, 1.0], "time_saturated_s": 0.25, "duration_s": 4.0}
        for k, (payload, m) in enumerate(points) for i, name in enumerate(("pd", "pid"))
    ]  # fmt: skip
    lines = format_summary(summarize(study, rows)).splitlines()
    headers = [i for i, line in enumerate(lines) if line.startswith("plant.payload / ")]
    assert len(headers) == 2, lines
    for h in headers:
        assert lines[h].split() == ["plant.payload", "/", mag, "pd", "pid"]
    iae, torque = (lines[h + 2 : h + 6] for h in headers)
    for k, ((payload, m), line) in enumerate(zip(points, iae, strict=True)):
        assert line.split() == [f"{payload:g},", f"{m:g}", f"{1 + k:.4f}", f"{2 + k:.4f}"]
    for (payload, m), line in zip(points, torque, strict=True):
        assert line.split() == [f"{payload:g},", f"{m:g}", *["2.00", "/", "0.250"] * 2]
