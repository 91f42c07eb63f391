"""Initial conditions of a run: where and how the plant starts relative to the reference.

Data flow: scenario -> InitialCondition -> initial_state(...) -> Plant.reset(p0, pdot0).
A start can be given in Cartesian space (platform offset, m) or in joint space (an offset per
actuated joint, rad: "every joint starts c rad off its reference"); both end as (p0, pdot0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.model.params import Geometry
from delta_sim.model.trajectory import Trajectory

__all__ = ["InitialCondition", "initial_state"]


@dataclass(frozen=True)
class InitialCondition:
    """How the plant starts: at rest, or moving with the reference velocity ("on_trajectory"),
    at the reference's p(0) plus offset (m), or, when joint_offset is given, with its actuated
    joints at q_d(0) + joint_offset (rad) and, on the trajectory, at the reference's joint
    rates qdot_d(0) (rad/s). offset and joint_offset exclude each other."""

    kind: Literal["rest", "on_trajectory"] = "on_trajectory"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint_offset: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.joint_offset is not None and any(self.offset):
            raise ValueError("give either a Cartesian offset (m) or a joint_offset (rad), not both")


def initial_state(
    initial: InitialCondition, trajectory: Trajectory, geometry: Geometry, branch: Branch
) -> tuple[Array, Array]:
    """Platform position p0 (m) and velocity pdot0 (m/s) the plant is assembled at, t = 0.

    Raises kinematics.UnreachableError for a joint offset with no assembly on the branch.
    """
    start = trajectory(0.0)
    if initial.joint_offset is not None:
        return _joint_start(initial, start.p, start.pdot, geometry, branch)
    p0 = np.asarray(start.p, dtype=float).reshape(3) + np.asarray(initial.offset, dtype=float)
    pdot0 = (
        np.asarray(start.pdot, dtype=float).reshape(3)
        if initial.kind == "on_trajectory"
        else np.zeros(3)
    )
    return p0, pdot0


def _joint_start(
    initial: InitialCondition, p_d: Array, pdot_d: Array, geometry: Geometry, branch: Branch
) -> tuple[Array, Array]:
    """(p0, pdot0) for q0 = q_d(0) + joint_offset: p0 by the forward kinematics (Section II),
    pdot0 = J(q0, p0)^-1 qdot_d(0) (Eq. 20) on the trajectory, else 0."""
    p_d = np.asarray(p_d, dtype=float).reshape(3)
    pdot_d = np.asarray(pdot_d, dtype=float).reshape(3)
    q_d = kinematics.actuated_angles(p_d, geometry, branch)
    q0 = q_d + np.asarray(initial.joint_offset, dtype=float)
    p0 = kinematics.forward_kinematics(q0, geometry)
    try:
        back = kinematics.actuated_angles(p0, geometry, branch)
    except kinematics.UnreachableError as exc:
        raise kinematics.UnreachableError(f"joint offset leaves the workspace: {exc}") from None
    if not np.allclose(back, q0, rtol=0.0, atol=1e-9):
        raise kinematics.UnreachableError(
            f"q = {np.array2string(q0, precision=6)} rad is not an assembly of branch "
            f"{branch!r} (a limb would have to flip its knee)"
        )
    if initial.kind == "rest":
        return p0, np.zeros(3)
    qdot_d = kinematics.jacobian(q_d, p_d, geometry) @ pdot_d
    return p0, kinematics.platform_velocity(q0, p0, qdot_d, geometry)
