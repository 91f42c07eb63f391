"""delta_sim.identification.estimation: processing and estimators on data of known parameters."""

from __future__ import annotations

import numpy as np
import pytest

from delta_sim.identification import base, estimation
from delta_sim.model import regressor
from delta_sim.model.params import RobotParams

PAPER = RobotParams()
B = base.structural_base(PAPER.geometry)


def _data(n: int, seed: int, still_joint: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    q, qd, qdd = base.random_states(n, PAPER.geometry, seed)
    if still_joint is not None:
        qd[:, still_joint] = 0.0
        qdd[:, still_joint] = 0.0
        q[:, still_joint] = q[0, still_joint]
    y = regressor.regressor(q, qd, qdd, PAPER.geometry)
    return B.columns(y).reshape(-1, B.count), y.reshape(-1, regressor.N_PARAMETERS)


def test_noise_free_torques_give_back_the_parameters() -> None:
    w, y_full = _data(300, 1)
    pi = regressor.paper_parameters(PAPER)
    pi[regressor.parameter_index("FC2")] = 0.2
    pi[regressor.parameter_index("FV3")] = 0.05
    tau = y_full @ pi
    joint = np.tile(np.arange(3), 300)
    for est in (
        estimation.ordinary_least_squares(w, tau, B.short_names),
        estimation.weighted_least_squares(w, tau, joint, B.short_names),
        estimation.instrumental_variables(w, w, tau, B.short_names),
    ):
        assert np.allclose(est.beta, B.of(pi), rtol=0, atol=1e-10), est.method


def test_noise_std_is_the_spread_over_repeated_experiments() -> None:
    """The OLS standard deviation matches the empirical spread over 200 noise draws."""
    w, y_full = _data(200, 2)
    tau0 = y_full @ regressor.paper_parameters(PAPER)
    rng = np.random.default_rng(0)
    betas, stds = [], []
    for _ in range(200):
        est = estimation.ordinary_least_squares(
            w, tau0 + rng.normal(0, 0.05, tau0.shape), B.short_names
        )
        betas.append(est.beta)
        stds.append(est.std)
    ratio = np.std(betas, axis=0) / np.mean(stds, axis=0)
    assert np.all((ratio > 0.8) & (ratio < 1.2))


def test_a_joint_that_does_not_move_is_named() -> None:
    w, _ = _data(100, 3, still_joint=1)
    with pytest.raises(estimation.RankError, match=r"ZZ2R.*FC2.*FV2") as info:
        estimation.ordinary_least_squares(w, np.zeros(len(w)), B.short_names)
    assert "ZZ1R" not in str(info.value)


def test_processing_differentiates_a_sinusoid() -> None:
    t = np.arange(0, 4.0001, 0.001)
    w = 2 * np.pi * 1.5
    q = np.stack([np.sin(w * t), np.cos(w * t), 0.3 * np.sin(2 * w * t)], axis=1)
    out = estimation.process(t, q, q.copy(), cutoff=20.0, decimate=5, trim=0.2)
    k = out.t
    assert np.allclose(out.qdot[:, 0], w * np.cos(w * k), atol=2e-3 * w)
    assert np.allclose(out.qddot[:, 1], -(w**2) * np.cos(w * k), atol=2e-3 * w**2)
    assert out.t[0] >= 0.2 and np.allclose(np.diff(out.t), 0.005)


def test_iv_removes_the_bias_that_noisy_regressors_give_least_squares() -> None:
    """Errors in the regressor (noisy measured states) bias OLS towards zero; instruments
    correlated with the true regressor and not with its noise (here: the noise-free one, as the
    reference is) do not. A closed form: OLS on W + N shrinks by |W|^2 / (|W|^2 + |N|^2)."""
    rng = np.random.default_rng(4)
    w = rng.normal(0, 1.0, (20000, 1))
    y = 2.0 * w[:, 0]
    noisy = w + rng.normal(0, 0.5, w.shape)
    ols = estimation.ordinary_least_squares(noisy, y, ["k"]).beta[0]
    iv = estimation.instrumental_variables(noisy, w, y, ["k"]).beta[0]
    assert abs(ols - 2.0 / (1 + 0.25)) < 0.03  # the attenuation bias, as predicted
    assert abs(iv - 2.0) < 0.03
