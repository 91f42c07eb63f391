"""Summary statistics against their definitions written out, and the paired bootstrap against
normal theory on synthetic samples."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from delta_sim.study.report import describe, paired_bootstrap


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
