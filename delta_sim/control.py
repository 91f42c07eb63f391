"""Computed-torque control with PD / PID feedback and fuzzy supervisory gain scheduling.

Section IV of the paper. The control law is Eq. 28, tau = M-hat(q) u + H-hat(q, qdot), with the
analytic model evaluated at the MEASURED state and its own parameters (so a scenario can give
the controller a wrong payload or mass on purpose), and u from Eq. 32 (PD) or Eq. 33 (PID):

    u = qddot_d + K_D (qdot_d - qdot) + K_P (q_d - q) [+ K_I int (q_d - q) dt].

With an exact model this leaves the linear error dynamics of Eqs. 34-35. Torques saturate to
the actuator range; the integral uses conditional integration (anti-windup): a joint whose
command is saturated does not integrate an error that would push it further into saturation.

Sampled-data hold compensation: the torque is computed at t_k and held for one control period
T. Held constant, it lags the torque the reference needs by half a period on average, which
leaves a tracking error of order T (5e-4 rad at 1 kHz on Eq. 37). With hold_compensation the
controller adds tau_d(t_k + T/2) - tau_d(t_k), the change of the model's inverse-dynamics
torque along the reference over half a period (precomputed for the whole reference by
hold_corrections); the feedback is unchanged.

The fuzzy supervisor (Figs. 5, 6, 9) re-tunes the gains of each joint from (e, edot) while the
robot runs; the gain law and its reasoning are in docs/control.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim import dynamics
from delta_sim._types import PARAMETERS, PositiveFloat
from delta_sim.fastmodel import fast_dynamics_terms
from delta_sim.fuzzy import FuzzyEngine, FuzzySystem
from delta_sim.kinematics import JointMotion
from delta_sim.params import RobotParams

__all__ = [
    "ComputedTorque",
    "ControlOutput",
    "ControllerKind",
    "FuzzySupervisor",
    "GainBounds",
    "Gains",
    "SupervisorScaling",
]

Array = NDArray[np.float64]
ControllerKind = Literal["pd", "pid", "fuzzy_pd", "fuzzy_pid"]
GAIN_NAMES = ("kp", "ki", "kd")


def _per_joint(value: float | ArrayLike, name: str, allow_zero: bool = True) -> Array:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    ok = np.all(np.isfinite(arr)) and (np.all(arr >= 0) if allow_zero else np.all(arr > 0))
    if not ok:
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be {kind} (one number or one per joint), got {value!r}")
    return arr


@dataclass(frozen=True)
class Gains:
    """Diagonal feedback gains per joint: kp in 1/s^2, ki in 1/s^3, kd in 1/s (Eqs. 32-33)."""

    kp: Array
    kd: Array
    ki: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in GAIN_NAMES:
            object.__setattr__(self, name, _per_joint(getattr(self, name), name))

    def as_matrix(self) -> Array:
        """Gains as a (3 joints, 3) array with columns kp, ki, kd."""
        return np.stack([self.kp, self.ki, self.kd], axis=-1)


@dataclass(frozen=True)
class GainBounds:
    """The interval [low, high] each gain of each joint stays in under the supervisor."""

    low: Gains
    high: Gains

    def __post_init__(self) -> None:
        lo, hi = self.low.as_matrix(), self.high.as_matrix()
        if np.any(hi < lo):
            j, k = np.argwhere(hi < lo)[0]
            raise ValueError(
                f"gain bound of {GAIN_NAMES[k]} on joint {j + 1}: high {hi[j, k]} < low {lo[j, k]}"
            )


@checked_dataclass(frozen=True, config=PARAMETERS)
class SupervisorScaling:
    """Input scalings of the fuzzy systems: the error (rad) and error rate (rad/s) that map to
    the edge of the normalised universe [-1, 1]; one pair per gain (kp, ki, kd)."""

    e: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.02, 0.02, 0.02)
    edot: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.2, 0.2, 0.2)


@dataclass(frozen=True)
class FuzzySupervisor:
    """Fuzzy gain scheduling: 9 fuzzy systems (3 joints x kp, ki, kd) evaluated in one call.

    For joint i and gain k, the Table III system gives u_ik from the normalised (e_i, edot_i);
    the gain is K_ik = low_ik + (high_ik - low_ik) |u_ik| / u_max, with u_max the largest
    output the system can give. Table III's output is signed like e + edot, so its magnitude is
    large when the error is large and growing and small when the error is already decaying on
    its own: the gains rise above their conventional values only while an error builds up, and
    every gain stays inside [low, high].
    """

    bounds: GainBounds
    scaling: SupervisorScaling = field(default_factory=SupervisorScaling)
    system: FuzzySystem = field(default_factory=FuzzySystem)
    engine: FuzzyEngine = field(init=False, repr=False, compare=False)
    _e_scale: Array = field(init=False, repr=False, compare=False)
    _edot_scale: Array = field(init=False, repr=False, compare=False)
    _low: Array = field(init=False, repr=False, compare=False)
    _span: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "engine", FuzzyEngine(self.system))
        set_(self, "_e_scale", np.asarray(self.scaling.e, dtype=float))
        set_(self, "_edot_scale", np.asarray(self.scaling.edot, dtype=float))
        set_(self, "_low", self.bounds.low.as_matrix())
        set_(self, "_span", self.bounds.high.as_matrix() - self.bounds.low.as_matrix())

    def levels(self, e: ArrayLike, edot: ArrayLike) -> Array:
        """|u| / u_max in [0, 1] of the 9 systems, shape (3 joints, 3 gains)."""
        e_n = np.asarray(e, dtype=float)[:, None] / self._e_scale
        edot_n = np.asarray(edot, dtype=float)[:, None] / self._edot_scale
        level = np.abs(self.engine.evaluate(e_n, edot_n)) / self.engine.output_limit
        return np.minimum(level, 1.0)

    def gains(self, e: ArrayLike, edot: ArrayLike) -> Array:
        """Scheduled gains, shape (3 joints, 3) with columns kp, ki, kd, for errors e (rad)
        and error rates edot (rad/s) of the three joints."""
        return self._low + self._span * self.levels(e, edot)


@dataclass(frozen=True)
class ControlOutput:
    """One control step: applied torque (N.m, saturated), the unsaturated command, the gains
    used (3 joints x kp, ki, kd), the joint error e = q_d - q (rad) and its rate (rad/s)."""

    tau: Array
    tau_command: Array
    gains: Array
    e: Array
    edot: Array


class ComputedTorque:
    """Computed-torque controller (Eq. 28) with PD or PID feedback, optionally supervised.

    model: the controller's own robot parameters (M-hat, H-hat). integral: PID if True.
    torque_limit: actuator range (N.m). supervisor: fuzzy gain scheduling, or None for
    constant gains. anti_windup: conditional integration (off only to study windup). The
    integrator state is the only state; reset() clears it.
    """

    def __init__(
        self,
        model: RobotParams,
        gains: Gains,
        integral: bool,
        torque_limit: float,
        supervisor: FuzzySupervisor | None = None,
        anti_windup: bool = True,
    ) -> None:
        if not torque_limit > 0:
            raise ValueError(f"torque_limit must be positive (N.m), got {torque_limit!r}")
        self.model = model
        self.base_gains = gains
        self.integral = integral
        self.torque_limit = float(torque_limit)
        self.supervisor = supervisor
        self.anti_windup = anti_windup
        self._int_e = np.zeros(3)
        self._saturated = np.zeros(3)

    @property
    def kind(self) -> ControllerKind:
        base = "pid" if self.integral else "pd"
        return f"fuzzy_{base}" if self.supervisor else base  # type: ignore[return-value]

    @property
    def integral_state(self) -> Array:
        """int_0^t e dt per joint (rad s)."""
        return self._int_e.copy()

    def reset(self) -> None:
        self._int_e[:] = 0.0
        self._saturated[:] = 0.0

    def hold_corrections(self, ref: JointMotion, ref_mid: JointMotion) -> Array:
        """tau_d(t_k + T/2) - tau_d(t_k) (N.m) for references sampled at the control instants
        and half a period later, shape (n, 3); from the controller's own model."""
        now = dynamics.inverse_dynamics(ref.q, ref.qdot, ref.qddot, self.model)
        mid = dynamics.inverse_dynamics(ref_mid.q, ref_mid.qdot, ref_mid.qddot, self.model)
        return mid - now

    def __call__(
        self,
        q: ArrayLike,
        qdot: ArrayLike,
        ref: JointMotion,
        dt: float,
        hold_correction: ArrayLike | None = None,
    ) -> ControlOutput:
        """Torque for the measured state (q rad, qdot rad/s) and the reference at this instant;
        dt (s) is the control period, used to integrate the error; hold_correction (N.m) is
        this instant's row of hold_corrections, or None for none."""
        q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
        e = ref.q - q
        edot = ref.qdot - qdot
        if self.supervisor is not None:
            gains = self.supervisor.gains(e, edot)
        else:
            gains = self.base_gains.as_matrix()
        kp, ki, kd = gains[:, 0], gains[:, 1], gains[:, 2]
        u = ref.qddot + kd * edot + kp * e
        if self.integral:
            # Conditional integration: skip joints whose last command was saturated in the
            # direction this error would push.
            winding = (self._saturated * e > 0) & self.anti_windup
            self._int_e += np.where(winding, 0.0, e) * dt
            u = u + ki * self._int_e
        terms = fast_dynamics_terms(q, qdot, self.model)
        command = terms.M @ u + terms.H
        if hold_correction is not None:
            command = command + hold_correction
        tau = np.clip(command, -self.torque_limit, self.torque_limit)
        self._saturated = np.sign(command) * (np.abs(command) > self.torque_limit)
        return ControlOutput(tau=tau, tau_command=command, gains=gains, e=e, edot=edot)
