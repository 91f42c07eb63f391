"""The virtual-work model: structure of M, gravity from the potential, and the power balance."""

from __future__ import annotations

import numpy as np
from scipy.integrate import simpson

from delta_sim import dynamics, kinematics, trajectory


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


def test_gravity_term_dynamics_terms_agree(workspace, params) -> None:
    q = kinematics.actuated_angles(workspace[:50], params.geometry)
    terms = dynamics.dynamics_terms(q, np.zeros_like(q), params)
    np.testing.assert_allclose(terms.G, dynamics.gravity(q, params), rtol=1e-13)
    np.testing.assert_allclose(terms.H, terms.G, rtol=1e-13)
    np.testing.assert_allclose(terms.M, dynamics.mass_matrix(q, params), rtol=1e-13)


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


def test_inverse_dynamics_is_m_qddot_plus_h(workspace, params) -> None:
    rng = np.random.default_rng(5)
    q = kinematics.actuated_angles(workspace[:20], params.geometry)
    qdot, qddot = rng.normal(size=q.shape), rng.normal(size=q.shape)
    terms = dynamics.dynamics_terms(q, qdot, params)
    expected = (
        np.einsum("nij,nj->ni", terms.M, qddot) + np.einsum("nij,nj->ni", terms.C, qdot) + terms.G
    )
    np.testing.assert_allclose(
        dynamics.inverse_dynamics(q, qdot, qddot, params), expected, rtol=1e-12
    )


def test_fig7d_torques_in_one_call_equal_eq24_written_out(params) -> None:
    """Fig. 7(d) in one call, against Eq. 24 evaluated with the Cartesian acceleration directly."""
    g, m = params.geometry, params.masses
    traj = trajectory.paper_eq37()
    t = np.linspace(0.0, 4.0, 401)
    tau = dynamics.trajectory_torques(traj, t, params)
    motion = traj(t)
    ref = trajectory.joint_reference(traj, t, g)
    for k in range(len(t)):
        q, p, pddot = ref.q[k], motion.p[k], motion.pddot[k]
        j_inv_t = np.linalg.inv(kinematics.jacobian(q, p, g)).T
        m_a = (0.5 * m.m_a + m.m_b) * m.g * g.a * -np.cos(q)  # Eq. 16 with this q1 direction
        f_gp = np.array([0.0, 0.0, -(m.m_p + 3 * m.m_b) * m.g])  # Eq. 17
        i_a = (m.m_a * g.a**2 / 3 + m.m_b * g.a**2) * ref.qddot[k]  # Eq. 18
        f_p = (m.m_p + 3 * m.m_b) * pddot  # Eq. 19
        expected = i_a + j_inv_t @ f_p - m_a - j_inv_t @ f_gp  # Eq. 24
        np.testing.assert_allclose(tau[k], expected, rtol=1e-10, atol=1e-12)
