"""Summary statistics against their definitions written out, and the paired bootstrap against
normal theory on synthetic samples."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import numpy as np
import pytest

from delta_sim.study.report import describe, format_summary, paired_bootstrap, summarize
from delta_sim.study.spec import load_study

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
