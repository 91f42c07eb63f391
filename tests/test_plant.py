"""The MuJoCo plant held against the analytic model: physics-consistency tests.

The plant is an independent description of the robot (bodies, joints, loop-closure constraints);
the analytic model is the paper's. Where the paper's hypotheses hold (ideal fidelity) they must
agree; where they do not (realistic), the gap must be what the physics of uniform rods predicts.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from delta_sim.model import dynamics, kinematics, trajectory
from delta_sim.plant.plant import Plant, PlantSpec
from tests.conftest import sample_workspace


@pytest.fixture(scope="module")
def points(params) -> np.ndarray:
    return sample_workspace(params, 200, seed=99)


@pytest.fixture(scope="module")
def ideal() -> Plant:
    return Plant(PlantSpec(fidelity="ideal"))


@pytest.fixture(scope="module")
def realistic() -> Plant:
    return Plant(PlantSpec(fidelity="realistic"))


@pytest.mark.parametrize("fidelity", ["ideal", "realistic"])
def test_steps_one_second_of_random_torques_without_warning(params, fidelity) -> None:
    plant = Plant(PlantSpec(fidelity=fidelity))
    rng = np.random.default_rng(1)
    hold = dynamics.gravity(plant.q, params)
    for _ in range(1000):
        plant.step(hold + rng.uniform(-0.3, 0.3, size=3))
        assert np.all(np.isfinite(plant.data.qpos)) and np.all(np.isfinite(plant.data.qvel))
    assert plant.warnings() == {}
    assert plant.time == pytest.approx(1.0)


@pytest.mark.parametrize("branch", ["out", "in"])
def test_physics_consistency_assembly_fk_and_velocity_map(ideal, points, params, branch) -> None:
    g = params.geometry
    rng = np.random.default_rng(2)
    for p in points:
        pdot = rng.normal(scale=0.2, size=3)
        ideal.reset(p, pdot, branch=branch)
        assert ideal.loop_closure_error() < 1e-9
        assert np.max(np.abs(ideal.platform_position - p)) < 1e-9
        np.testing.assert_allclose(ideal.platform_velocity, pdot, atol=1e-9)
        np.testing.assert_allclose(ideal.platform_quaternion, [1, 0, 0, 0], atol=1e-12)
        q = ideal.q
        assert np.max(np.abs(kinematics.forward_kinematics(q, g) - ideal.platform_position)) < 1e-9
        # The plant's own velocity map: platform velocity per unit actuated rate.
        j_inv_plant = ideal.platform_velocity_map()
        jac = kinematics.jacobian(q, p, g)
        np.testing.assert_allclose(jac @ j_inv_plant, np.eye(3), atol=1e-8)


@pytest.mark.parametrize("branch", ["out", "in"])
def test_physics_consistency_ideal_inertia_and_gravity(ideal, points, params, branch) -> None:
    worst_m, worst_g = 0.0, 0.0
    for p in points:
        ideal.reset(p, branch=branch)
        eff = ideal.effective_dynamics()
        mass = dynamics.mass_matrix(ideal.q, params)
        grav = dynamics.gravity(ideal.q, params)
        worst_m = max(worst_m, np.max(np.abs(eff.M - mass)) / np.max(np.abs(mass)))
        worst_g = max(worst_g, np.max(np.abs(eff.G - grav)) / np.max(np.abs(grav)))
    # The issue asks for 0.5 % and 0.1 %; the ideal plant does far better (rod spin inertia
    # is 1e-7 of the transverse one), so hold it to that.
    assert worst_m < 1e-4 and worst_g < 1e-6


def uniform_rod_mass_matrix(q: np.ndarray, p: np.ndarray, params, payload: float = 0.0):
    """M of the same robot with uniform rods, written out from the kinetic energy.

    A uniform rod with end velocities vB, vC has T = m/6 (|vB|^2 + vB.vC + |vC|^2); both rods of
    limb i have vB = qdot_i w_i (w_i = u_i x a_i, |w_i| = a) and vC = pdot = J^-1 qdot.
    """
    g, m = params.geometry, params.masses
    a_vec = kinematics.elbow_points(q, g) - kinematics.base_points(g)
    w = np.cross(kinematics.joint_axes(g), a_vec)
    j_inv = np.linalg.inv(kinematics.jacobian(q, p, g))
    cross = w @ j_inv
    return (
        (m.m_a / 3 + 2 * m.m_b / 3) * g.a**2 * np.eye(3)
        + (m.m_p + payload + 2 * m.m_b) * j_inv.T @ j_inv
        + m.m_b / 3 * (cross + cross.T)
    )


def test_physics_consistency_realistic_inertia_gap_is_the_rod_inertia(realistic, points, params):
    gaps = []
    for p in points:
        realistic.reset(p)
        eff = realistic.effective_dynamics()
        predicted = uniform_rod_mass_matrix(realistic.q, p, params)
        np.testing.assert_allclose(eff.M, predicted, rtol=0, atol=5e-3 * np.max(np.abs(predicted)))
        np.testing.assert_allclose(eff.G, dynamics.gravity(realistic.q, params), rtol=1e-3)
        model_m = dynamics.mass_matrix(realistic.q, params)
        gaps.append(1 - np.trace(eff.M) / np.trace(model_m))
    # The paper's lumped rods over-estimate the inertia of uniform ones, by several per cent.
    assert np.min(gaps) > 0.03 and np.max(gaps) < 0.2


def test_physics_consistency_extras_add_what_they_should(points, params) -> None:
    spec = PlantSpec(fidelity="realistic", armature=2e-4, payload=0.2, damping=0.05)
    plant = Plant(spec)
    for p in points[:20]:
        plant.reset(p)
        eff = plant.effective_dynamics()
        predicted = uniform_rod_mass_matrix(plant.q, p, params, payload=0.2) + 2e-4 * np.eye(3)
        np.testing.assert_allclose(eff.M, predicted, atol=5e-3 * np.max(np.abs(predicted)))
        loaded = dynamics.gravity(plant.q, params.with_payload(0.2))
        np.testing.assert_allclose(eff.G, loaded, rtol=1e-3)


def test_physics_consistency_open_loop_replay_of_eq37(ideal, params) -> None:
    """Started on Eq. 37 and driven by the analytic inverse dynamics alone, the ideal plant
    stays on the path for 0.3 s (open loop: errors are not corrected)."""
    traj = trajectory.paper_eq37()
    start = traj(0.0)
    ideal.reset(start.p, start.pdot)
    dt = ideal.model.opt.timestep
    worst = 0.0
    for k in range(300):
        ref = trajectory.joint_reference(traj, (k + 0.5) * dt, params.geometry)
        ideal.step(dynamics.inverse_dynamics(ref.q, ref.qdot, ref.qddot, params))
        worst = max(worst, float(np.linalg.norm(ideal.platform_position - traj(ideal.time).p)))
    assert worst < 1e-3
    assert ideal.warnings() == {}


def test_physics_consistency_gravity_torque_holds_the_robot(ideal, params) -> None:
    p = np.array([0.02, -0.03, -0.3])
    ideal.reset(p)
    for _ in range(500):
        ideal.step(dynamics.gravity(ideal.q, params))
    assert np.linalg.norm(ideal.platform_position - p) < 1e-5


def test_disturbances_reach_the_plant(ideal, params) -> None:
    p = np.array([0.0, 0.0, -0.3])
    for kind in ("joint_torque", "platform_force"):
        ideal.reset(p)
        hold = dynamics.gravity(ideal.q, params)
        ideal.set_disturbance(
            **{kind: (0.0, 0.0, -0.5) if kind == "platform_force" else (0.5, 0, 0)}
        )
        for _ in range(100):
            ideal.step(hold)
        assert np.linalg.norm(ideal.platform_position - p) > 1e-4
    ideal.set_disturbance()


def test_torque_commands_are_clipped_to_the_actuator_range() -> None:
    plant = Plant(PlantSpec(torque_limit=2.0))
    applied = plant.step([5.0, -7.0, 1.0])
    np.testing.assert_allclose(applied, [2.0, -2.0, 1.0])
    np.testing.assert_allclose(plant.data.actuator_force, [2.0, -2.0, 1.0])


def test_loop_closure_stays_bounded_for_60_s(params) -> None:
    """60 s of a joint PD about home with a sinusoidal torque on top: the loops stay closed."""
    plant = Plant(PlantSpec(fidelity="realistic", damping=0.01))
    q_home, hold = plant.q, dynamics.gravity(plant.q, params)
    worst = 0.0
    for k in range(60_000):
        t = k * 1e-3
        tau = hold + 20.0 * (q_home - plant.q) - 1.0 * plant.qdot + 0.5 * np.sin(2 * np.pi * t)
        plant.step(tau)
        if k % 10 == 0:
            worst = max(worst, plant.loop_closure_error())
    assert worst < 1e-5
    assert plant.warnings() == {}


def test_physics_consistency_a_platform_torque_is_carried_by_the_parallelograms(params) -> None:
    """The two readings of the paper's 1 N.m: on the joints it moves the platform by
    centimetres in 0.2 s; on the translational platform the parallelograms carry it."""
    moved = {}
    for kind in ("joint_torque", "platform_torque"):
        plant = Plant(PlantSpec())
        p = np.array([0.0, 0.0, -0.29])
        plant.reset(p)
        plant.set_disturbance(**{kind: (1.0, 0.0, 0.0)})
        for _ in range(200):
            plant.step(dynamics.gravity(plant.q, params))
        moved[kind] = float(np.linalg.norm(plant.platform_position - p))
        if kind == "platform_torque":
            # Only the constraints' compliance lets it turn: a few microradians.
            np.testing.assert_allclose(plant.platform_quaternion, [1, 0, 0, 0], atol=1e-5)
    assert moved["joint_torque"] > 1e-2
    assert moved["platform_torque"] < 1e-5


def _sensor_qddot(plant: Plant) -> np.ndarray:
    assert plant.acc_readout is not None
    cols, divisors = plant.acc_readout
    return plant.data.sensordata[cols] / divisors


@pytest.mark.parametrize(
    ("fidelity", "phi", "exact"),
    [
        ("ideal", None, True),
        ("realistic", None, True),
        ("ideal", (0.0, 2 * np.pi / 3, 4 * np.pi / 3), False),  # a symmetric Delta's hinges
    ],
)
def test_physics_consistency_acceleration_sensors_give_qddot_at_the_step_start(
    params, fidelity, phi, exact
) -> None:
    """After an RK4 mj_step the q1n_acc sensors hold the actuated accelerations that an
    mj_forward at the pre-step state computes (qacc itself then holds the last Runge-Kutta
    stage's): bit for bit for the shipped geometry, whose hinge axes have a component of
    +-1 or 1 - 2^-52, to one rounding for hinges at 120 degrees."""
    if phi is not None:
        geometry = dataclasses.replace(params.geometry, phi=phi)
        spec = PlantSpec(fidelity=fidelity, params=dataclasses.replace(params, geometry=geometry))
    else:
        spec = PlantSpec(fidelity=fidelity)
    plant = Plant(spec)
    m, d = plant.model, plant.data
    scratch = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    hold = dynamics.gravity(plant.q, params)
    later_stage_differs = 0
    for _ in range(300):
        d.ctrl[:] = hold + rng.uniform(-1.0, 1.0, size=3)
        mujoco.mj_copyData(scratch, m, d)
        mujoco.mj_forward(m, scratch)
        expected = scratch.qacc[plant._dadr]
        mujoco.mj_step(m, d)
        got = _sensor_qddot(plant)
        if exact:
            np.testing.assert_array_equal(got, expected)
        else:
            np.testing.assert_allclose(got, expected, rtol=2.3e-16, atol=0)
        later_stage_differs += not np.array_equal(d.qacc[plant._dadr], expected)
    assert later_stage_differs == 300
