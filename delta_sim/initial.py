"""Initial conditions of a run: where and how the plant starts relative to the reference.

Data flow: scenario -> InitialCondition -> initial_state(...) -> Plant.reset(p0, pdot0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from delta_sim._types import Array
from delta_sim.kinematics import Branch
from delta_sim.params import Geometry
from delta_sim.trajectory import Trajectory

__all__ = ["InitialCondition", "initial_state"]


@dataclass(frozen=True)
class InitialCondition:
    """How the plant starts: at rest, or moving with the reference velocity ("on_trajectory"),
    at the reference's p(0) plus offset (m)."""

    kind: Literal["rest", "on_trajectory"] = "on_trajectory"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


def initial_state(
    initial: InitialCondition, trajectory: Trajectory, geometry: Geometry, branch: Branch
) -> tuple[Array, Array]:
    """Platform position p0 (m) and velocity pdot0 (m/s) the plant is assembled at, t = 0."""
    del geometry, branch  # used by joint-space initial conditions
    start = trajectory(0.0)
    p0 = np.asarray(start.p, dtype=float).reshape(3) + np.asarray(initial.offset, dtype=float)
    pdot0 = (
        np.asarray(start.pdot, dtype=float).reshape(3)
        if initial.kind == "on_trajectory"
        else np.zeros(3)
    )
    return p0, pdot0
