"""Joint-space dynamics of the 3-RRPaR robot by virtual work (Section III, Eqs. 15-26).

Under the paper's hypotheses (massless rods with half of each rod's mass m_b at each end, uniform
upper links, no friction), the model is tau = M(q) qddot + C(q, qdot) qdot + G(q) (Eq. 26) with

    M = I_a + J^-T M_p J^-1,  C qdot = J^-T M_p d(J^-1)/dt qdot,  G = -M_Ga - J^-T F_Gp,

I_a = (m_a/3 + m_b) a^2 I (Eq. 18) and M_p = (m_p + 3 m_b) I (Eq. 19). With the kinematics'
convention (q1 from x_i towards z_i, z up) the upper-link potential is (m_a/2 + m_b) g a sin q1i,
so the gravity torque vector is M_Ga = -(m_a/2 + m_b) g a cos q1 (the paper prints + under the
opposite q1 direction; see docs/model.md). Arrays accept leading batch dimensions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.model.params import RobotParams
from delta_sim.model.trajectory import Trajectory, joint_reference

__all__ = [
    "DynamicsTerms",
    "dynamics_terms",
    "gravity",
    "inverse_dynamics",
    "kinetic_energy",
    "mass_matrix",
    "potential_energy",
    "trajectory_torques",
]


@dataclass(frozen=True)
class DynamicsTerms:
    """The terms of Eq. 26 at one state; M and C in kg m^2, G and H = C qdot + G in N.m."""

    M: Array
    C: Array
    G: Array
    H: Array


def _upper_link_inertia(params: RobotParams) -> float:
    """I_a of Eq. 18 for one link, kg m^2: uniform link about its end plus m_b at B_i."""
    m, a = params.masses, params.geometry.a
    return (m.m_a / 3.0 + m.m_b) * a**2


def _inverse_jacobian(q: Array, p: Array, params: RobotParams) -> Array:
    a_mat, b_diag = kinematics.jacobian_factors(q, p, params.geometry)
    return np.asarray(np.linalg.solve(a_mat, np.eye(3) * b_diag[..., None, :]), dtype=float)


def mass_matrix(q: ArrayLike, params: RobotParams) -> Array:
    """M(q) = I_a + J^-T M_p J^-1 (Eq. 26), kg m^2, shape (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    p = kinematics.forward_kinematics(q, params.geometry)
    return _mass(_inverse_jacobian(q, p, params), params)


def _mass(j_inv: Array, params: RobotParams) -> Array:
    j_inv_t = np.swapaxes(j_inv, -1, -2)
    return _upper_link_inertia(params) * np.eye(3) + params.masses.platform_mass * j_inv_t @ j_inv


def gravity(q: ArrayLike, params: RobotParams) -> Array:
    """G(q) = -M_Ga - J^-T F_Gp (Eqs. 16, 17, 26), N.m: the torque that holds the robot still."""
    q = np.asarray(q, dtype=float)
    p = kinematics.forward_kinematics(q, params.geometry)
    return _gravity(q, _inverse_jacobian(q, p, params), params)


def _gravity(q: Array, j_inv: Array, params: RobotParams) -> Array:
    m, a = params.masses, params.geometry.a
    link = (0.5 * m.m_a + m.m_b) * m.g * a * np.cos(q)
    return link + m.platform_mass * m.g * j_inv[..., 2, :]


def dynamics_terms(q: ArrayLike, qdot: ArrayLike, params: RobotParams) -> DynamicsTerms:
    """M, C, G and H = C qdot + G of Eqs. 26-27 at joint state (q rad, qdot rad/s).

    C = J^-T M_p d(J^-1)/dt with d(J^-1)/dt = -J^-1 Jdot J^-1, Jdot from the analytic kinematics.
    """
    q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
    geometry, m_plat = params.geometry, params.masses.platform_mass
    p = kinematics.forward_kinematics(q, geometry)
    j_inv = _inverse_jacobian(q, p, params)
    pdot = np.einsum("...ij,...j->...i", j_inv, qdot)
    j_dot = kinematics.jacobian_dot(q, p, pdot, geometry)
    j_inv_dot = -j_inv @ j_dot @ j_inv
    j_inv_t = np.swapaxes(j_inv, -1, -2)
    mass = _mass(j_inv, params)
    coriolis = m_plat * j_inv_t @ j_inv_dot
    grav = _gravity(q, j_inv, params)
    bias = np.einsum("...ij,...j->...i", coriolis, qdot) + grav
    return DynamicsTerms(M=mass, C=coriolis, G=grav, H=bias)


def inverse_dynamics(q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike, params: RobotParams) -> Array:
    """Actuator torques tau = M qddot + H (Eq. 27), N.m, for a joint motion."""
    terms = dynamics_terms(q, qdot, params)
    return np.einsum("...ij,...j->...i", terms.M, np.asarray(qddot, dtype=float)) + terms.H


def trajectory_torques(
    trajectory: Trajectory,
    t: ArrayLike,
    params: RobotParams,
    branch: Branch | Sequence[Branch] = "out",
) -> Array:
    """Actuator torques (N.m), shape (..., 3), that make the model follow a platform trajectory.

    For Eq. 37 over 0-4 s this is Fig. 7(d) of the paper.
    """
    ref = joint_reference(trajectory, t, params.geometry, branch)
    return inverse_dynamics(ref.q, ref.qdot, ref.qddot, params)


def kinetic_energy(q: ArrayLike, qdot: ArrayLike, params: RobotParams) -> Array:
    """Kinetic energy of the model, 1/2 qdot^T M qdot (J)."""
    qdot = np.asarray(qdot, dtype=float)
    return 0.5 * np.einsum("...i,...ij,...j->...", qdot, mass_matrix(q, params), qdot)


def potential_energy(q: ArrayLike, params: RobotParams) -> Array:
    """Gravitational potential of the model relative to the base plane z = 0 (J).

    V = sum_i (m_a/2 + m_b) g a sin q1i + (m_p + 3 m_b) g p_z.
    """
    q = np.asarray(q, dtype=float)
    m, a = params.masses, params.geometry.a
    p = kinematics.forward_kinematics(q, params.geometry)
    links = (0.5 * m.m_a + m.m_b) * m.g * a * np.sum(np.sin(q), axis=-1)
    return links + m.platform_mass * m.g * p[..., 2]
