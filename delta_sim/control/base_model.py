"""Computed torque on a model given by its base parameters: the identified, the paper's or the
true one, through the same law as delta_sim.control.computed_torque, so that they compare
directly.

tau = Y_base(q, qdot, u) beta with u = qddot_d + K_D edot + K_P e (+ K_I int e), which is
M-hat(q) u + C-hat(q, qdot) qdot + G-hat(q) + friction-hat (Eqs. 28, 32, 33 with the model
linear in its parameters, delta_sim.model.regressor). Everything else is ComputedTorque's: the
gains constant or scheduled by a fuzzy supervisor (Table III), conditional integration
(anti-windup), the command clipped to the torque range, and the hold correction the loop
passes in (hold_corrections, from this model). The Coulomb term uses the reference's velocity
sign (friction feedforward as drives do it: the measured rate's sign chatters at rest). A
Controller (delta_sim.control.computed_torque.Controller): one call per run and step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.control.computed_torque import ControlOutput, FuzzySupervisor
from delta_sim.model import regressor
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.params import Geometry

__all__ = ["BaseModelComputedTorque"]


@dataclass
class BaseModelComputedTorque:
    """Computed-torque PD, PID, Fuzzy-PD or Fuzzy-PID on the base-parameter model beta.

    beta: the base parameters, the standard parameters (delta_sim.model.regressor) at positions
    `independent` with the dependent ones folded in (delta_sim.identification.base); kp (1/s^2),
    kd (1/s), ki (1/s^3) per joint or scalar (the low gains under a supervisor); geometry and g
    of the model. integral: PID (default: whenever ki is non-zero). torque_limit (N.m): the
    command is clipped to it (default: no limit). supervisor: fuzzy gain scheduling, as
    ComputedTorque's. anti_windup: conditional integration, as ComputedTorque's."""

    beta: Array
    independent: tuple[int, ...]
    geometry: Geometry
    kp: float | Array
    kd: float | Array
    ki: float | Array = 0.0
    g: float = 9.8
    kind: str = "ct_base_model"
    integral: bool | None = None
    torque_limit: float = math.inf
    supervisor: FuzzySupervisor | None = None
    anti_windup: bool = True
    _integral: Array = field(default_factory=lambda: np.zeros(3), repr=False)
    _saturated: Array = field(default_factory=lambda: np.zeros(3), repr=False)

    def __post_init__(self) -> None:
        self.beta = np.asarray(self.beta, dtype=float)
        self.independent = tuple(int(k) for k in self.independent)
        names = [regressor.PARAMETER_NAMES[k] for k in self.independent]
        if self.beta.shape != (len(names),):
            raise ValueError(
                f"the model needs {len(names)} base parameters ({', '.join(names)}), "
                f"got shape {self.beta.shape}"
            )
        if not self.torque_limit > 0:
            raise ValueError(f"torque_limit must be positive (N.m), got {self.torque_limit!r}")
        if self.integral is None:
            self.integral = bool(np.any(self.ki))
        # (3 joints, kp ki kd), the constant gains
        gains = (self.kp, self.ki, self.kd)
        self._gains = np.stack([np.broadcast_to(np.asarray(k, float), (3,)) for k in gains], 1)
        # the Coulomb columns: (position in beta, joint)
        self._fc = [(k, int(n[-1]) - 1) for k, n in enumerate(names) if n.startswith("FC")]

    def reset(self) -> None:
        self._integral = np.zeros(3)
        self._saturated = np.zeros(3)

    def torque(self, q: Array, qdot: Array, u: Array, qdot_d: Array) -> Array:
        """Y_base(q, qdot, u) beta (N.m) for states and accelerations (..., 3), the Coulomb
        columns signed by the reference's velocity qdot_d."""
        y = regressor.regressor(q, qdot, u, self.geometry, self.g)[..., list(self.independent)]
        for k, j in self._fc:
            y[..., j, k] = np.sign(qdot_d[..., j])
        return np.asarray(y @ self.beta)

    def hold_corrections(self, ref: JointMotion, ref_mid: JointMotion) -> Array:
        """tau_d(t_k + T/2) - tau_d(t_k) (N.m, (n, 3)) from this model, for references sampled
        at the control instants and half a period later (as ComputedTorque.hold_corrections)."""
        now = self.torque(ref.q, ref.qdot, ref.qddot, ref.qdot)
        mid = self.torque(ref_mid.q, ref_mid.qdot, ref_mid.qddot, ref_mid.qdot)
        return mid - now

    def __call__(
        self,
        q: Array,
        qdot: Array,
        ref: JointMotion,
        dt: float,
        hold_correction: ArrayLike | None = None,
    ) -> ControlOutput:
        e = np.asarray(ref.q) - q
        edot = np.asarray(ref.qdot) - qdot
        gains = self._gains if self.supervisor is None else self.supervisor.gains(e, edot)
        kp, ki, kd = gains[:, 0], gains[:, 1], gains[:, 2]
        u = np.asarray(ref.qddot) + kd * edot + kp * e
        if self.integral:
            winding = (self._saturated * e > 0) & self.anti_windup
            self._integral = self._integral + np.where(winding, 0.0, e) * dt
            u = u + ki * self._integral
        command = self.torque(q, qdot, u, np.asarray(ref.qdot))
        if hold_correction is not None:
            command = command + np.asarray(hold_correction, dtype=float)
        tau = np.clip(command, -self.torque_limit, self.torque_limit)
        self._saturated = np.sign(command) * (np.abs(command) > self.torque_limit)
        return ControlOutput(tau=tau, tau_command=command, gains=gains.copy(), e=e, edot=edot)
