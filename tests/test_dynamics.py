"""The virtual-work model: structure of M, gravity from the potential, and the power balance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import simpson

from delta_sim.model import dynamics, kinematics, trajectory


def test_mass_matrix_symmetric_positive_definite(workspace, params) -> None:
    for branch in ("out", "in"):
        q = kinematics.actuated_angles(workspace, params.geometry, branch)
        mass = dynamics.mass_matrix(q, params)
        np.testing.assert_allclose(mass, np.swapaxes(mass, -1, -2), rtol=1e-12, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(mass) > 0)


def test_mass_matrix_is_the_kinetic_energy_of_the_lumped_masses(workspace, params) -> None:
    """Eqs. 18-19 written out: uniform upper links plus m_b at B_i, 3 m_b on the platform."""
    g, m = params.geometry, params.masses
    rng = np.random.default_rng(11)
    q = kinematics.actuated_angles(workspace[:100], g)
    for qi, pi in zip(q, workspace[:100], strict=True):
        qdot = rng.normal(size=3)
        pdot = kinematics.platform_velocity(qi, pi, qdot, g)
        energy = 0.5 * (m.m_a * g.a**2 / 3 + m.m_b * g.a**2) * np.sum(qdot**2)
        energy += 0.5 * (m.m_p + 3 * m.m_b) * np.sum(pdot**2)
        np.testing.assert_allclose(dynamics.kinetic_energy(qi, qdot, params), energy, rtol=1e-12)


def test_gravity_is_the_gradient_of_the_potential(workspace, params) -> None:
    step = 1e-6
    q = kinematics.actuated_angles(workspace[:200], params.geometry)
    grav = dynamics.gravity(q, params)
    fd = np.stack(
        [
            (
                dynamics.potential_energy(q + step * e, params)
                - dynamics.potential_energy(q - step * e, params)
            )
            / (2 * step)
            for e in np.eye(3)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(grav, fd, rtol=1e-7, atol=1e-9)


# --- the lumped-mass robot written out from positions, independent of delta_sim.model.dynamics ----


def _d(f, x: np.ndarray, direction: np.ndarray, h: float) -> np.ndarray:
    """Fourth-order central difference of f at x along direction, step h."""
    return (
        f(x - 2 * h * direction) - 8 * f(x - h * direction) + 8 * f(x + h * direction)
        - f(x + 2 * h * direction)
    ) / (12 * h)  # fmt: skip


def _kinetic(q: np.ndarray, qdot: np.ndarray, params) -> float:
    """T (J) of the paper's lumped masses: each uniform upper link (m_a) turning about A_i,
    m_b at each elbow B_i (half of each of its two rods), and the platform m_p with 3 m_b (the
    rods' other halves at the C_i, which translate with it). Velocities of B_i and of the
    platform are fourth-order central differences of their positions along qdot."""
    g, m = params.geometry, params.masses
    elbows = _d(lambda x: kinematics.elbow_points(x, g), q, qdot, 1e-4)
    platform = _d(lambda x: kinematics.forward_kinematics(x, g), q, qdot, 1e-4)
    links = 0.5 * (m.m_a * g.a**2 / 3) * np.sum(qdot**2)
    return float(
        links + 0.5 * m.m_b * np.sum(elbows**2) + 0.5 * (m.m_p + 3 * m.m_b) * np.sum(platform**2)
    )


def _potential(q: np.ndarray, params) -> float:
    """V (J) of the same masses from their heights: link centres (A_i + B_i) / 2, elbows B_i,
    platform point p (the C_i are at the platform's height)."""
    g, m = params.geometry, params.masses
    base, elbows = kinematics.base_points(g), kinematics.elbow_points(q, g)
    p = kinematics.forward_kinematics(q, g)
    heights = m.m_a * np.sum((base + elbows)[:, 2] / 2) + m.m_b * np.sum(elbows[:, 2])
    return float(m.g * (heights + (m.m_p + 3 * m.m_b) * p[2]))


def _lagrange_torque(q, qdot, qddot, params) -> np.ndarray:
    """tau = d/dt dT/dqdot - dT/dq + dV/dq by finite differences of _kinetic and _potential
    along the motion q(t) = q + qdot t + qddot t^2 / 2."""
    eye = np.eye(3)

    def momentum(t: float) -> np.ndarray:
        qt, qdt = q + qdot * t + 0.5 * qddot * t**2, qdot + qddot * t
        return np.array([_d(lambda v: _kinetic(qt, v, params), qdt, e, 1e-2) for e in eye])

    ddt = (momentum(-2e-3) - 8 * momentum(-1e-3) + 8 * momentum(1e-3) - momentum(2e-3)) / 12e-3
    dtdq = np.array([_d(lambda x: _kinetic(x, qdot, params), q, e, 1e-4) for e in eye])
    dvdq = np.array([_d(lambda x: _potential(x, params), q, e, 1e-4) for e in eye])
    return ddt - dtdq + dvdq


def test_dynamics_terms_are_the_written_out_lagrangian_at_rest(workspace, params) -> None:
    # M is the Hessian of T in qdot, G the gradient of V: both from positions, not the model
    # (finite-difference error measured at most 1.1e-10 relative for M, 8e-12 for G).
    q = kinematics.actuated_angles(workspace[:25], params.geometry)
    eye = np.eye(3)
    for qi in q:
        terms = dynamics.dynamics_terms(qi, np.zeros(3), params)
        grad_v = np.array([_d(lambda x: _potential(x, params), qi, e, 1e-4) for e in eye])
        np.testing.assert_allclose(terms.G, grad_v, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(terms.H, grad_v, rtol=1e-8, atol=1e-10)
        hessian = np.array(
            [[_kinetic(qi, e + f, params) - _kinetic(qi, e - f, params) for f in eye] for e in eye]
        )  # T(e + f) - T(e - f) = 2 e^T M f for a quadratic T
        np.testing.assert_allclose(terms.M, hessian / 2, rtol=1e-8, atol=1e-12)


def test_coriolis_matrix_times_qdot_is_the_written_out_lagrangians_velocity_terms(
    workspace, params
) -> None:
    """C(q, qdot) qdot = d/dt dT/dqdot - dT/dq at qddot = 0, from positions (_lagrange_torque
    minus the gradient of V): the C that DynamicsTerms carries, not only H = C qdot + G.
    Tolerance as in test_inverse_dynamics_is_the_written_out_lagrangian (differences' error
    at most 3.2e-7 N.m)."""
    rng = np.random.default_rng(8)
    eye = np.eye(3)
    for qi in kinematics.actuated_angles(workspace[:10], params.geometry):
        qdot = rng.normal(size=3)
        terms = dynamics.dynamics_terms(qi, qdot, params)
        grad_v = np.array([_d(lambda x: _potential(x, params), qi, e, 1e-4) for e in eye])
        velocity_terms = _lagrange_torque(qi, qdot, np.zeros(3), params) - grad_v
        assert np.abs(velocity_terms).max() > 1e-3  # the state moves: C qdot is not 0
        np.testing.assert_allclose(terms.C @ qdot, velocity_terms, rtol=1e-6, atol=1e-6)


def test_potential_energy_of_one_state_is_the_masses_heights(workspace, params) -> None:
    """V of a single state (shape (3,)) against the heights of the link centres, elbows and
    platform (_potential), to rounding."""
    for qi in kinematics.actuated_angles(workspace[:20], params.geometry):
        energy = dynamics.potential_energy(qi, params)
        assert np.shape(energy) == ()
        assert float(energy) == pytest.approx(_potential(qi, params), rel=1e-12, abs=1e-15)


def test_power_balance_along_eq37(params) -> None:
    """int tau . qdot dt = Delta(T + V) along Eq. 37: fails for a wrong sign in C or G."""
    t = np.linspace(0.0, 4.0, 16001)
    ref = trajectory.joint_reference(trajectory.paper_eq37(), t, params.geometry)
    tau = dynamics.inverse_dynamics(ref.q, ref.qdot, ref.qddot, params)
    power = np.sum(tau * ref.qdot, axis=-1)
    energy = dynamics.kinetic_energy(ref.q, ref.qdot, params) + dynamics.potential_energy(
        ref.q, params
    )
    for k in range(1000, 16001, 1000):
        work = simpson(power[: k + 1], x=t[: k + 1])
        assert abs(work - (energy[k] - energy[0])) < 1e-6
    # The balance is not trivially satisfied: the energy really changes by joules.
    assert np.ptp(energy) > 0.1


def test_inverse_dynamics_is_the_written_out_lagrangian(workspace, params) -> None:
    # Fails for a wrong sign or factor in M, C or G: the torque of the Euler-Lagrange equations
    # of T and V written out from the masses' positions, by finite differences. Their error,
    # measured on these states, is at most 3.2e-7 N.m (5e-8 of the largest torque): fourth-order
    # time differences of the momentum with a 1 ms step, noise of the nested differences below.
    rng = np.random.default_rng(5)
    q = kinematics.actuated_angles(workspace[:20], params.geometry)
    for qi in q:
        qdot, qddot = rng.normal(size=3), rng.normal(size=3)
        expected = _lagrange_torque(qi, qdot, qddot, params)
        got = dynamics.inverse_dynamics(qi, qdot, qddot, params)
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("branch", [None, "in"])
def test_fig7d_torques_in_one_call_equal_eq24_written_out(params, branch) -> None:
    """Fig. 7(d) in one call, against Eq. 24 evaluated with the Cartesian acceleration directly;
    on the default ("out") branch and on the inward one (3 N.m apart along Eq. 37)."""
    g, m = params.geometry, params.masses
    traj = trajectory.paper_eq37()
    t = np.linspace(0.0, 4.0, 401)
    if branch is None:
        tau = dynamics.trajectory_torques(traj, t, params)
        ref = trajectory.joint_reference(traj, t, g, "out")
    else:
        tau = dynamics.trajectory_torques(traj, t, params, branch)
        ref = trajectory.joint_reference(traj, t, g, branch)
    motion = traj(t)
    for k in range(len(t)):
        q, p, pddot = ref.q[k], motion.p[k], motion.pddot[k]
        j_inv_t = np.linalg.inv(kinematics.jacobian(q, p, g)).T
        m_a = (0.5 * m.m_a + m.m_b) * m.g * g.a * -np.cos(q)  # Eq. 16 with this q1 direction
        f_gp = np.array([0.0, 0.0, -(m.m_p + 3 * m.m_b) * m.g])  # Eq. 17
        i_a = (m.m_a * g.a**2 / 3 + m.m_b * g.a**2) * ref.qddot[k]  # Eq. 18
        f_p = (m.m_p + 3 * m.m_b) * pddot  # Eq. 19
        expected = i_a + j_inv_t @ f_p - m_a - j_inv_t @ f_gp  # Eq. 24
        np.testing.assert_allclose(tau[k], expected, rtol=1e-10, atol=1e-12)
