"""The sections of a scenario file: one pydantic model per section, unknown keys forbidden.

Each section checks its own fields (bounds, lengths, a kind that needs another key) and knows
how to build the runtime object it describes (RobotOverrides.apply, GainsSection.gains,
InitialSection.condition); the whole file, and the checks across sections, are the Scenario
model (delta_sim.experiment.scenario), which is built from these. The plant section and the
disturbance, sensor-noise, fault and limit entries are the runtime's own parameter dataclasses,
checked where they are defined.

All quantities are SI: m, rad, s, kg, N, N.m; gains in 1/s^2 (kp), 1/s^3 (ki), 1/s (kd).
"""

from __future__ import annotations

import copy
import functools
import json
from collections.abc import Iterable
from dataclasses import fields as _dataclass_fields
from dataclasses import replace
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidatorFunctionWrapHandler,
    WrapValidator,
    model_validator,
)
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, FiniteFloat, NonNegativeFloat, PositiveFloat
from delta_sim._types import Vector3 as _Vector3
from delta_sim.control.computed_torque import Gains, SupervisorScaling
from delta_sim.model.params import RobotParams
from delta_sim.model.pick_place import PickPlace, from_section
from delta_sim.plant import actuation as _actuation
from delta_sim.plant import sensing as _sensing
from delta_sim.plant.actuation import Actuation, DCMotor, Friction
from delta_sim.plant.mjcf import PlantOptions
from delta_sim.plant.sensing import Sensing, SensorNoise
from delta_sim.sim.config import ActuatorLoss, PayloadChange
from delta_sim.sim.initial import InitialCondition

__all__ = [
    "MAX_ITEMS",
    "RUN_NAME",
    "ActuationSection",
    "ControllerSpec",
    "Eq37Trajectory",
    "FaultsSection",
    "FuzzySection",
    "GainsSection",
    "GeometryOverrides",
    "HoldTrajectory",
    "InitialSection",
    "MassOverrides",
    "ModelSection",
    "MotorSection",
    "PerJoint",
    "PickPlaceTrajectory",
    "PlantSection",
    "QuinticTrajectory",
    "RobotOverrides",
    "SensingSection",
    "SinusoidTrajectory",
    "Strict",
    "TrajectorySection",
    "Vector3",
    "fill_preset",
]


def _one_message(message: str) -> Any:
    """A validator that replaces the inner type's errors (several, for a union) by one."""

    def wrap(value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
        try:
            return handler(value)
        except ValidationError:
            raise ValueError(message) from None

    return WrapValidator(wrap)


Vector3 = Annotated[_Vector3, _one_message("must be three finite numbers [x, y, z]")]
PerJoint = Annotated[
    NonNegativeFloat | tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat],
    _one_message("must be >= 0 (one finite number, or three: one per joint)"),
]

RUN_NAME = r"^[A-Za-z0-9_\-]{1,40}$"
"""What a run name may be (it becomes part of the recording's entity paths)."""

MAX_ITEMS = 64  # runs, disturbances, faults of one kind


class Strict(BaseModel):
    """A section of a scenario file: unknown keys are errors, and it cannot be changed."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class GeometryOverrides(Strict):
    """Table I overrides (m, rad)."""

    r: PositiveFloat | None = None
    a: PositiveFloat | None = None
    b: PositiveFloat | None = None
    h: PositiveFloat | None = None
    phi: Vector3 | None = None
    rod_spacing: PositiveFloat | None = None


class MassOverrides(Strict):
    """Table II overrides (kg, m/s^2)."""

    m_p: NonNegativeFloat | None = None
    m_a: NonNegativeFloat | None = None
    m_b: NonNegativeFloat | None = None
    g: FiniteFloat | None = None


class RobotOverrides(Strict):
    geometry: GeometryOverrides = GeometryOverrides()
    masses: MassOverrides = MassOverrides()

    def apply(self, base: RobotParams) -> RobotParams:
        geometry = replace(base.geometry, **self.geometry.model_dump(exclude_none=True))
        masses = replace(base.masses, **self.masses.model_dump(exclude_none=True))
        return RobotParams(geometry=geometry, masses=masses)


@checked_dataclass(frozen=True, config=PARAMETERS)
class PlantSection(PlantOptions):
    """The MuJoCo plant (the "real" robot): PlantOptions (fidelity, friction, payload, torque
    limit, integrator: their defaults and checks live there) and Table I/II overrides. The
    physics timestep is the scenario's."""

    robot: RobotOverrides = RobotOverrides()


class ModelSection(Strict):
    """The controller's own model (M-hat, H-hat): the robot as the controller believes it.

    payload (kg) is added to the platform mass; mass_scale multiplies m_p, m_a and m_b.
    identified: an identified.yaml of `python -m delta_sim identify` (relative to the scenario
    file) whose base parameters replace the paper's model in every controller entry
    (delta_sim.experiment.identified); absent: the paper's model.
    """

    payload: NonNegativeFloat = 0.0
    mass_scale: PositiveFloat = 1.0
    robot: RobotOverrides = RobotOverrides()
    identified: Annotated[str, Field(min_length=1, max_length=4096)] | None = None


class Eq37Trajectory(Strict):
    """Eq. 37 of the paper (no parameters)."""

    kind: Literal["eq37"]


class SinusoidTrajectory(Strict):
    """p_k(t) = centre_k + amplitude_k sin(omega_k t + phase_k); m, rad/s, rad."""

    kind: Literal["sinusoid"]
    centre: Vector3
    amplitude: Vector3
    omega: Vector3
    phase: Vector3 = (0.0, 0.0, 0.0)


class QuinticTrajectory(Strict):
    """Straight line from start to goal (m) with a quintic time law over duration (s)."""

    kind: Literal["quintic"]
    start: Vector3
    goal: Vector3
    duration: PositiveFloat
    t_start: NonNegativeFloat = 0.0


class PickPlaceTrajectory(Strict):
    """The pick-and-place cycle (delta_sim.model.pick_place; docs/pick_place.md): pick and
    place span (m) apart about centre (m) along heading (rad, in the xy plane), approach height
    (m) above both, corners blended within blend (m), dwell (s) at each, cycles times, from
    t_start (s). The limits are Cartesian: max_speed (m/s), max_acceleration (m/s^2), max_jerk
    (m/s^3); scale runs the same path scale times faster (speed * scale, acceleration *
    scale^2, jerk * scale^3). settle_tolerance (m) is the accuracy the cycle metrics ask of
    the platform at pick and place (0.2 mm: the ISO 9283 style figure vendors quote)."""

    kind: Literal["pick_place"]
    centre: Vector3
    span: PositiveFloat
    height: PositiveFloat = 0.025
    heading: FiniteFloat = 0.0
    blend: NonNegativeFloat = 0.0
    dwell: NonNegativeFloat = 0.0
    cycles: Annotated[int, Field(ge=1, le=1000)] = 1
    t_start: NonNegativeFloat = 0.0
    max_speed: PositiveFloat
    max_acceleration: PositiveFloat
    max_jerk: PositiveFloat
    scale: PositiveFloat = 1.0
    settle_tolerance: PositiveFloat = 2e-4

    @model_validator(mode="after")
    def _blend_fits(self) -> PickPlaceTrajectory:
        if self.blend > min(self.height, self.span / 2):
            raise ValueError(
                f"blend {self.blend} m must be at most the approach height {self.height} m "
                f"and half the span {self.span / 2} m (it rounds the corners of that path)"
            )
        return self

    def motion(self) -> PickPlace:
        """The runtime reference (planned once per set of parameters)."""
        return _pick_place(self.model_dump_json(exclude={"settle_tolerance"}))


@functools.lru_cache(maxsize=64)
def _pick_place(key: str) -> PickPlace:
    return from_section(json.loads(key))


class HoldTrajectory(Strict):
    """Hold the platform at point (m)."""

    kind: Literal["hold"]
    point: Vector3


TrajectorySection = Annotated[
    Eq37Trajectory | SinusoidTrajectory | QuinticTrajectory | HoldTrajectory | PickPlaceTrajectory,
    Field(discriminator="kind"),
]


class InitialSection(Strict):
    """At rest, or moving with the reference velocity, at p(0) + offset (m); or, with
    joint_offset (rad), with every actuated joint at q_d(0) + joint_offset, at rest or at the
    reference's joint rates (kind on_trajectory)."""

    kind: Literal["rest", "on_trajectory"] = "on_trajectory"
    offset: Vector3 = (0.0, 0.0, 0.0)
    joint_offset: Vector3 | None = None

    @model_validator(mode="after")
    def _one_offset(self) -> InitialSection:
        if self.joint_offset is not None and any(self.offset):
            raise ValueError(
                "offset (m, Cartesian) and joint_offset (rad, per joint) exclude each other: "
                "give one of them"
            )
        return self

    def condition(self) -> InitialCondition:
        return InitialCondition(kind=self.kind, offset=self.offset, joint_offset=self.joint_offset)


class GainsSection(Strict):
    """Feedback gains, one number for all joints or one per joint."""

    kp: PerJoint
    kd: PerJoint
    ki: PerJoint = 0.0

    def gains(self) -> Gains:
        """The runtime Gains (Gains broadcasts one number to the three joints)."""
        kp, kd, ki = (np.asarray(v, dtype=float) for v in (self.kp, self.kd, self.ki))
        return Gains(kp=kp, kd=kd, ki=ki)


class FuzzySection(Strict):
    """Supervisor settings: the upper gain bounds (the lower ones are the base gains), the
    input scalings and the universe discretisation."""

    high: GainsSection
    scaling: SupervisorScaling = SupervisorScaling()
    n_points: Annotated[int, Field(ge=13, le=2001)] = 241


class ControllerSpec(Strict):
    """One run of the scenario: a controller and whether the scenario's disturbances act on it.

    reference_iae_rad: the paper's Table IV figures for this run (per joint), printed beside
    the measured ones.
    """

    name: Annotated[str, Field(pattern=RUN_NAME)]
    kind: Literal["pd", "pid", "fuzzy_pd", "fuzzy_pid"]
    gains: GainsSection
    fuzzy: FuzzySection | None = None
    disturbed: bool = True
    anti_windup: bool = True
    reference_iae_rad: Vector3 | None = None

    @model_validator(mode="after")
    def _fuzzy_matches_kind(self) -> ControllerSpec:
        if self.kind.startswith("fuzzy") and self.fuzzy is None:
            raise ValueError(f"controller kind {self.kind!r} needs a 'fuzzy' section (gain bounds)")
        if not self.kind.startswith("fuzzy") and self.fuzzy is not None:
            raise ValueError(f"controller kind {self.kind!r} takes no 'fuzzy' section")
        if self.fuzzy is not None:
            for gain in ("kp", "ki", "kd"):
                low = np.broadcast_to(getattr(self.gains, gain), (3,))
                high = np.broadcast_to(getattr(self.fuzzy.high, gain), (3,))
                if np.any(high < low):
                    raise ValueError(
                        f"fuzzy.high.{gain} {high.tolist()} must be at least gains.{gain} "
                        f"{low.tolist()} (the conventional gains are the lower bounds)"
                    )
        return self


class FaultsSection(Strict):
    """Faults injected into the plant during every run (saturation is plant.torque_limit,
    sensor faults are noise: std and bias, torque disturbances are disturbances:)."""

    payload_changes: Annotated[list[PayloadChange], Field(max_length=MAX_ITEMS)] = []
    actuator_losses: Annotated[list[ActuatorLoss], Field(max_length=MAX_ITEMS)] = []


def _with_preset(data: Any, presets: dict[str, dict[str, object]], section: str) -> Any:
    """A section's mapping with its named preset's values under the fields it does not give
    (one level deep: a sub-mapping given beside the preset replaces the preset's keys one by
    one). Unknown preset names are an error naming the allowed ones."""
    if not isinstance(data, dict) or data.get("preset") is None:
        return data
    name = data["preset"]
    if name not in presets:
        allowed = ", ".join(repr(k) for k in presets)
        raise ValueError(f"{section}.preset {name!r} is not a preset; allowed: {allowed}")
    merged: dict[str, Any] = {}
    for key, value in presets[name].items():
        merged[key] = dict(value) if isinstance(value, dict) else value
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


class SensingSection(Strict):
    """The joint sensors (plant.sensing): encoders, velocity estimate, delay (s) and noise,
    starting from a named preset (plant.sensing.PRESETS) if given. Absent: the controller
    reads the plant's exact state (today's behaviour, bit for bit)."""

    preset: Literal["ideal", "industrial"] | None = None
    encoder_counts: Annotated[int, Field(ge=4, le=2**40)] | None = None
    velocity: _sensing.VelocityEstimate = _sensing.VelocityEstimate()
    delay: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = 0.0
    noise: SensorNoise = SensorNoise()

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: Any) -> Any:
        return _with_preset(data, _sensing.PRESETS, "sensing")

    def sensing(self) -> Sensing:
        return Sensing(encoder_counts=self.encoder_counts, velocity=self.velocity, delay=self.delay)


_DEFAULT_MOTOR = DCMotor()


@checked_dataclass(frozen=True, config=PARAMETERS)
class MotorSection(DCMotor):
    """The drives' motor: model ideal (the torque command acts at once and exactly) or dcmotor
    (plant.actuation.DCMotor: its fields, with documented defaults)."""

    model: Literal["ideal", "dcmotor"] = "dcmotor"

    def __post_init__(self) -> None:
        if self.model == "ideal":
            given = [
                f.name for f in _dataclass_fields(DCMotor)
                if getattr(self, f.name) != getattr(_DEFAULT_MOTOR, f.name)
            ]  # fmt: skip
            if given:
                raise ValueError(
                    f"motor model 'ideal' takes no motor constants (given: {', '.join(given)});"
                    " set model: dcmotor"
                )

    def motor(self) -> DCMotor | None:
        if self.model == "ideal":
            return None
        return DCMotor(**{f.name: getattr(self, f.name) for f in _dataclass_fields(DCMotor)})


class ActuationSection(Strict):
    """The drives (plant.actuation): command delay (s), motor, friction, torque noise (N.m),
    starting from a named preset (plant.actuation.PRESETS) if given. Absent: the torque command
    acts at once and exactly (today's behaviour, bit for bit)."""

    preset: Literal["ideal", "industrial"] | None = None
    delay: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = 0.0
    motor: MotorSection = MotorSection(model="ideal")
    friction: Friction = Friction()
    torque_noise: NonNegativeFloat = 0.0

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: Any) -> Any:
        return _with_preset(data, _actuation.PRESETS, "actuation")

    @model_validator(mode="after")
    def _buildable(self) -> ActuationSection:
        try:
            self.actuation()
        except ValidationError as exc:  # Actuation's own check, without pydantic's echo
            raise ValueError("; ".join(str(e["ctx"]["error"]) for e in exc.errors())) from None
        return self

    def actuation(self) -> Actuation:
        return Actuation(
            delay=self.delay, motor=self.motor.motor(), friction=self.friction,
            torque_noise=self.torque_noise,
        )  # fmt: skip


def fill_preset(data: dict[str, Any], keep: Iterable[str]) -> None:
    """In scenario data (a resolved dump with every default filled in), let a `sensing` or
    `actuation` preset set afterwards (a study's `set:` or grid) take effect: each field the
    preset gives and that still holds its default takes the preset's value, unless one of the
    paths in keep sets it. Without this, the dump's defaults would count as given beside the
    preset and win over it. In place."""
    sections = {"sensing": (_sensing.PRESETS, SensingSection), "actuation":
                (_actuation.PRESETS, ActuationSection)}  # fmt: skip
    kept = list(keep)
    for name, (presets, section) in sections.items():
        block = data.get(name)
        if not isinstance(block, dict) or block.get("preset") not in presets:
            continue
        default = section().model_dump()
        for key, value in presets[block["preset"]].items():
            field = f"{name}.{key}"
            if any(p == field or p.startswith((f"{field}.", f"{field}[")) for p in kept):
                continue
            if block.get(key) == default.get(key):
                block[key] = copy.deepcopy(value)
