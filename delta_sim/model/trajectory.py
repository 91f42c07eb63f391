"""Platform reference trajectories and the joint references they induce.

Each trajectory gives the platform position p (m), velocity pdot (m/s) and acceleration pddot
(m/s^2) in closed form; joint references q_d, qdot_d, qddot_d follow from the IK, J and Jdot
(kinematics.joint_motion), with no finite differences. Times are in s and may be arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch, JointMotion
from delta_sim.model.params import Geometry

__all__ = [
    "CartesianMotion",
    "Hold",
    "QuinticMove",
    "Sinusoid",
    "Trajectory",
    "joint_reference",
    "paper_eq37",
]

Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class CartesianMotion:
    """Platform position (m), velocity (m/s), acceleration (m/s^2), each of shape (..., 3)."""

    p: Array
    pdot: Array
    pddot: Array


class Trajectory(Protocol):
    """Anything that gives the platform motion at times t (s)."""

    def __call__(self, t: ArrayLike) -> CartesianMotion: ...


def _vector3(value: Sequence[float], name: str) -> Vector3:
    values = tuple(float(v) for v in value)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} must be three finite numbers, got {value!r}")
    return values


@dataclass(frozen=True)
class Sinusoid:
    """Per-axis sinusoid p_k(t) = centre_k + amplitude_k sin(omega_k t + phase_k).

    centre and amplitude in m, omega in rad/s, phase in rad. paper_eq37() gives Eq. 37.
    """

    centre: Vector3
    amplitude: Vector3
    omega: Vector3
    phase: Vector3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("centre", "amplitude", "omega", "phase"):
            object.__setattr__(self, name, _vector3(getattr(self, name), name))

    def __call__(self, t: ArrayLike) -> CartesianMotion:
        t = np.asarray(t, dtype=float)[..., None]
        c, a, w, ph = (np.asarray(x) for x in (self.centre, self.amplitude, self.omega, self.phase))
        arg = w * t + ph
        return CartesianMotion(
            p=c + a * np.sin(arg), pdot=a * w * np.cos(arg), pddot=-a * w**2 * np.sin(arg)
        )


def paper_eq37() -> Sinusoid:
    """Eq. 37: x = -0.1 sin(pi t), y = 0.1 cos(pi t), z = -0.29 + 0.05 cos(pi t / 2) (m)."""
    return Sinusoid(
        centre=(0.0, 0.0, -0.29),
        amplitude=(0.1, 0.1, 0.05),
        omega=(math.pi, math.pi, math.pi / 2),
        phase=(math.pi, math.pi / 2, math.pi / 2),
    )


@dataclass(frozen=True)
class QuinticMove:
    """Point-to-point move from start to goal (m) in duration (s) from t_start (s).

    The path is a straight line with the quintic time law s = 10 tau^3 - 15 tau^4 + 6 tau^5,
    which starts and ends at rest with zero acceleration; before t_start the platform holds at
    start, after the move at goal.
    """

    start: Vector3
    goal: Vector3
    duration: float
    t_start: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _vector3(self.start, "start"))
        object.__setattr__(self, "goal", _vector3(self.goal, "goal"))
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive time in s, got {self.duration!r}")

    def __call__(self, t: ArrayLike) -> CartesianMotion:
        tau = np.clip((np.asarray(t, dtype=float) - self.t_start) / self.duration, 0.0, 1.0)
        tau = tau[..., None]
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / self.duration
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / self.duration**2
        start, delta = np.asarray(self.start), np.asarray(self.goal) - np.asarray(self.start)
        return CartesianMotion(p=start + s * delta, pdot=ds * delta, pddot=dds * delta)


@dataclass(frozen=True)
class Hold:
    """The platform held still at point (m)."""

    point: Vector3

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vector3(self.point, "point"))

    def __call__(self, t: ArrayLike) -> CartesianMotion:
        shape = (*np.shape(t), 3)
        zeros = np.zeros(shape)
        return CartesianMotion(p=zeros + np.asarray(self.point), pdot=zeros, pddot=zeros.copy())


def joint_reference(
    trajectory: Trajectory,
    t: ArrayLike,
    geometry: Geometry,
    branch: Branch | Sequence[Branch] = "out",
) -> JointMotion:
    """q_d, qdot_d, qddot_d of the actuated joints along a platform trajectory at times t (s)."""
    motion = trajectory(t)
    return kinematics.joint_motion(motion.p, motion.pdot, motion.pddot, geometry, branch)
