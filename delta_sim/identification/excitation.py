"""Exciting trajectories: a finite Fourier series of the platform's motion, optimised for the
condition number of the stacked base regressor, within the workspace and the drives' limits.

Per Cartesian axis k (Swevers, Ganseman, Tukel, De Schutter and Van Brussel, IEEE Trans. Robot.
Autom. 13(5), 1997, here on the platform's coordinates, which the workspace and the reference
checks are written in), with base pulsation w = 2 pi / period and harmonics l = 1..L:

    pdot_k(t) = sum_l a_kl cos(l w t) + b_kl sin(l w t)                      (m/s)
    p_k(t)   = c_k + sum_l (a_kl sin(l w t) - b_kl cos(l w t) + b_kl) / (l w)

so p(0) = p(period) = c. The first harmonic is not free: a_k1 = -sum_{l>1} a_kl and
b_k1 = -sum_{l>1} l b_kl make pdot and pddot zero at t = 0 and at every whole period, so the
motion starts and ends at rest (free_to_coefficients). The joint references follow from the
platform's by the analytic IK and Jacobians, like any other reference.

check_excitation rejects, before any run, a motion that leaves the workspace or comes near a
singularity (delta_sim.experiment.checks.reference_problem, the scenario check), exceeds the
joint speed limit, or needs more than the torque limit on the model, with the first bad time.
optimise_excitation minimises log cond(W_base) (W_base stacked at the decimated instants) over
the free coefficients with scipy's Nelder-Mead from seeded random starts, violations entering as
a penalty; it is deterministic for a seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from delta_sim._types import Array
from delta_sim.identification.base import BaseParameters
from delta_sim.model import dynamics, kinematics, regressor
from delta_sim.model.kinematics import Branch
from delta_sim.model.params import RobotParams
from delta_sim.model.trajectory import CartesianMotion

__all__ = [
    "ExcitationLimits",
    "FourierExcitation",
    "condition_number",
    "excitation_problem",
    "free_to_coefficients",
    "optimise_excitation",
]


@dataclass(frozen=True)
class FourierExcitation:
    """A platform motion p(t) (m) as a finite Fourier series per axis (see the module).

    centre (m, 3); period (s); a, b (m/s), shape (3, harmonics). Periodic: after each period it
    is back at centre, at rest.
    """

    centre: tuple[float, float, float]
    period: float
    a: Array
    b: Array

    def __post_init__(self) -> None:
        a, b = np.asarray(self.a, dtype=float), np.asarray(self.b, dtype=float)
        if a.ndim != 2 or a.shape[0] != 3 or a.shape != b.shape:
            raise ValueError(
                f"Fourier coefficients a, b must both be (3, harmonics), got {a.shape}, {b.shape}"
            )
        if not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"excitation period must be a positive time in s, got {self.period!r}")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[1])

    def __call__(self, t: ArrayLike) -> CartesianMotion:
        t = np.asarray(t, dtype=float)
        w = 2.0 * math.pi / self.period
        lw = w * np.arange(1, self.harmonics + 1)  # (L,)
        arg = t[..., None] * lw  # (..., L)
        s, c = np.sin(arg), np.cos(arg)
        a, b = self.a, self.b  # (3, L)
        p = np.asarray(self.centre) + (s @ (a / lw).T) - (c @ (b / lw).T) + (b / lw).sum(axis=1)
        pdot = c @ a.T + s @ b.T
        pddot = (-s * lw) @ a.T + (c * lw) @ b.T
        return CartesianMotion(p=p, pdot=pdot, pddot=pddot)

    def to_dict(self) -> dict[str, object]:
        return {
            "centre_m": list(self.centre),
            "period_s": self.period,
            "a_m_per_s": self.a.tolist(),
            "b_m_per_s": self.b.tolist(),
        }


def free_to_coefficients(free: ArrayLike, harmonics: int) -> tuple[Array, Array]:
    """(a, b), each (3, harmonics), from the 6 (harmonics - 1) free coefficients (those of
    harmonics 2..L, a then b per axis): the first harmonic makes pdot(0) = pddot(0) = 0."""
    x = np.asarray(free, dtype=float).reshape(2, 3, harmonics - 1)
    order = np.arange(2, harmonics + 1)
    a = np.concatenate([-x[0].sum(axis=1, keepdims=True), x[0]], axis=1)
    b = np.concatenate([-(x[1] * order).sum(axis=1, keepdims=True), x[1]], axis=1)
    return a, b


@dataclass(frozen=True)
class ExcitationLimits:
    """What an excitation must respect: joint speed (rad/s), the torque the model needs
    (N.m, usually a fraction of the drives' limit, leaving room for feedback), the
    singularity margin of the scenario checks, and the platform's distance from centre (m)."""

    speed: float = 3.0
    torque: float = 7.0
    singularity_margin: float = 0.1
    radius: float = 0.08


def _joint_motion(
    motion: CartesianMotion, params: RobotParams, branch: Branch
) -> kinematics.JointMotion:
    return kinematics.joint_motion(motion.p, motion.pdot, motion.pddot, params.geometry, branch)


def excitation_problem(
    excitation: FourierExcitation,
    t: Array,
    params: RobotParams,
    limits: ExcitationLimits,
    branch: Branch = "out",
) -> str | None:
    """Why the excitation cannot be run, naming the first bad time (s), or None.

    Checks at the instants t: reachable and away from both singularities by
    limits.singularity_margin (the scenario checks' measure), joint speed within limits.speed,
    the model's torque (paper parameters, params) within limits.torque.
    """
    motion = excitation(t)
    geometry = params.geometry
    try:
        q = kinematics.actuated_angles(motion.p, geometry, branch)
    except kinematics.UnreachableError:
        for k in range(len(t)):
            try:
                kinematics.actuated_angles(motion.p[k], geometry, branch)
            except kinematics.UnreachableError:
                where = f"t = {t[k]:.3f} s, p = {_point(motion.p[k])} m"
                return f"the excitation leaves the workspace at {where}"
        raise
    s = kinematics.singularity(q, motion.p, geometry)
    worst = np.minimum(s.inverse, s.direct)
    bad = np.flatnonzero(~(worst >= limits.singularity_margin))
    if bad.size:
        k = int(bad[0])
        return (
            f"the excitation comes near a singularity at t = {t[k]:.3f} s, "
            f"p = {_point(motion.p[k])} m "
            f"(measure {worst[k]:.3g} < singularity margin {limits.singularity_margin})"
        )
    joints = _joint_motion(motion, params, branch)
    fast = np.abs(joints.qdot) > limits.speed
    if fast.any():
        k, j = (int(v[0]) for v in np.nonzero(fast))
        return (
            f"the excitation exceeds the joint speed limit {limits.speed:g} rad/s "
            f"at t = {t[k]:.3f} s: "
            f"joint {j + 1} at {joints.qdot[k, j]:.3g} rad/s"
        )
    tau = dynamics.inverse_dynamics(joints.q, joints.qdot, joints.qddot, params)
    strong = np.abs(tau) > limits.torque
    if strong.any():
        k, j = (int(v[0]) for v in np.nonzero(strong))
        return (
            f"the excitation needs more than the torque limit {limits.torque:g} N.m "
            f"at t = {t[k]:.3f} s: "
            f"joint {j + 1} needs {tau[k, j]:.3g} N.m"
        )
    far = np.linalg.norm(motion.p - np.asarray(excitation.centre), axis=-1) > limits.radius
    if far.any():
        k = int(np.argmax(far))
        return (
            f"the excitation goes further than {limits.radius:g} m from its centre "
            f"at t = {t[k]:.3f} s, "
            f"p = {_point(motion.p[k])} m"
        )
    return None


def condition_number(
    excitation: FourierExcitation,
    t: Array,
    params: RobotParams,
    base: BaseParameters,
    branch: Branch = "out",
) -> float:
    """cond(W_base) (2-norm, columns in SI units as they are) of the base regressor stacked at t."""
    joints = _joint_motion(excitation(t), params, branch)
    y = regressor.regressor(joints.q, joints.qdot, joints.qddot, params.geometry, params.masses.g)
    w = base.columns(y).reshape(-1, base.count)
    return float(np.linalg.cond(w))


def optimise_excitation(
    params: RobotParams,
    base: BaseParameters,
    limits: ExcitationLimits,
    centre: tuple[float, float, float] = (0.0, 0.0, -0.29),
    period: float = 4.0,
    harmonics: int = 4,
    seed: int = 0,
    starts: int = 4,
    iterations: int = 600,
    samples: int = 200,
    branch: Branch = "out",
) -> tuple[FourierExcitation, float]:
    """The excitation of least cond(W_base) that respects limits, and that condition number.

    cond is evaluated at `samples` instants per period; each of `starts` seeded random starts is
    run through `iterations` Nelder-Mead steps on log cond + a penalty for a violated limit
    (0: the first feasible random start as it is). The result is then scaled up as far as the
    limits allow. RuntimeError if no start ends within the limits.
    """
    t = np.linspace(0.0, period, samples, endpoint=False)
    rng = np.random.default_rng(seed)
    n_free = 6 * (harmonics - 1)

    def build(x: Array) -> FourierExcitation:
        a, b = free_to_coefficients(x, harmonics)
        return FourierExcitation(centre, period, a, b)

    def cost(x: Array) -> float:
        excitation = build(x)
        with np.errstate(all="ignore"):
            try:
                problem = excitation_problem(excitation, t, params, limits, branch)
            except (ValueError, np.linalg.LinAlgError):
                return 1e6
            if problem is not None:
                return 1e3 + float(np.sum(x**2))
            return math.log(condition_number(excitation, t, params, base, branch))

    best: tuple[float, Array] | None = None
    for _ in range(starts):
        x0 = rng.normal(0.0, 0.02, n_free)
        for _ in range(50):  # a feasible start: shrink until it respects the limits
            if cost(x0) < 1e3:
                break
            x0 *= 0.7
        if iterations:
            result = optimize.minimize(
                cost,
                x0,
                method="Nelder-Mead",
                options={"maxiter": iterations, "xatol": 1e-6, "fatol": 1e-6},
            )
            found, x = float(result.fun), np.asarray(result.x)
        else:  # a random feasible motion (a validation trajectory), not optimised
            found, x = cost(x0), x0
        if found < 1e3 and (best is None or found < best[0]):
            best = (found, x)
    if best is None:
        raise RuntimeError(
            "no excitation within the limits was found: relax the limits or the period"
        )
    x = _fill_limits(best[1], cost)
    return build(x), condition_number(build(x), t, params, base, branch)


def _fill_limits(x: Array, cost: Callable[[Array], float]) -> Array:
    """x scaled up (by at most 10) as far as the limits allow: the condition number barely
    depends on the amplitude, the signal-to-noise ratio does. Bisection on the scale."""
    low, high = 1.0, 10.0
    if cost(x * high) < 1e3:
        return x * high
    for _ in range(30):
        mid = 0.5 * (low + high)
        if cost(x * mid) < 1e3:
            low = mid
        else:
            high = mid
    return x * low * 0.95  # the limits were checked at the sampled instants only


def _point(p: Array) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in p) + ")"
