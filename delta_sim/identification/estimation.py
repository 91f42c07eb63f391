"""Estimation of the base parameters from measured signals: processing, OLS, WLS and IV.

Processing as identification practice does it (Gautier and Poignet, 2001): the measured joint
positions are low-pass filtered forward and backward (zero-phase Butterworth, scipy.signal's
filtfilt), differentiated twice by central differences to qdot and qddot, and the torques get
the same zero-phase filter (parallel filtering, so that both sides of tau = W beta see it);
then everything is decimated (every k-th sample), the first and last `trim` seconds dropped
(the start-up transient of the closed loop and the filter's edges).

Estimators, all on the base regressor W (rows: samples x joints) and the torques y:

* OLS: beta = argmin |W beta - y|^2; cov = sigma^2 (W^T W)^-1 with sigma^2 = |r|^2 / (N - r).
* WLS: each joint's rows weighted by 1 / sigma_j, sigma_j its OLS residual's std (Gautier 1997).
* IV: instruments Z = the base regressor along the reference (q_d, qdot_d, qddot_d), which
  closely follows W but is free of the measurement noise that the closed loop feeds back into
  the torques: beta = (Z^T W)^-1 Z^T y.

A regressor that does not excite some base parameters (a joint that does not move) is a
RankError naming them: those with a component in the numerical null space of the column-scaled
W.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal

from delta_sim._types import Array

__all__ = [
    "Estimate",
    "ProcessedSignals",
    "RankError",
    "check_rank",
    "instrumental_variables",
    "ordinary_least_squares",
    "process",
    "weighted_least_squares",
]


class RankError(ValueError):
    """The data do not excite every base parameter; the message names the ones they miss."""


@dataclass(frozen=True)
class ProcessedSignals:
    """Filtered, differentiated and decimated signals at times t (s): q (rad), qdot (rad/s),
    qddot (rad/s^2), tau (N.m), each (n, 3)."""

    t: Array
    q: Array
    qdot: Array
    qddot: Array
    tau: Array


def process(
    t: Array,
    q: Array,
    tau: Array,
    cutoff: float = 20.0,
    decimate: int = 5,
    trim: float = 0.1,
    order: int = 4,
) -> ProcessedSignals:
    """Zero-phase low-pass (cutoff Hz, Butterworth of `order`) of q and tau, central
    differences for qdot and qddot, every `decimate`-th sample kept, `trim` s dropped at
    both ends. t must be uniformly sampled."""
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
        raise ValueError("identification signals must be sampled uniformly")
    nyquist = 0.5 / dt
    if not 0 < cutoff < nyquist:
        raise ValueError(f"low-pass cutoff {cutoff:g} Hz must be between 0 and {nyquist:g} Hz")
    sos = signal.butter(order, cutoff / nyquist, output="sos")
    qf = signal.sosfiltfilt(sos, q, axis=0)
    tf = signal.sosfiltfilt(sos, tau, axis=0)
    qd = np.gradient(qf, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    keep = np.arange(len(t))[(t >= t[0] + trim) & (t <= t[-1] - trim)][::decimate]
    return ProcessedSignals(t=t[keep], q=qf[keep], qdot=qd[keep], qddot=qdd[keep], tau=tf[keep])


@dataclass(frozen=True)
class Estimate:
    """Base parameters beta and their standard deviations (the parameters' units), the
    method's name, the residual RMS (N.m) on the identification data and cond(W)."""

    method: str
    beta: Array
    std: Array
    residual_rms: float
    condition: float


def check_rank(w: Array, names: Sequence[str], tol: float = 1e-6) -> None:
    """RankError unless the column-scaled w has full column rank (singular values above tol
    times the largest); the message names the parameters in its null space."""
    norms = np.linalg.norm(w, axis=0)
    dead = [names[int(k)] for k in np.flatnonzero(norms == 0)]
    scaled = w / np.where(norms > 0, norms, 1.0)
    _, s, vt = np.linalg.svd(scaled, full_matrices=False)
    weak = s < tol * s[0]
    for v in vt[weak]:
        dead += [
            names[int(k)] for k in np.flatnonzero(np.abs(v) > 0.1) if names[int(k)] not in dead
        ]
    if dead:
        raise RankError(
            "the identification data do not excite the base parameters "
            + ", ".join(dead)
            + " (their regressor columns are zero or dependent: a joint that does not move, "
            "or a motion too poor): excite every joint in both directions"
        )


def _covariance(w: Array, residual: Array, n_params: int) -> tuple[Array, float]:
    dof = max(len(residual) - n_params, 1)
    sigma2 = float(residual @ residual) / dof
    cov = sigma2 * np.linalg.inv(w.T @ w)
    return cov, sigma2


def ordinary_least_squares(w: Array, y: Array, names: Sequence[str]) -> Estimate:
    """OLS on rows w (N, r), torques y (N,)."""
    check_rank(w, names)
    beta, *_ = np.linalg.lstsq(w, y, rcond=None)
    residual = y - w @ beta
    cov, _ = _covariance(w, residual, w.shape[1])
    return Estimate(
        "ols",
        np.asarray(beta, dtype=float),
        np.sqrt(np.diag(cov)),
        _rms(residual),
        float(np.linalg.cond(w)),
    )


def weighted_least_squares(w: Array, y: Array, joint: Array, names: Sequence[str]) -> Estimate:
    """WLS: rows of joint j (joint: (N,) ints 0-2) weighted by 1 / (std of joint j's OLS
    residual). The residual RMS reported is the unweighted one."""
    ols = ordinary_least_squares(w, y, names)
    residual = y - w @ ols.beta
    sigma = np.array([np.std(residual[joint == j]) for j in range(3)])
    weight = 1.0 / np.maximum(sigma[np.asarray(joint, dtype=np.intp)], 1e-12)
    ww, yw = w * weight[:, None], y * weight
    beta, *_ = np.linalg.lstsq(ww, yw, rcond=None)
    cov, _ = _covariance(ww, yw - ww @ beta, w.shape[1])
    return Estimate(
        "wls",
        np.asarray(beta, dtype=float),
        np.sqrt(np.diag(cov)),
        _rms(y - w @ beta),
        float(np.linalg.cond(ww)),
    )


def instrumental_variables(w: Array, z: Array, y: Array, names: Sequence[str]) -> Estimate:
    """IV with instruments z (same shape as w): beta = (Z^T W)^-1 Z^T y; its covariance
    sigma^2 (Z^T W)^-1 Z^T Z (W^T Z)^-1."""
    check_rank(w, names)
    check_rank(z, names)
    ztw = z.T @ w
    beta = np.linalg.solve(ztw, z.T @ y)
    residual = y - w @ beta
    sigma2 = float(residual @ residual) / max(len(y) - w.shape[1], 1)
    inv = np.linalg.inv(ztw)
    cov = sigma2 * inv @ (z.T @ z) @ inv.T
    return Estimate(
        "iv",
        np.asarray(beta, dtype=float),
        np.sqrt(np.diag(cov)),
        _rms(residual),
        float(np.linalg.cond(w)),
    )


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x))))
