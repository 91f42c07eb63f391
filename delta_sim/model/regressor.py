"""The robot's dynamics linear in its parameters: tau = Y(q, qdot, qddot) @ pi.

The virtual-work model of delta_sim.model.dynamics (Eqs. 15-26) is linear in the masses and
inertias; with joint friction it stays linear. The standard parameter vector pi (22 values,
PARAMETER_NAMES, SI units) is, per limb i = 1..3 (joint q1i):

* ``ZZ{i}``: the upper link's inertia about its hinge, with the rotor's reflected inertia and
  the joint armature (kg m^2). Column: qddot_i on joint i.
* ``MX{i}``: the upper link's first moment along the link, m x_G (kg m). Column:
  g cos q_i on joint i (Eq. 16 with the kinematics' q1 direction: V = MX g sin q_i).
* ``MB{i}``: the mass lumped at the rod ends B_i on the link (kg; the paper: m_b, half of each
  of the two rods). Column: a^2 qddot_i + a g cos q_i on joint i.
* ``MC{i}``: the mass lumped at the rod ends C_i on the platform (kg; the paper: m_b). Column:
  the platform's.
* ``FC{i}``, ``FV{i}``, ``OFF{i}``: Coulomb friction (N.m, column sign(qdot_i)), viscous
  friction (N.m s/rad, column qdot_i) and a torque offset (N.m, column 1) on joint i.

and ``MP``, the platform's mass with any payload (kg), whose column is
J^-T (J^-1 qddot + d(J^-1)/dt qdot) + g (J^-1)_{3,:}^T (Eqs. 17, 19, 26).

The paper's model is pi = paper_parameters(params): ZZ = m_a a^2 / 3, MX = m_a a / 2,
MB = MC = m_b, MP = m_p, no friction; then Y @ pi equals dynamics.inverse_dynamics.
Only combinations of these are identifiable (MB with ZZ and MX, MC with MP): see
delta_sim.identification.base. Arrays accept leading batch dimensions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.model.params import Geometry, RobotParams

__all__ = [
    "LIMB_PARAMETERS",
    "N_PARAMETERS",
    "PARAMETER_NAMES",
    "PARAMETER_UNITS",
    "paper_parameters",
    "parameter_index",
    "predicted_torque",
    "regressor",
]

LIMB_PARAMETERS = ("ZZ", "MX", "MB", "MC", "FC", "FV", "OFF")
"""The per-limb parameters, in the order they appear for each limb."""

PARAMETER_NAMES: tuple[str, ...] = (
    *(f"{name}{i}" for i in (1, 2, 3) for name in LIMB_PARAMETERS),
    "MP",
)
"""Names of the 22 standard parameters, in the order of pi and of Y's columns."""

N_PARAMETERS = len(PARAMETER_NAMES)

_UNITS = {"ZZ": "kg m^2", "MX": "kg m", "MB": "kg", "MC": "kg", "FC": "N.m",
          "FV": "N.m s/rad", "OFF": "N.m", "MP": "kg"}  # fmt: skip
PARAMETER_UNITS: dict[str, str] = {name: _UNITS[name.rstrip("123")] for name in PARAMETER_NAMES}
"""The SI unit of each standard parameter."""


def parameter_index(name: str) -> int:
    """Position of the parameter called name in pi; KeyError naming the known ones."""
    try:
        return PARAMETER_NAMES.index(name)
    except ValueError:
        known = ", ".join(PARAMETER_NAMES)
        raise KeyError(f"no dynamic parameter {name!r}; known: {known}") from None


def paper_parameters(params: RobotParams) -> Array:
    """The standard parameters of the paper's model (Table II, no friction), shape (22,)."""
    m, a = params.masses, params.geometry.a
    limb = {"ZZ": m.m_a * a**2 / 3.0, "MX": m.m_a * a / 2.0, "MB": m.m_b, "MC": m.m_b}
    pi = np.zeros(N_PARAMETERS)
    for i in (1, 2, 3):
        for name, value in limb.items():
            pi[parameter_index(f"{name}{i}")] = value
    pi[parameter_index("MP")] = m.m_p
    return pi


def _platform_column(q: Array, qdot: Array, qddot: Array, geometry: Geometry, g: float) -> Array:
    """Torque per kg moving with the platform (N.m/kg), shape (..., 3)."""
    p = kinematics.forward_kinematics(q, geometry)
    a_mat, b_diag = kinematics.jacobian_factors(q, p, geometry)
    j_inv = np.linalg.solve(a_mat, np.eye(3) * b_diag[..., None, :])
    pdot = np.einsum("...ij,...j->...i", j_inv, qdot)
    j_dot = kinematics.jacobian_dot(q, p, pdot, geometry)
    pddot = np.einsum("...ij,...j->...i", j_inv, qddot) - np.einsum(
        "...ij,...jk,...k->...i", j_inv, j_dot, pdot
    )
    column: Array = np.einsum("...ji,...j->...i", j_inv, pddot) + g * j_inv[..., 2, :]
    return column


def regressor(
    q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike, geometry: Geometry, g: float = 9.8
) -> Array:
    """Y(q, qdot, qddot), shape (..., 3, 22): tau = Y @ pi (N.m) for the standard parameters.

    q (rad), qdot (rad/s), qddot (rad/s^2) of the actuated joints, each (..., 3); g the gravity
    acceleration (m/s^2) along -z. Coulomb friction's column is sign(qdot), 0 at rest.
    """
    q, qdot, qddot = (np.asarray(x, dtype=float) for x in (q, qdot, qddot))
    shape = np.broadcast_shapes(q.shape, qdot.shape, qddot.shape)
    q, qdot, qddot = (np.broadcast_to(x, shape) for x in (q, qdot, qddot))
    a = geometry.a
    y = np.zeros((*shape, N_PARAMETERS))
    platform = _platform_column(q, qdot, qddot, geometry, g)
    gravity_arm = g * np.cos(q)
    for j in range(3):
        i = j + 1
        columns = {
            "ZZ": qddot[..., j],
            "MX": gravity_arm[..., j],
            "MB": a**2 * qddot[..., j] + a * gravity_arm[..., j],
            "FC": np.sign(qdot[..., j]),
            "FV": qdot[..., j],
            "OFF": np.ones(shape[:-1]),
        }
        for name, value in columns.items():
            y[..., j, parameter_index(f"{name}{i}")] = value
        # MC_i rides with the platform: its column is the platform's on every joint
        y[..., :, parameter_index(f"MC{i}")] = platform
    y[..., :, parameter_index("MP")] = platform
    return y


def predicted_torque(
    pi: ArrayLike,
    q: ArrayLike,
    qdot: ArrayLike,
    qddot: ArrayLike,
    geometry: Geometry,
    g: float = 9.8,
) -> Array:
    """tau = Y(q, qdot, qddot) @ pi (N.m), shape (..., 3), for standard parameters pi (22,)."""
    pi = np.asarray(pi, dtype=float)
    if pi.shape != (N_PARAMETERS,):
        raise ValueError(
            f"dynamic parameters must be {N_PARAMETERS} values ({', '.join(PARAMETER_NAMES)}), "
            f"got shape {pi.shape}"
        )
    out: Array = regressor(q, qdot, qddot, geometry, g) @ pi
    return out
