"""What one closed-loop run is: its timing and conditions, and the job that names its plant,
controller and reference.

RunConfig: duration and control period T (s; a whole number of physics timesteps,
physics_substeps, the one place this rule lives), display rate (Hz), initial condition,
disturbances, sensor noise (rad, rad/s; plant.sensing.SensorNoise, re-exported here), the
joint sensors (plant.sensing.Sensing: encoders, velocity estimate, delay), seed, kinematic
branch, hold compensation, divergence limits (m, rad; DivergenceLimits) and the faults:
payload changes (kg) and actuator losses, from a time (s) on. The pydantic-checked ones are
those a scenario file gives field by field (their bounds are the file's). RunJob: one run for
closed_loop.simulate_batch, here rather than beside it because the batch group reads jobs and
closed_loop imports the group: this module sits below both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated

from pydantic import Field
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, NonNegativeFloat, PositiveFloat
from delta_sim.control.computed_torque import Controller
from delta_sim.model.kinematics import Branch
from delta_sim.model.trajectory import Trajectory
from delta_sim.plant.disturbance import Disturbance
from delta_sim.plant.plant import PlantSpec
from delta_sim.plant.sensing import Sensing, SensorNoise
from delta_sim.sim.initial import InitialCondition

__all__ = [
    "ActuatorLoss",
    "DivergenceLimits",
    "PayloadChange",
    "RunConfig",
    "RunJob",
    "SensorNoise",
    "payload_problem",
    "physics_substeps",
]


@checked_dataclass(frozen=True, config=PARAMETERS)
class PayloadChange:
    """From time (s) on, the plant's platform carries extra_kg more (the controller's model
    does not know); extra_kg in [-0.3, 10] (the paper's platform is 0.4 kg)."""

    time: NonNegativeFloat
    extra_kg: Annotated[float, Field(ge=-0.3, le=10.0, allow_inf_nan=False)]


def payload_problem(
    platform_mass: float, changes: Sequence[PayloadChange]
) -> tuple[int, str] | None:
    """The first payload change that would leave the platform (platform_mass kg as built; each
    change's extra_kg is added to that, not to the one before) without a positive mass: its
    index and why, or None. Checked before a run starts, so that a run does not stop part way."""
    for k, change in enumerate(changes):
        mass = platform_mass + change.extra_kg
        if not mass > 0:
            return k, (
                f"extra_kg = {change.extra_kg:g} kg would leave the plant's {platform_mass:.4g} kg "
                f"platform at {mass:.4g} kg; it must stay above 0 kg"
            )
    return None


@checked_dataclass(frozen=True, config=PARAMETERS)
class ActuatorLoss:
    """From time (s) on, joint (1-3) gets zero torque whatever the controller commands."""

    time: NonNegativeFloat
    joint: Annotated[int, Field(ge=1, le=3)]


@checked_dataclass(frozen=True, config=PARAMETERS)
class DivergenceLimits:
    """A run stops when the loop-closure error (m) or any joint error (rad) exceeds these,
    when the state is not finite, or when MuJoCo raises a warning."""

    loop_closure: PositiveFloat = 1e-3
    joint_error: PositiveFloat = 1.0


@dataclass(frozen=True)
class RunConfig:
    """Timing and conditions of one run. control_period must be a whole number of physics
    timesteps and sensing.delay of control periods; poses for 3D display are kept at
    display_rate (Hz)."""

    def __post_init__(self) -> None:
        self.sensing.check(self.control_period)

    duration: float
    control_period: float = 0.001
    display_rate: float = 50.0
    initial: InitialCondition = field(default_factory=InitialCondition)
    disturbances: tuple[Disturbance, ...] = ()
    noise: SensorNoise = field(default_factory=SensorNoise)
    sensing: Sensing = field(default_factory=Sensing)
    seed: int = 0
    branch: Branch = "out"
    hold_compensation: bool = True
    limits: DivergenceLimits = field(default_factory=DivergenceLimits)
    payload_changes: tuple[PayloadChange, ...] = ()
    actuator_losses: tuple[ActuatorLoss, ...] = ()


def physics_substeps(control_period: float, timestep: float) -> int:
    """Physics steps per control period; ValueError unless the control period (s) is a whole
    number (>= 1) of physics timesteps (s). The one place this rule lives."""
    n_sub = round(control_period / timestep)
    if n_sub < 1 or not math.isclose(n_sub * timestep, control_period, rel_tol=1e-9):
        raise ValueError(
            f"control_rate {1 / control_period:g} Hz must divide the physics rate "
            f"{1 / timestep:g} Hz (timestep {timestep} s)"
        )
    return n_sub


@dataclass(frozen=True)
class RunJob:
    """One run to simulate: the plant it runs on, its controller, reference and conditions.

    A scenario gives one job per controller entry; a study gives one per sample and entry.
    controller: a ComputedTorque (vectorised over the batch) or any Controller.
    """

    plant: PlantSpec
    controller: Controller
    trajectory: Trajectory
    config: RunConfig
    name: str
