"""The linear error dynamics of Table IV (Eqs. 34-35) and their exact IAE (Eq. 36).

Under computed torque with an exact model (Eqs. 28-29) every joint obeys its own linear error
dynamics, decoupled from the others:

    PD  (Eq. 34):  e'' + K_D e' + K_P e           = w(t)
    PID (Eq. 35):  e'' + K_D e' + K_P e + K_I z   = w(t),   z = int_0^t e dt

with e = q_d - q (rad) and w (rad/s^2) what a disturbance adds: a joint torque d gives
w = -(M(q)^-1 d)_i. Gains: K_P (1/s^2), K_D (1/s), K_I (1/s^3); times in s; IAE in rad s.

linear_iae computes the IAE of these equations exactly (matrix exponential of the companion
matrix, absolute value integrated between the sign changes of e, located by root finding), and
error_response the error itself. grid_states and grid_iae are the same on a fixed time grid,
for the searches of delta_sim.paper.claims over many starts, gains and inputs at once (by
superposition). Kept apart from the claims so that each claim rests on one tested solver.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from delta_sim._types import Array

__all__ = [
    "ErrorDynamics",
    "StepInput",
    "error_response",
    "grid_iae",
    "grid_states",
    "linear_iae",
]


@dataclass(frozen=True)
class ErrorDynamics:
    """Gains of one joint's error dynamics: K_P (1/s^2), K_D (1/s), K_I (1/s^3; 0 is PD)."""

    kp: float
    kd: float
    ki: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite gain >= 0, got {value!r}")

    @property
    def stable(self) -> bool:
        """Routh-Hurwitz for s^3 + K_D s^2 + K_P s + K_I (or s^2 + K_D s + K_P when K_I = 0)."""
        if self.ki == 0.0:
            return self.kp > 0.0 and self.kd > 0.0
        return self.kp > 0.0 and self.kd > 0.0 and self.kd * self.kp > self.ki

    def matrix(self, w: float) -> Array:
        """Generator of the affine system x' = A x for x = (z, e, e', 1) under a constant input
        w (rad/s^2); z = int e is the PID integral (and, for PD, only an output)."""
        return np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [-self.ki, -self.kp, -self.kd, w],
                [0.0, 0.0, 0.0, 0.0],
            ]
        )

    def fastest_oscillation(self) -> float:
        """Largest |imaginary part| of the characteristic roots (rad/s)."""
        coeffs = [1.0, self.kd, self.kp, self.ki] if self.ki else [1.0, self.kd, self.kp]
        return float(np.max(np.abs(np.roots(coeffs).imag), initial=0.0))


@dataclass(frozen=True)
class StepInput:
    """An input w (rad/s^2) entering the error dynamics from start (s) until end (s): a step
    when end is inf, a pulse otherwise."""

    magnitude: float
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.magnitude) and math.isfinite(self.start)):
            raise ValueError(f"magnitude and start must be finite, got {self!r}")
        if not (self.start >= 0.0 and self.end > self.start):
            raise ValueError(f"need 0 <= start < end, got start {self.start}, end {self.end}")


def _pieces(horizon: float, inputs: Sequence[StepInput]) -> list[tuple[float, float, float]]:
    """(t_from, t_to, w) over [0, horizon] with w constant on each piece."""
    cuts = {0.0, horizon}
    for u in inputs:
        cuts.update(t for t in (u.start, u.end) if 0.0 < t < horizon)
    edges = sorted(cuts)
    out = []
    for a, b in itertools.pairwise(edges):
        mid = 0.5 * (a + b)
        out.append((a, b, sum(u.magnitude for u in inputs if u.start <= mid < u.end)))
    return out


def _check_horizon(horizon: float) -> None:
    if not (math.isfinite(horizon) and horizon > 0.0):
        raise ValueError(f"horizon must be a positive time in s, got {horizon!r}")


def error_response(
    dyn: ErrorDynamics,
    t: Array,
    e0: float = 0.0,
    edot0: float = 0.0,
    inputs: Sequence[StepInput] = (),
) -> Array:
    """e(t) (rad) of Eq. 34/35 at the sorted times t (s) from e(0) = e0 (rad), e'(0) = edot0
    (rad/s) and a zero integral, by the matrix exponential of each constant-input piece."""
    t = np.asarray(t, dtype=float)
    horizon = float(t[-1]) if t.size and t[-1] > 0 else 1.0
    x = np.array([0.0, e0, edot0, 1.0])
    out = np.empty_like(t)
    for a, b, w in _pieces(horizon, inputs):
        gen = dyn.matrix(w)
        last = b == horizon
        mask = (t >= a) & ((t <= b) if last else (t < b))
        for k in np.flatnonzero(mask):
            out[k] = (expm(gen * (t[k] - a)) @ x)[1]
        x = expm(gen * (b - a)) @ x
    return out


def linear_iae(
    dyn: ErrorDynamics,
    horizon: float,
    e0: float = 0.0,
    edot0: float = 0.0,
    inputs: Sequence[StepInput] = (),
) -> float:
    """IAE (Eq. 36) of Eq. 34 (ki = 0) or Eq. 35 over [0, horizon] (rad s), exactly.

    On each piece of constant input the state (z, e, e') moves by the matrix exponential; the
    sign changes of e are bracketed on a grid of at least 40 points per period of the fastest
    mode and located by Brent's method to 1e-15 s, and int |e| is the sum of |z(t_k+1) - z(t_k)|
    between them (z = int e is part of the state, so no quadrature error enters).
    """
    _check_horizon(horizon)
    omega = dyn.fastest_oscillation()
    h_max = min(horizon / 400.0, math.pi / (20.0 * omega) if omega > 0 else math.inf)
    x = np.array([0.0, e0, edot0, 1.0])
    total = 0.0
    for a, b, w in _pieces(horizon, inputs):
        gen = dyn.matrix(w)
        n = max(1, math.ceil((b - a) / h_max))
        h = (b - a) / n
        step = expm(gen * h)
        for _ in range(n):
            nxt = step @ x
            if x[1] * nxt[1] < 0.0:
                root = _sign_change(gen, x, h)
                at_root = expm(gen * root) @ x
                total += abs(at_root[0] - x[0]) + abs(nxt[0] - at_root[0])
            else:
                total += abs(nxt[0] - x[0])
            x = nxt
    return total


def _sign_change(gen: Array, x: Array, h: float) -> float:
    """The time s in (0, h) (s) where e of expm(gen s) x crosses zero, to 1e-15 s."""
    return float(brentq(lambda s: (expm(gen * s) @ x)[1], 0.0, h, xtol=1e-15))


def grid_iae(e: Array, z: Array, h: float) -> Array:
    """Running IAE (rad s) along a grid of spacing h (s) of e and z = int e, shape (n, ...):
    |dz| per cell, and where e changes sign the integral of |e| with e linear in the cell."""
    de = np.abs(np.diff(z, axis=0))
    a, b = e[:-1], e[1:]
    cross = a * b < 0.0
    split = 0.5 * h * (a * a + b * b) / np.where(cross, np.abs(a) + np.abs(b), 1.0)
    cells = np.where(cross, split, de)
    return np.concatenate([np.zeros((1, *e.shape[1:])), np.cumsum(cells, axis=0)])


def grid_states(
    dyn: ErrorDynamics, x0: Array, h: float, n: int, inputs: Sequence[StepInput] = ()
) -> Array:
    """States (n + 1, 4) on the grid k h from x0; input switching times must lie on the grid."""
    xs = np.empty((n + 1, 4))
    xs[0] = x0
    times = np.arange(n + 1) * h
    steps: dict[float, Array] = {}
    for k in range(n):
        mid = times[k] + 0.5 * h
        w = sum(u.magnitude for u in inputs if u.start <= mid < u.end)
        if w not in steps:
            steps[w] = expm(dyn.matrix(w) * h)
        xs[k + 1] = steps[w] @ xs[k]
    return xs
