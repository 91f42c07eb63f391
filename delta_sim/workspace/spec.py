"""The robot and the conditions of a workspace analysis, and its home pose.

WorkspaceSpec holds the robot (RobotParams), the assembly branch, the torque limit per actuator
(N.m), the payload on the platform (kg), the singularity margin (the smallest
kinematics.singularity measure, in [0, 1], a usable point may have) and the optional limits of
the actuated angles (rad); its home pose (m) is the point the usable region is connected to.
symmetric gives the same robot with a Delta robot's limbs at phi = 0, 120, 240 degrees (the
README's comparison). One validated object that every later stage takes, checked once, not
mid-analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.model.params import RobotParams
from delta_sim.plant.mjcf import HOME_POSITION
from delta_sim.workspace.grid import reachable

__all__ = ["MAX_PAYLOAD", "MAX_TORQUE", "SYMMETRIC_PHI", "WorkspaceSpec", "symmetric"]

SYMMETRIC_PHI = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)


# Beyond these the capabilities overflow to inf (and the figures' scales with them); both are
# far beyond any robot of this size (the paper's: 10 N.m, 0.4 kg platform).
MAX_TORQUE = 1e6  # N.m
MAX_PAYLOAD = 1e4  # kg


@dataclass(frozen=True)
class WorkspaceSpec:
    """The robot and the conditions of the analysis.

    torque_limit (N.m) per actuator; payload (kg) on the platform; margin: the smallest
    singularity measure (kinematics.singularity, in [0, 1]) a usable point may have;
    joint_limits: (low, high) of every actuated angle q1i (rad), None for none.
    """

    params: RobotParams = field(default_factory=RobotParams)
    branch: Branch | tuple[Branch, Branch, Branch] = "out"
    torque_limit: float = 10.0
    payload: float = 0.0
    margin: float = 0.1
    joint_limits: tuple[float, float] | None = None
    name: str = "paper"

    def __post_init__(self) -> None:
        kinematics.branch_signs(self.branch)
        if not (math.isfinite(self.torque_limit) and 0 < self.torque_limit <= MAX_TORQUE):
            raise ValueError(
                f"torque_limit must be positive and at most {MAX_TORQUE:g} N.m, "
                f"got {self.torque_limit!r}"
            )
        if not (math.isfinite(self.payload) and 0 <= self.payload <= MAX_PAYLOAD):
            raise ValueError(
                f"payload must be a non-negative mass of at most {MAX_PAYLOAD:g} kg, "
                f"got {self.payload!r}"
            )
        if not (0.0 <= self.margin < 1.0):
            raise ValueError(f"margin must be in [0, 1), got {self.margin!r}")
        if self.joint_limits is not None and not self.joint_limits[0] < self.joint_limits[1]:
            raise ValueError(
                f"joint_limits must be (low, high) with low < high (rad), got {self.joint_limits!r}"
            )
        self.home  # noqa: B018 -- fails here, not mid-analysis, for a robot with no home pose

    @cached_property
    def home(self) -> Array:
        """The home pose (m): mjcf.HOME_POSITION if the robot reaches it, else the point of the
        z axis farthest from both singularities. Raises ValueError if no axis point is."""
        g = self.params.geometry
        if reachable(np.asarray(HOME_POSITION), g):
            return np.asarray(HOME_POSITION, dtype=float)
        axis = np.zeros((399, 3))
        axis[:, 2] = np.linspace(-(g.a + g.b), 0.0, 401)[1:-1]
        axis = axis[reachable(axis, g)]
        if not len(axis):
            raise ValueError("the robot reaches no point of the z axis below its base plane")
        s = kinematics.singularity(kinematics.actuated_angles(axis, g, self.branch), axis, g)
        return axis[int(np.argmax(np.minimum(s.inverse, s.direct)))]

    @property
    def loaded(self) -> RobotParams:
        """The robot with the payload on its platform (the dynamics of the maps)."""
        return self.params.with_payload(self.payload)


def symmetric(spec: WorkspaceSpec) -> WorkspaceSpec:
    """The same robot and conditions with a Delta robot's phi = 0, 120, 240 degrees."""
    geometry = replace(spec.params.geometry, phi=SYMMETRIC_PHI)
    return replace(spec, params=replace(spec.params, geometry=geometry), name="symmetric")
