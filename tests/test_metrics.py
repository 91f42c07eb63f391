"""Metrics against integrals and statistics computed by hand."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from delta_sim.sim.metrics import compute_metrics, iae, metrics_of


def test_iae_of_known_signals() -> None:
    t = np.linspace(0.0, 2.0, 20001)
    e = np.stack([np.full_like(t, -0.3), np.sin(np.pi * t), t], axis=-1)
    # int |-0.3| = 0.6; int_0^2 |sin(pi t)| = 4/pi; int_0^2 t = 2.
    np.testing.assert_allclose(iae(t, e), [0.6, 4 / np.pi, 2.0], rtol=1e-7)


def test_compute_metrics_fields() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    q_d = np.zeros((1001, 3))
    q = np.zeros((1001, 3))
    q[:, 0] = 0.01
    q[500:, 2] = -0.02
    p_d = np.zeros((1001, 3))
    p = np.zeros((1001, 3))
    p[:, 1] = 0.003
    tau = np.zeros((1001, 3))
    tau[10, 1] = -4.0
    dist = np.zeros((1001, 9))
    m = compute_metrics("pd", t, q, q_d, p, p_d, tau, np.full(1001, 1e-9), dist)
    np.testing.assert_allclose(m.iae_rad, [0.01, 0.0, 0.02 * 0.5], rtol=1e-3)
    assert m.iae_total_rad == sum(m.iae_rad)
    np.testing.assert_allclose(m.max_abs_error_rad, [0.01, 0.0, 0.02])
    np.testing.assert_allclose(m.rms_error_rad, [0.01, 0.0, 0.02 * np.sqrt(501 / 1001)])
    assert m.cartesian_rms_m == 0.003 and m.cartesian_max_m == 0.003
    assert m.peak_torque_nm == [0.0, 4.0, 0.0]
    assert m.max_loop_closure_m == 1e-9 and m.duration_s == 1.0
    assert not m.disturbed and m.complete
    dist[600, 0] = 1.0
    assert compute_metrics("pd", t, q, q_d, p, p_d, tau, np.zeros(1001), dist).disturbed


def _signals(n: int, t0: float = 0.0) -> dict:
    """n samples of hand-made signals, with a reference that is not zero (so e = q_d - q differs
    from q - q_d and from q_d + q) and a platform error in all three axes."""
    t = t0 + 0.01 * np.arange(n)
    q_d = np.tile([0.5, -0.2, 0.1], (n, 1))
    q = q_d - np.array([0.01, -0.02, 0.0])  # e = (0.01, -0.02, 0) at every sample
    p_d = np.tile([0.02, -0.03, -0.3], (n, 1))
    p = p_d + np.array([0.003, -0.004, 0.012])  # |p_d - p| = 0.013 m
    tau = np.tile([1.0, -2.5, 0.5], (n, 1))
    closure = np.linspace(2e-9, 1e-9, n)  # largest first
    return {"t": t, "q": q, "q_d": q_d, "p": p, "p_d": p_d, "tau": tau,
            "loop_closure": closure, "disturbance": np.zeros((n, 9))}  # fmt: skip


def _compute(s: dict, **kw):
    return compute_metrics("run", s["t"], s["q"], s["q_d"], s["p"], s["p_d"], s["tau"],
                           s["loop_closure"], s["disturbance"], **kw)  # fmt: skip


def test_metrics_of_constant_errors_equal_their_closed_forms() -> None:
    s = _signals(101, t0=0.4)  # 1 s from t = 0.4 s
    m = _compute(s)
    np.testing.assert_allclose(m.iae_rad, [0.01, 0.02, 0.0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(m.max_abs_error_rad, [0.01, 0.02, 0.0], rtol=1e-12)
    np.testing.assert_allclose(m.rms_error_rad, [0.01, 0.02, 0.0], rtol=1e-12)
    assert m.cartesian_rms_m == pytest.approx(0.013, rel=1e-12)
    assert m.cartesian_max_m == pytest.approx(0.013, rel=1e-12)
    assert m.peak_torque_nm == [1.0, 2.5, 0.5]
    assert m.max_loop_closure_m == 2e-9
    assert m.duration_s == pytest.approx(1.0, rel=1e-12)
    assert (m.controller, m.status, m.message, m.complete) == ("run", "complete", "", True)
    stopped = _compute(s, status="diverged", message="stopped")
    assert (stopped.status, stopped.message, stopped.complete) == ("diverged", "stopped", False)
    d = m.to_dict()
    assert list(d) == ["controller", "iae_rad", "iae_total_rad", "max_abs_error_rad",
                       "rms_error_rad", "cartesian_rms_m", "cartesian_max_m", "peak_torque_nm",
                       "max_loop_closure_m", "disturbed", "duration_s", "complete", "status",
                       "message"]  # fmt: skip
    assert d["peak_torque_nm"] == [1.0, 2.5, 0.5] and d["controller"] == "run"


@pytest.mark.parametrize("n", [0, 1])
def test_a_run_of_no_or_one_sample_has_zero_metrics(n) -> None:
    m = _compute(_signals(n, t0=0.3))
    assert m.iae_rad == [0.0, 0.0, 0.0] and m.iae_total_rad == 0.0
    assert m.duration_s == 0.0
    if n == 0:
        for name in ("max_abs_error_rad", "rms_error_rad", "peak_torque_nm"):
            assert getattr(m, name) == [0.0, 0.0, 0.0], name
        assert (m.cartesian_rms_m, m.cartesian_max_m, m.max_loop_closure_m) == (0.0, 0.0, 0.0)
    else:  # one sample: its own values
        np.testing.assert_allclose(m.max_abs_error_rad, [0.01, 0.02, 0.0], rtol=1e-12)
        assert m.peak_torque_nm == [1.0, 2.5, 0.5]
        assert m.cartesian_max_m == pytest.approx(0.013, rel=1e-12)


def test_iae_of_two_samples_is_one_trapezoid() -> None:
    t = np.array([1.0, 1.5])
    e = np.array([[0.2, -1.0], [0.4, 3.0]])
    # 0.5 * (0.2 + 0.4) / 2 = 0.15; 0.5 * (1 + 3) / 2 = 1.0 (absolute values)
    np.testing.assert_allclose(iae(t, e), [0.15, 1.0], rtol=1e-15)
    np.testing.assert_array_equal(iae(t[:1], e[:1]), [0.0, 0.0])


def test_metrics_of_reads_every_signal_of_a_recorded_run() -> None:
    s = _signals(51, t0=0.2)
    s["disturbance"][10, 4] = 0.5
    run = SimpleNamespace(controller="fuzzy_pd", status="diverged", message="why", **s)
    m = metrics_of(run)
    assert m == compute_metrics("fuzzy_pd", s["t"], s["q"], s["q_d"], s["p"], s["p_d"],
                                s["tau"], s["loop_closure"], s["disturbance"], "diverged",
                                "why")  # fmt: skip
    assert m.disturbed and not m.complete and m.message == "why"
    assert m.duration_s == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(m.iae_rad, [0.005, 0.01, 0.0], rtol=1e-12, atol=1e-15)
    calm = SimpleNamespace(controller="pd", status="complete", message="", **_signals(51))
    assert not metrics_of(calm).disturbed
