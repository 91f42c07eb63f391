"""The run loop: determinism, sensor faults, injected faults, and clean stops on divergence."""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np
import pytest

from delta_sim.control.computed_torque import ComputedTorque, ControlOutput, Gains
from delta_sim.model import dynamics, trajectory
from delta_sim.model.params import PAPER_PARAMS
from delta_sim.plant.actuation import Actuation
from delta_sim.plant.disturbance import Disturbance, Profile, total_disturbance
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.config import ActuatorLoss, PayloadChange, RunConfig, SensorNoise

# Every test runs with the compiled kernels and on the pure numpy path (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("kernel_path")

HOLD = trajectory.Hold(point=(0.0, 0.02, -0.3))
SIGNALS = ("t", "q", "qdot", "qddot", "q_d", "tau", "tau_command", "gains", "p", "loop_closure")


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(PlantSpec())


def pd(params, kp: float = 100.0) -> ComputedTorque:
    return ComputedTorque(params, Gains(kp=kp, kd=2 * np.sqrt(kp)), False, 10.0)


def test_same_seed_same_numbers_other_seed_other_noise(plant, params) -> None:
    noise = SensorNoise(q_std=1e-3, qdot_std=1e-2)
    runs = [
        simulate(plant, pd(params), trajectory.paper_eq37(), RunConfig(0.5, noise=noise, seed=s))
        for s in (7, 7, 8)
    ]
    for name in SIGNALS:
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
    assert not np.array_equal(runs[0].q, runs[2].q)


class Sensed:
    """A user controller (the Controller protocol) that records what it is given: the measured
    q (rad) and qdot (rad/s), as signals; PD plus the model's gravity keeps the robot still."""

    kind = "sensed"

    def reset(self) -> None:
        pass

    def __call__(self, q, qdot, ref, dt: float) -> ControlOutput:
        tau = 50.0 * (ref.q - q) + 5.0 * (ref.qdot - qdot) + dynamics.gravity(q, PAPER_PARAMS)
        return ControlOutput(tau=tau, signals={"q_measured": q, "qdot_measured": qdot})


@pytest.mark.parametrize(
    "noise",
    [
        SensorNoise(q_std=2e-3),
        SensorNoise(qdot_std=3e-2),
        SensorNoise(q_std=1e-3, qdot_std=4e-2, q_bias=(0.002, -0.001, 0.0),
                    qdot_bias=(0.0, 0.01, -0.02)),
    ],
    ids=["q_only", "qdot_only", "both_with_biases"],
)  # fmt: skip
def test_each_sensor_channel_carries_its_own_noise_std_and_bias(plant, noise) -> None:
    """Measured minus true (the recorded q, qdot are the true ones), per channel: mean the bias
    and standard deviation the std set for THAT channel, independent of the other channel's;
    a channel whose std and bias are zero is measured exactly."""
    steps = 2000
    result = simulate(plant, Sensed(), HOLD, RunConfig(steps * 1e-3, noise=noise, seed=3))
    assert result.complete
    n = len(result.t)  # the instants 0, T, ..., duration
    channels = {
        "q": (result.signals["q_measured"] - result.q, noise.q_std, noise.q_bias),
        "qdot": (result.signals["qdot_measured"] - result.qdot, noise.qdot_std, noise.qdot_bias),
    }
    for name, (error, std, bias) in channels.items():
        assert error.shape == (n, 3)
        if std == 0.0 and not any(bias):
            assert np.all(error == 0.0), name
            continue
        # n = 2000 normal samples per joint: the sample mean is within 4 std / sqrt(n) of the
        # bias and the sample std within 10 % of std (its relative error is 1 / sqrt(2 n) ~ 1.6 %).
        np.testing.assert_allclose(error.mean(axis=0), bias, atol=4 * std / np.sqrt(n) + 1e-15)
        np.testing.assert_allclose(error.std(axis=0, ddof=1), std, rtol=0.1)
    if noise.q_std and noise.qdot_std:
        # Independent draws: the q and qdot noises of a joint are uncorrelated.
        q_error, qdot_error = channels["q"][0], channels["qdot"][0]
        for j in range(3):
            assert abs(np.corrcoef(q_error[:, j], qdot_error[:, j])[0, 1]) < 4 / np.sqrt(n)


def test_sensor_bias_shifts_the_true_position_by_minus_the_bias(plant, params) -> None:
    bias = (0.01, -0.005, 0.0)
    config = RunConfig(1.5, noise=SensorNoise(q_bias=bias))
    result = simulate(plant, pd(params), HOLD, config)
    # At rest, K_P M(q_m) (q_d - q_m) = G(q) - G(q_m) with q_m = q + bias: the controller's
    # model is evaluated where it believes the robot is.
    q = result.q[-1]
    q_m = q + np.array(bias)
    g_true, g_believed = dynamics.gravity(q, params), dynamics.gravity(q_m, params)
    e_meas = np.linalg.solve(dynamics.mass_matrix(q_m, params), g_true - g_believed) / 100.0
    np.testing.assert_allclose(result.q_d[-1] - q, np.array(bias) + e_meas, atol=2e-5)
    assert np.max(np.abs(result.q_d[-1] - q)) > 1e-3


def test_payload_change_gives_the_offset_its_weight_predicts(plant, params) -> None:
    """An unknown 0.2 kg from t = 0.3 s: PD settles where K_P e = M^-1 (G_loaded - G)."""
    config = RunConfig(2.5, payload_changes=(PayloadChange(time=0.3, extra_kg=0.2),))
    result = simulate(plant, pd(params), HOLD, config)
    assert np.max(np.abs(result.q_d[:300] - result.q[:300])) < 1e-6
    q = result.q[-1]
    extra = dynamics.gravity(q, params.with_payload(0.2)) - dynamics.gravity(q, params)
    predicted = np.linalg.solve(dynamics.mass_matrix(q, params), extra) / 100.0
    np.testing.assert_allclose(result.q_d[-1] - result.q[-1], predicted, rtol=5e-3)
    # The plant is rebuilt with its own mass on the next reset.
    plant.reset(HOLD.point)
    np.testing.assert_allclose(plant.effective_dynamics().G, dynamics.gravity(plant.q, params))


def test_lost_actuator_gets_zero_torque_and_the_run_stops_cleanly(plant, params) -> None:
    config = RunConfig(3.0, actuator_losses=(ActuatorLoss(time=0.2, joint=2),))
    result = simulate(plant, pd(params), HOLD, config)
    after = result.t >= 0.2
    assert np.all(result.tau[after, 1] == 0.0) and np.all(result.tau[~after, 1] != 0.0)
    assert np.any(result.tau_command[after, 1] != 0.0)
    # Without joint 2 the platform falls until the joint error limit stops the run.
    assert not result.complete
    assert "stopped at t = " in result.message and "joint error" in result.message
    assert result.message.startswith("pd:")
    assert len(result.t) == result.n < 3001 and np.all(np.isfinite(result.q))


@pytest.mark.parametrize("field", ["qpos", "qvel"])
def test_non_finite_state_stops_the_run_with_its_time(plant, params, monkeypatch, field) -> None:
    """A NaN in either the positions or the velocities after a step stops the run at that step
    with the "not finite" verdict (not a step later, with MuJoCo's warning for it)."""
    step = mujoco.batch.Batch.step

    def poisoned(self, ids=None, nstep=1, stage=0):
        step(self, ids, nstep, stage)
        if self.bind("time")[0] > 0.1:
            self.bind(field)[0, 0] = np.nan

    monkeypatch.setattr(mujoco.batch.Batch, "step", poisoned)
    result = simulate(plant, pd(params), HOLD, RunConfig(1.0))
    assert result.status == "diverged" and "not finite" in result.message
    assert 0.098 <= result.t[-1] <= 0.101
    assert "t = 0.10" in result.message


def test_mujoco_warning_stops_the_run(plant, params) -> None:
    # 1e12 N.m on joint 1 from t = 0.1 s: MuJoCo flags the acceleration (and resets its data).
    kick = Disturbance("joint_torque", (1e12, 0.0, 0.0), Profile(start=0.1))
    result = simulate(plant, pd(params), HOLD, RunConfig(1.0, disturbances=(kick,)))
    assert result.status == "diverged" and "mjWARN_BADQACC" in result.message
    assert result.n == 101 and "t = 0.101 s" in result.message


def test_control_period_must_be_whole_timesteps(plant, params) -> None:
    with pytest.raises(ValueError, match="must divide the physics rate"):
        simulate(plant, pd(params), HOLD, RunConfig(0.1, control_period=0.0015))


def test_slower_control_rate_holds_the_torque(plant, params) -> None:
    result = simulate(
        plant, pd(params), trajectory.paper_eq37(), RunConfig(1.0, control_period=0.005)
    )
    assert len(result.t) == 201 and result.complete
    assert np.max(np.abs(result.q_d - result.q)) < 1e-3


def _aligned_run(plant: Plant, params, period: float):
    """PD holding still under a 50 Hz joint-torque sinusoid, controlled every `period` s."""
    shake = Disturbance("joint_torque", (0.5, -0.3, 0.4), Profile("sinusoid", 0.0, frequency=50.0))
    config = RunConfig(0.3, control_period=period, disturbances=(shake,))
    return simulate(plant, pd(params), HOLD, config), (shake,)


def test_disturbance_is_recorded_at_its_instant_at_250_hz(plant, params) -> None:
    result, shake = _aligned_run(plant, params, 0.004)
    expected = np.array([total_disturbance(shake, t) for t in result.t])
    # The profile at t_k, not at the last physics substep of the period (t_k + 3 ms).
    np.testing.assert_allclose(result.disturbance, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("period", [0.002, 0.004])
def test_each_physics_substep_gets_the_disturbance_of_its_own_instant(params, period) -> None:
    """Physics written out: the plant stepped by hand one physics step at a time, under the
    recorded torque held over each control period and the disturbance evaluated at each
    substep's own instant, passes through the loop's recorded states (2 and 4 substeps per
    period; the 50 Hz sinusoid moves by up to 0.16 N.m within one substep)."""
    from delta_sim.sim.initial import initial_state

    result, shake = _aligned_run(Plant(PlantSpec()), params, period)
    hand = Plant(PlantSpec())
    config = RunConfig(0.3, control_period=period)
    p0, pdot0 = initial_state(config.initial, HOLD, params.geometry, config.branch)
    hand.reset(p0, pdot0, branch=config.branch)
    dt, n_sub = 0.001, round(period / 0.001)
    q = [hand.q.copy()]
    for k in range(len(result.t) - 1):
        for j in range(n_sub):
            d = total_disturbance(shake, result.t[k] + j * dt)
            hand.set_disturbance(d[:3], d[3:6], d[6:])
            hand.step(result.tau[k])
        q.append(hand.q.copy())
    np.testing.assert_allclose(np.array(q), result.q, rtol=0, atol=1e-11)
    assert np.abs(result.q - result.q[0]).max() > 1e-4  # the disturbance moves the robot


def test_qddot_is_the_acceleration_at_its_instant_at_250_hz(plant, params) -> None:
    """Physics consistency: the recorded qddot[k] is the plant's acceleration at (q[k], qdot[k])
    under tau[k] and the disturbance at t_k: the analytic forward dynamics (Eq. 26 solved for
    qddot, dynamics.dynamics_terms) predicts it to the ideal plant's model accuracy, while the
    acceleration 3 ms later (the 50 Hz disturbance has moved by ~0.8 of its amplitude) does not."""
    result, shake = _aligned_run(plant, params, 0.004)
    joint = np.array([total_disturbance(shake, t)[:3] for t in result.t])
    terms = dynamics.dynamics_terms(result.q, result.qdot, params)
    force = result.tau + joint - terms.H
    expected = np.linalg.solve(terms.M, force[..., None])[..., 0]
    scale = np.max(np.abs(expected))
    assert np.max(np.abs(result.qddot - expected)) < 0.02 * scale


def test_divergence_messages_state_a_measured_value_above_the_limit() -> None:
    import re

    from delta_sim.sim.control_step import _beyond

    for value, limit in ((1.0004, 1.0), (1.00000002, 1.0), (2.5, 1.0), (0.0010001, 1e-3)):
        text = _beyond(value, limit)
        assert float(text) > limit and re.fullmatch(r"[0-9.e+-]+", text), text
    assert _beyond(1.23456, 1.0) == "1.23"


def test_the_batched_loop_states_the_measured_joint_error_above_the_limit(plant, params) -> None:
    """Without joint 2 the platform falls; the message gives the error the loop measured (the
    last recorded sample's largest |q_d - q|), with enough digits to be above the limit."""
    import re

    from delta_sim.sim.config import DivergenceLimits

    limit = 0.05
    config = RunConfig(
        3.0,
        actuator_losses=(ActuatorLoss(time=0.2, joint=2),),
        limits=DivergenceLimits(joint_error=limit),
    )
    result = simulate(plant, pd(params), HOLD, config)
    found = re.search(r"joint error (\S+) rad exceeds (\S+) rad", result.message)
    assert found is not None, result.message
    measured = float(found.group(1))
    assert measured > limit and float(found.group(2)) == limit
    last = float(np.max(np.abs(result.q_d[-1] - result.q[-1])))
    assert last > limit
    assert measured == pytest.approx(last, rel=5e-3)  # at least 3 significant digits
    # Every earlier sample was within the limit, or the run would have stopped there.
    assert np.max(np.abs(result.q_d[:-1] - result.q[:-1])) <= limit


@pytest.mark.parametrize("drives", ["ideal", "noisy"])
def test_qddot_from_the_sensors_equals_a_forward_before_each_step(params, drives) -> None:
    """With RK4 the loop reads qddot from the acceleration sensors after the step instead of
    an mj_forward before it (Plant.acc_readout): every signal, qddot included, bit for bit
    the same, at 1 kHz, 500 Hz and 250 Hz control (2 and 4 substeps, with a disturbance
    changing within or none); with drives beyond the ideal, the torque they produce
    (recorded at the same instant) too."""
    spec = PlantSpec() if drives == "ideal" else PlantSpec(actuation=Actuation(torque_noise=0.05))
    shake = Disturbance("joint_torque", (0.5, -0.3, 0.4), Profile("sinusoid", frequency=50.0))
    for period, disturbances in ((0.001, (shake,)), (0.002, ()), (0.004, (shake,)), (0.004, ())):
        config = RunConfig(0.4, control_period=period, disturbances=disturbances, seed=5)
        with_sensors = Plant(spec)
        assert with_sensors.acc_readout is not None
        with_forward = Plant(spec)
        with_forward.acc_readout = None
        a = simulate(with_sensors, pd(params), trajectory.paper_eq37(), config)
        b = simulate(with_forward, pd(params), trajectory.paper_eq37(), config)
        for name in SIGNALS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert (a.tau_produced is None) == (drives == "ideal")
        if a.tau_produced is not None:
            assert b.tau_produced is not None and np.abs(a.tau_produced - a.tau).max() > 0.05
            np.testing.assert_array_equal(a.tau_produced, b.tau_produced)


def test_commands_are_kept_where_saturation_makes_them_differ_from_tau(params) -> None:
    """tau_command is stored only where it differs from tau; the applied torque must be the
    command clipped to the 10 N.m limit at every step, across several 256-step chunks, and
    some steps of each kind must be there (so both stores are exercised)."""
    shake = Disturbance("joint_torque", (9.0, -8.0, 9.5), Profile("sinusoid", frequency=3.0))
    config = RunConfig(1.2, disturbances=(shake,))
    result = simulate(Plant(PlantSpec()), pd(params, kp=400.0), HOLD, config)
    np.testing.assert_array_equal(result.tau, np.clip(result.tau_command, -10.0, 10.0))
    saturated = np.any(np.abs(result.tau_command) > 10.0, axis=1)
    chunks = np.unique(np.flatnonzero(saturated) // 256)
    assert len(chunks) >= 3 and 0 < saturated.sum() < len(saturated) // 2
    # Never saturated: the command is tau's values, shared read-only.
    calm = simulate(Plant(PlantSpec()), pd(params), HOLD, RunConfig(0.6))
    np.testing.assert_array_equal(calm.tau_command, calm.tau)
    assert not calm.tau_command.flags.writeable


def test_simulate_reports_progress_and_leaves_the_run_s_final_state_in_the_plant(params) -> None:
    """simulate's two promises beside the result: progress every 100 control steps and at the
    end, and plant.data holding the state one physics step after the last recorded sample
    (q there is the last sample advanced by T qdot, to second order in T)."""
    plant = Plant(PlantSpec())
    seen: list[int] = []
    run = simulate(
        plant, pd(params), trajectory.paper_eq37(), RunConfig(0.35), progress=seen.append
    )
    assert seen == [100, 200, 300, 351] and len(run.t) == 351
    period = 0.001
    assert plant.time == pytest.approx(run.t[-1] + period, abs=1e-12)
    np.testing.assert_allclose(plant.q, run.q[-1] + period * run.qdot[-1], rtol=0, atol=1e-5)
    assert np.abs(plant.q - run.q[0]).max() > 0.01  # not the assembled start


def test_two_disturbances_on_one_target_act_as_their_sum(plant, params) -> None:
    """Two joint torques from the same instant are one of their summed magnitude, bit for bit
    (binary fractions: the sum is exact)."""
    start = Profile(start=0.1)
    both = (
        Disturbance("joint_torque", (0.5, 0.0, -0.25), start),
        Disturbance("joint_torque", (0.25, 0.5, 0.0), start),
    )
    one = (Disturbance("joint_torque", (0.75, 0.5, -0.25), start),)
    a = simulate(plant, pd(params), HOLD, RunConfig(0.3, disturbances=both))
    b = simulate(plant, pd(params), HOLD, RunConfig(0.3, disturbances=one))
    for name in ("q", "qdot", "tau", "disturbance"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.q[-1] - a.q[0]).max() > 1e-4  # the disturbance moved the robot


@pytest.mark.parametrize("fault", ["payload", "loss"])
def test_a_fault_acts_from_its_instant_and_not_before(plant, params, fault) -> None:
    """Two payload changes (or actuator losses) at 0.2 s and 0.25 s: the run is the fault-free
    one up to the state at t = 0.2 s (taken before the step the fault acts on), the one with
    the first fault only up to 0.25 s, and each fault changes the step after its instant."""
    if fault == "payload":
        first, second = PayloadChange(0.2, 0.3), PayloadChange(0.25, 0.2)
        key = "payload_changes"
    else:
        first, second = ActuatorLoss(0.2, 2), ActuatorLoss(0.25, 3)
        key = "actuator_losses"
    runs = [
        simulate(plant, pd(params), HOLD, RunConfig(0.3, **{key: faults}))  # type: ignore[arg-type]
        for faults in ((), (first,), (first, second))
    ]
    for k, (before, after) in ((200, runs[:2]), (250, runs[1:])):
        np.testing.assert_array_equal(after.q[: k + 1], before.q[: k + 1])
        assert not np.array_equal(after.q[k + 1], before.q[k + 1])
    if fault == "loss":
        both = runs[2]
        assert both.tau[199, 1] != 0.0 and np.all(both.tau[200:, 1] == 0.0)
        assert both.tau[249, 2] != 0.0 and np.all(both.tau[250:, 2] == 0.0)


def test_a_zero_disturbance_changes_nothing_drive_torque_noise_included(params) -> None:
    """A disturbance of magnitude 0 on a plant whose drives add torque noise: the run is the
    one without it, bit for bit (the disturbance's write keeps the noise of the period)."""
    noisy = Plant(PlantSpec(actuation=Actuation(torque_noise=0.05)))
    zero = (Disturbance("joint_torque", (0.0, 0.0, 0.0), Profile(start=0.0)),)
    a = simulate(noisy, pd(params), HOLD, RunConfig(0.2, seed=3))
    b = simulate(noisy, pd(params), HOLD, RunConfig(0.2, seed=3, disturbances=zero))
    for name in ("q", "qdot", "tau"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    quiet = simulate(Plant(PlantSpec()), pd(params), HOLD, RunConfig(0.2, seed=3))
    assert np.abs(a.q - quiet.q).max() > 1e-7  # the noise is there to be kept


def test_a_payload_change_that_leaves_the_platform_without_mass_stops_nothing_part_way(
    params,
) -> None:
    """From Python (no scenario check): the loop refuses the job before any group runs,
    naming the run and the change, rather than raising at the change's instant."""
    import dataclasses

    from delta_sim.sim.closed_loop import simulate_batch
    from delta_sim.sim.config import RunJob

    light = dataclasses.replace(params, masses=dataclasses.replace(params.masses, m_p=0.2))
    plant = Plant(PlantSpec(params=light))
    assert plant.platform_mass == 0.2
    faults = (PayloadChange(0.1, -0.1), PayloadChange(0.2, -0.25))
    with pytest.raises(ValueError) as info:
        simulate(plant, pd(params), HOLD, RunConfig(0.3, payload_changes=faults), "light")
    assert str(info.value) == (
        "light: payload change 1: extra_kg = -0.25 kg would leave the plant's 0.2 kg platform "
        "at -0.05 kg; it must stay above 0 kg"
    )
    assert plant.time == 0.0  # not a step was taken
    fine = RunJob(PlantSpec(), pd(params), HOLD, RunConfig(0.3), "fine")
    bad = RunJob(PlantSpec(params=light), pd(params), HOLD,
                 RunConfig(0.3, payload_changes=faults), "bad")  # fmt: skip
    with pytest.raises(ValueError, match=r"^bad: payload change 1: "):
        simulate_batch([fine, bad])
