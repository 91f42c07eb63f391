"""Metrics against integrals and statistics computed by hand."""

from __future__ import annotations

import numpy as np

from delta_sim.sim.metrics import compute_metrics, iae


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
