"""How the controller's torque reaches the joints: the drives as a real robot has them.

A scenario's ``actuation:`` section is an Actuation: a command delay (s, a whole number of
physics timesteps: computation and bus latency), the motor (ideal: the commanded torque acts
at once and exactly, as in the paper; dcmotor: MuJoCo's DC motor behind a gearbox), joint
friction (Coulomb and viscous, and with the DC motor LuGre friction with a Stribeck curve)
and torque noise (the std of the torque actually produced, N.m, seeded per run).

MuJoCo models most of this, so it is generated into the MJCF (actuator_xml, joint_friction)
rather than written again in Python: the motor is MuJoCo's ``dcmotor`` actuator (resistance,
motor constant, inductance: the current's lag L/R; voltage and current limits; cogging;
rotor inertia as the actuator's armature, reflected through the gear; LuGre friction), the
Coulomb and viscous friction the joints' frictionloss and damping. delta_sim's own: the
torque noise (a joint torque drawn per control period) and the command delay, a whole number
of control periods held in the loop (sim.plant_step): MuJoCo's actuator ``delay`` reads its
history at every RK4 stage, and the last stage, at t + dt, reads the next command already,
so a delayed run was not the undelayed one with its commands shifted (measured: the states
differ from the first delayed step on), which the loop's delay line is exactly.

The DC motor is driven as a servo drive drives it (drive: current): the torque command goes
to MuJoCo's ``ff`` input, whose on-board stage sets the voltage v = (R/K) tau_m + K w_m, the
back-EMF compensated as a current-controlled drive does, clamped to voltage_limit; the
current then follows with the electrical time constant L/R and saturates at current_limit.
With drive: voltage the command is a terminal voltage v = (R/K) tau_m (a voltage-mode amplifier
that knows the stall relation only), and the back-EMF takes its share. Motor-side
quantities (tau_m, w_m) are the joint's divided and multiplied by gear_ratio.

All quantities SI: N.m, rad, rad/s, V, A, Ohm, H, s, kg m^2.
"""

from __future__ import annotations

from dataclasses import field
from typing import Annotated, Literal

from pydantic import Field
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, NonNegativeFloat

__all__ = [
    "PRESETS",
    "Actuation",
    "Cogging",
    "DCMotor",
    "Friction",
    "actuator_xml",
    "check_timestep",
    "joint_friction",
]

_Positive = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]


@checked_dataclass(frozen=True, config=PARAMETERS)
class Cogging:
    """Cogging torque amplitude * sin(periods * theta_m + phase): amplitude (N.m, motor side),
    periods per motor revolution (an integer), phase (rad)."""

    amplitude: NonNegativeFloat = 0.0
    periods: Annotated[int, Field(ge=1, le=10_000)] = 1
    phase: Annotated[float, Field(allow_inf_nan=False)] = 0.0


@checked_dataclass(frozen=True, config=PARAMETERS)
class DCMotor:
    """A DC (or brushless, by its equivalent circuit) servo motor and gearbox.

    The defaults are a 200 W servo motor (Yaskawa SGMP-02 class: rated 0.637 N.m, peak 1.91 N.m,
    torque constant 0.258 N.m/A, rotor 0.209e-4 kg m^2) on a 10:1 gearbox at a 140 V bus;
    docs/model.md gives each source. gear_ratio: motor turns per joint turn; motor_constant K
    (N.m/A = V.s/rad); resistance R (Ohm); electrical_time_constant L/R (s; 0: the current
    follows at once; else at least the physics timestep, PlantSpec checks: MuJoCo integrates
    the current explicitly, and 0.2 ms at a 1 ms step diverged in 0.2 s); voltage_limit (V);
    current_limit (A; None: the joint's torque_limit / (K gear_ratio)); rotor_inertia (kg m^2,
    motor side; gear_ratio^2 of it at the joint); drive: current (a servo drive's current
    loop) or voltage (see the module)."""

    gear_ratio: _Positive = 10.0
    motor_constant: _Positive = 0.258
    resistance: _Positive = 1.6
    electrical_time_constant: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = 1e-3
    voltage_limit: _Positive = 140.0
    current_limit: _Positive | None = None
    rotor_inertia: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = 0.209e-4
    cogging: Cogging = field(default_factory=Cogging)
    drive: Literal["current", "voltage"] = "current"

    @property
    def inductance(self) -> float:
        """L (H) = electrical_time_constant * R."""
        return self.electrical_time_constant * self.resistance

    def free_speed(self) -> float:
        """The joint rate (rad/s) at which the back-EMF equals voltage_limit: V / (K gear)."""
        return self.voltage_limit / (self.motor_constant * self.gear_ratio)


@checked_dataclass(frozen=True, config=PARAMETERS)
class Friction:
    """Joint friction, at the joint (N.m, N.m.s/rad, rad/s): coulomb and viscous become the
    joints' frictionloss and damping (added to plant.friction_loss and plant.damping); with
    static > 0 (the breakaway torque, at least coulomb) the DC motor's LuGre model takes the
    Coulomb part instead, with the Stribeck velocity stribeck_velocity and bristles of
    stiffness (N.m/rad) and damping (N.m.s/rad)."""

    coulomb: NonNegativeFloat = 0.0
    viscous: NonNegativeFloat = 0.0
    static: NonNegativeFloat = 0.0
    stribeck_velocity: _Positive = 0.1
    stiffness: _Positive = 1e4
    damping: NonNegativeFloat = 0.1

    def __post_init__(self) -> None:
        if self.static and self.static < self.coulomb:
            raise ValueError(
                f"friction.static {self.static:g} N.m (breakaway) must be at least "
                f"friction.coulomb {self.coulomb:g} N.m"
            )

    @property
    def lugre(self) -> bool:
        return self.static > 0


@checked_dataclass(frozen=True, config=PARAMETERS)
class Actuation:
    """The drives (see the module): delay (s, a whole number of control periods), motor (None:
    ideal), friction, torque_noise (std, N.m, one value for the three joints)."""

    delay: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = 0.0
    motor: DCMotor | None = None
    friction: Friction = field(default_factory=Friction)
    torque_noise: NonNegativeFloat = 0.0

    def __post_init__(self) -> None:
        if self.friction.lugre and self.motor is None:
            raise ValueError(
                "friction.static (LuGre friction with a Stribeck curve) is part of the DC motor "
                "model: set motor: {model: dcmotor}, or give coulomb and viscous friction only"
            )

    @property
    def ideal(self) -> bool:
        """True when the torque command acts at once, exactly, with no friction of its own."""
        f = self.friction
        return (
            self.delay == 0
            and self.motor is None
            and not (f.coulomb or f.viscous or f.lugre)
            and self.torque_noise == 0
        )

    def ctrl_scale(self) -> float:
        """MuJoCo ctrl per joint torque command (1/gear for the current drive, R/(K gear) V
        per N.m for the voltage drive, 1 for the ideal motor)."""
        m = self.motor
        if m is None:
            return 1.0
        if m.drive == "current":
            return 1.0 / m.gear_ratio
        return m.resistance / (m.motor_constant * m.gear_ratio)


PRESETS: dict[str, dict[str, object]] = {
    "ideal": {},
    # A small industrial Delta robot's drives (docs/model.md gives each number's source): the
    # command applied one 1 ms bus cycle after it was computed (cyclic synchronous torque mode),
    # the default DCMotor (200 W servo, 10:1 gearbox), gearbox friction of 2 % of the 10 N.m
    # joint torque range (Coulomb, plus viscous), and 1 % torque ripple noise. No LuGre: its
    # bristles need a timestep far below 1 ms (check_timestep).
    "industrial": {
        "delay": 0.001,
        "motor": {},
        "friction": {"coulomb": 0.2, "viscous": 0.05},
        "torque_noise": 0.1,
    },
}
"""Named actuation presets (see sensing.PRESETS for how a preset and fields combine)."""


def _f(*values: float) -> str:
    return " ".join(f"{v:.12g}" if abs(v) > 1e-15 else "0" for v in values)


def actuator_xml(
    name: str, joint: str, actuation: Actuation, torque_limit: float, timestep: float
) -> str:
    """The MJCF <actuator> child driving joint: a motor (ideal) or a dcmotor. torque_limit
    (N.m) is the joint's command range. (The command delay is the loop's, see the module.)"""
    delay = ""
    m = actuation.motor
    if m is None:
        return (
            f'    <motor name="{name}" joint="{joint}" gear="1" '
            f'ctrlrange="{_f(-torque_limit, torque_limit)}"{delay}/>'
        )
    g, k, r = m.gear_ratio, m.motor_constant, m.resistance
    current = m.current_limit if m.current_limit is not None else torque_limit / (k * g)
    command = torque_limit * actuation.ctrl_scale()
    attrs = [
        f'name="{name}" joint="{joint}" gear="{_f(g)}"',
        f'motorconst="{_f(k)}" resistance="{_f(r)}"',
        f'ctrlrange="{_f(-command, command)}"',
        f'saturation="0 {_f(current)} 0"',
    ]
    if m.electrical_time_constant:
        attrs.append(f'inductance="{_f(m.inductance)} 0"')
    if m.drive == "current":
        attrs.append(f'input="ff" controller="0 0 0 0 0 {_f(m.voltage_limit)}"')
    else:
        attrs.append('input="voltage"')
        command = min(command, m.voltage_limit)
        attrs[2] = f'ctrlrange="{_f(-command, command)}"'
    if m.rotor_inertia:
        attrs.append(f'armature="{_f(m.rotor_inertia)}"')
    c = m.cogging
    if c.amplitude:
        attrs.append(f'cogging="{_f(c.amplitude)} {c.periods} {_f(c.phase)}"')
    f = actuation.friction
    if f.lugre:
        # LuGre acts in the actuator's (motor's) space: torques / gear, rates * gear,
        # stiffness and bristle damping (torque per angle, per rate) / gear^2.
        lugre = (f.stiffness / g**2, f.damping / g**2, f.coulomb / g, f.static / g)
        attrs.append(f'lugre="{_f(*lugre, f.stribeck_velocity * g)}"')
    return "    <dcmotor " + " ".join(attrs) + f"{delay}/>"


def check_timestep(actuation: Actuation, timestep: float) -> None:
    """ValueError unless the motor's electrical time constant is 0 or at least the physics
    timestep (s), and LuGre's bristle dynamics are slow enough for it: their rate
    stiffness * w / coulomb (1/s; the same at the joint and the motor) at the motor's free
    speed w (rad/s at the joint) times the timestep at most 1 (MuJoCo integrates them
    explicitly: at 1 ms, 1e4 N.m/rad bristles diverged within 3 steps)."""
    f = actuation.friction
    if f.lugre and actuation.motor is not None:
        speed = actuation.motor.free_speed()
        rate = f.stiffness * speed / max(f.coulomb, 1e-12)
        if rate * timestep > 1.0:
            stiffness = f.coulomb / (speed * timestep)
            raise ValueError(
                f"actuation.friction: LuGre bristles of stiffness {f.stiffness:g} N.m/rad move "
                f"at up to {rate:.3g} 1/s (stiffness x free speed {speed:.3g} rad/s / coulomb "
                f"{f.coulomb:g} N.m), too fast for the physics timestep {timestep:g} s: use a "
                f"timestep of at most {1 / rate:.3g} s, bristles of at most {stiffness:.3g} "
                "N.m/rad, or friction without static (Coulomb and viscous only)"
            )
    m = actuation.motor
    if m is not None and 0 < m.electrical_time_constant < timestep * (1 - 1e-9):
        raise ValueError(
            f"actuation.motor.electrical_time_constant {m.electrical_time_constant:g} s is "
            f"shorter than the physics timestep {timestep:g} s, which MuJoCo cannot integrate "
            "stably: set it to 0 (the current follows at once) or at least the timestep, or "
            "shorten the timestep"
        )


def joint_friction(actuation: Actuation) -> tuple[float, float]:
    """(frictionloss N.m, damping N.m.s/rad) the joints get from the actuation's friction:
    the Coulomb part only where LuGre does not already model it."""
    f = actuation.friction
    return (0.0 if f.lugre else f.coulomb), f.viscous
