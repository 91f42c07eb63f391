"""Computed torque on a model given by its base parameters: the identified, the paper's or the
true one, through the same law, so that the three compare directly.

tau = Y_base(q, qdot, u) beta with u = qddot_d + K_D edot + K_P e (+ K_I int e), which is
M-hat(q) u + C-hat(q, qdot) qdot + G-hat(q) + friction-hat (Eqs. 28, 32, 33 with the model
linear in its parameters, delta_sim.model.regressor). The Coulomb term uses the reference's
velocity sign (friction feedforward as drives do it: the measured rate's sign chatters at
rest). A Controller (delta_sim.control.computed_torque.Controller): one call per run and step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from delta_sim._types import Array
from delta_sim.control.computed_torque import ControlOutput
from delta_sim.identification.base import BaseParameters
from delta_sim.model import regressor
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.params import Geometry

__all__ = ["BaseModelComputedTorque"]


@dataclass
class BaseModelComputedTorque:
    """Computed-torque PD (ki = 0) or PID on the base-parameter model beta (see the module).

    kp (1/s^2), kd (1/s), ki (1/s^3) per joint or scalar; geometry and g of the model."""

    beta: Array
    base: BaseParameters
    geometry: Geometry
    kp: float | Array
    kd: float | Array
    ki: float | Array = 0.0
    g: float = 9.8
    kind: str = "ct_base_model"
    _integral: Array = field(default_factory=lambda: np.zeros(3), repr=False)

    def __post_init__(self) -> None:
        self.beta = np.asarray(self.beta, dtype=float)
        if self.beta.shape != (self.base.count,):
            raise ValueError(
                f"the model needs {self.base.count} base parameters "
                f"({', '.join(self.base.short_names)}), got shape {self.beta.shape}"
            )
        self._fc = [
            k for k, n in enumerate(self.base.short_names) if n.startswith("FC")
        ]  # the Coulomb columns, one per joint

    def reset(self) -> None:
        self._integral = np.zeros(3)

    def __call__(self, q: Array, qdot: Array, ref: JointMotion, dt: float) -> ControlOutput:
        e = np.asarray(ref.q) - q
        edot = np.asarray(ref.qdot) - qdot
        u = np.asarray(ref.qddot) + self.kd * edot + self.kp * e
        if np.any(self.ki):
            self._integral = self._integral + e * dt
            u = u + self.ki * self._integral
        y = self.base.columns(regressor.regressor(q, qdot, u, self.geometry, self.g))
        for k in self._fc:
            j = int(regressor.PARAMETER_NAMES[self.base.independent[k]][-1]) - 1
            y[j, k] = np.sign(ref.qdot[j])
        return ControlOutput(tau=y @ self.beta)
