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
from delta_sim.model import regressor
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.params import Geometry

__all__ = ["BaseModelComputedTorque"]


@dataclass
class BaseModelComputedTorque:
    """Computed-torque PD (ki = 0) or PID on the base-parameter model beta (see the module).

    beta: the base parameters, the standard parameters (delta_sim.model.regressor) at positions
    `independent` with the dependent ones folded in (delta_sim.identification.base); kp (1/s^2),
    kd (1/s), ki (1/s^3) per joint or scalar; geometry and g of the model."""

    beta: Array
    independent: tuple[int, ...]
    geometry: Geometry
    kp: float | Array
    kd: float | Array
    ki: float | Array = 0.0
    g: float = 9.8
    kind: str = "ct_base_model"
    _integral: Array = field(default_factory=lambda: np.zeros(3), repr=False)

    def __post_init__(self) -> None:
        self.beta = np.asarray(self.beta, dtype=float)
        self.independent = tuple(int(k) for k in self.independent)
        names = [regressor.PARAMETER_NAMES[k] for k in self.independent]
        if self.beta.shape != (len(names),):
            raise ValueError(
                f"the model needs {len(names)} base parameters ({', '.join(names)}), "
                f"got shape {self.beta.shape}"
            )
        # the Coulomb columns: (position in beta, joint)
        self._fc = [(k, int(n[-1]) - 1) for k, n in enumerate(names) if n.startswith("FC")]

    def reset(self) -> None:
        self._integral = np.zeros(3)

    def __call__(self, q: Array, qdot: Array, ref: JointMotion, dt: float) -> ControlOutput:
        e = np.asarray(ref.q) - q
        edot = np.asarray(ref.qdot) - qdot
        u = np.asarray(ref.qddot) + self.kd * edot + self.kp * e
        if np.any(self.ki):
            self._integral = self._integral + e * dt
            u = u + self.ki * self._integral
        y = regressor.regressor(q, qdot, u, self.geometry, self.g)[:, list(self.independent)]
        for k, j in self._fc:
            y[j, k] = np.sign(ref.qdot[j])
        return ControlOutput(tau=y @ self.beta)
