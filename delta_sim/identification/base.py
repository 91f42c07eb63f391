"""Base parameters: the combinations of the standard parameters that torques can reveal.

Stacking the regressor Y (delta_sim.model.regressor) over many states gives W (3 N x 22). Its
columns are not independent: MB_i moves as a^2 ZZ_i + a MX_i, MC_i as the platform mass. Following
Gautier (1990), a QR decomposition of W, its columns taken in a preferred order (so that the
physically meaningful parameter of a group is the one kept), finds the independent columns:
those whose |R_jj| exceeds a relative tolerance. The others are linear combinations
W_dep = W_indep K, so tau = W_indep (pi_indep + K pi_dep): the base parameters are
beta = pi_indep + K pi_dep = T pi. Columns are scaled to unit norm first, so the tolerance does
not depend on units. K's entries are exact small rationals and powers of a here (a^2, a, 1);
they are rounded to 1e-9 relative of the largest to remove the rounding of the least squares.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import kinematics, regressor
from delta_sim.model.params import Geometry

__all__ = [
    "PREFERRED_ORDER",
    "BaseParameters",
    "base_parameters",
    "random_states",
    "structural_base",
]

PREFERRED_ORDER: tuple[str, ...] = (
    *(f"{n}{i}" for i in (1, 2, 3) for n in ("ZZ", "MX", "FC", "FV", "OFF")),
    "MP",
    *(f"{n}{i}" for i in (1, 2, 3) for n in ("MB", "MC")),
)
"""The order in which columns are offered to the QR: a parameter early in it is kept as base
when a later one depends on it (the rod-end masses fold into the link and platform terms)."""


@dataclass(frozen=True)
class BaseParameters:
    """The base parameter set: independent (kept) and dependent columns of the standard
    regressor, K with W_dep = W_indep K, and T (r x 22) with beta = T pi."""

    independent: tuple[int, ...]
    dependent: tuple[int, ...]
    K: Array
    T: Array

    @property
    def count(self) -> int:
        return len(self.independent)

    @property
    def names(self) -> tuple[str, ...]:
        """Each base parameter as its combination, e.g. 'ZZ1 + 0.04 MB1'."""
        out = []
        for row, k in enumerate(self.independent):
            terms = [regressor.PARAMETER_NAMES[k]]
            for col, d in enumerate(self.dependent):
                c = float(self.K[row, col])
                if c:
                    coef = "" if c == 1.0 else f"{c:.6g} "
                    terms.append(f"{coef}{regressor.PARAMETER_NAMES[d]}")
            out.append(" + ".join(terms))
        return tuple(out)

    @property
    def short_names(self) -> tuple[str, ...]:
        """The kept parameter's name with R when others fold into it (ZZ1R), else its name."""
        return tuple(
            regressor.PARAMETER_NAMES[k] + ("R" if np.any(self.K[row]) else "")
            for row, k in enumerate(self.independent)
        )

    def of(self, pi: ArrayLike) -> Array:
        """beta = T pi: the base parameters of standard parameters pi (22,)."""
        out: Array = self.T @ np.asarray(pi, dtype=float)
        return out

    def columns(self, y: Array) -> Array:
        """The base regressor: the independent columns of the standard one, (..., r)."""
        out: Array = y[..., list(self.independent)]
        return out


def base_parameters(
    w: Array, tol: float = 1e-8, order: Sequence[str] = PREFERRED_ORDER
) -> BaseParameters:
    """The base parameters of a stacked regressor w (rows, 22), columns tried in order.

    A column is independent when |R_jj| of the QR of the unit-norm columns exceeds tol times
    the largest |R_jj|; an all-zero column (a parameter no row excites) is dependent with K = 0.
    """
    w = np.asarray(w, dtype=float)
    if w.ndim != 2 or w.shape[1] != regressor.N_PARAMETERS:
        raise ValueError(
            f"stacked regressor must be (rows, {regressor.N_PARAMETERS}), got {w.shape}"
        )
    perm = [regressor.parameter_index(name) for name in order]
    if sorted(perm) != list(range(regressor.N_PARAMETERS)):
        raise ValueError("order must name every standard parameter once")
    norms = np.linalg.norm(w, axis=0)
    scaled = w / np.where(norms > 0, norms, 1.0)
    r = np.linalg.qr(scaled[:, perm], mode="r")
    diag = np.abs(np.diag(r))
    keep = diag > tol * diag.max()
    independent = tuple(perm[j] for j in range(len(perm)) if keep[j])
    dependent = tuple(perm[j] for j in range(len(perm)) if not keep[j])
    k, *_ = np.linalg.lstsq(w[:, list(independent)], w[:, list(dependent)], rcond=None)
    scale = max(float(np.max(np.abs(k))), 1e-300) if k.size else 1.0
    k = np.where(np.abs(k) < 1e-9 * scale, 0.0, k)
    k = np.round(k, 9)
    t = np.zeros((len(independent), regressor.N_PARAMETERS))
    t[np.arange(len(independent)), list(independent)] = 1.0
    for col, d in enumerate(dependent):
        t[:, d] = k[:, col]
    return BaseParameters(independent, dependent, np.asarray(k, dtype=float), t)


def random_states(
    n: int, geometry: Geometry, seed: int = 0, centre: Sequence[float] = (0.0, 0.0, -0.29)
) -> tuple[Array, Array, Array]:
    """n random joint states (q rad, qdot rad/s, qddot rad/s^2) around the platform point
    centre (m): positions within 5 cm, rates and accelerations Gaussian (2 rad/s, 20 rad/s^2)."""
    rng = np.random.default_rng(seed)
    p = np.asarray(centre, dtype=float) + rng.uniform(-0.05, 0.05, (n, 3))
    q = kinematics.actuated_angles(p, geometry)
    return q, rng.normal(0.0, 2.0, (n, 3)), rng.normal(0.0, 20.0, (n, 3))


def structural_base(
    geometry: Geometry, g: float = 9.8, n: int = 200, seed: int = 0
) -> BaseParameters:
    """The robot's base parameters from n random states: what any rich enough motion reveals."""
    q, qd, qdd = random_states(n, geometry, seed)
    w = regressor.regressor(q, qd, qdd, geometry, g).reshape(-1, regressor.N_PARAMETERS)
    return base_parameters(w)
