"""The drives (plant.actuation) against closed forms: MuJoCo's DC motor as delta_sim generates
it (locked-rotor current rise, back-EMF free speed, cogging), the command delay as an exact
shift, torque noise, and the scenario sections' presets and bad input."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from delta_sim.control.computed_torque import ComputedTorque, Gains
from delta_sim.experiment.scenario import ScenarioError, parse_scenario
from delta_sim.model import trajectory
from delta_sim.model.params import PAPER_PARAMS
from delta_sim.plant.actuation import Actuation, Cogging, DCMotor, Friction, actuator_xml
from delta_sim.plant.disturbance import Disturbance, Profile
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.config import RunConfig

pytestmark = pytest.mark.usefixtures("kernel_path")

DT = 1e-4
MOTOR = DCMotor(
    gear_ratio=10.0, motor_constant=0.25, resistance=2.0, electrical_time_constant=2e-3,
    voltage_limit=48.0, current_limit=100.0, rotor_inertia=0.0, drive="voltage",
)  # fmt: skip


def rig(motor: DCMotor, mass: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """One hinge (no gravity) driven by the actuator delta_sim generates for motor; a huge
    mass locks it, a tiny one leaves it free. Sensor 0: the joint torque the motor makes."""
    act = actuator_xml("m", "j", Actuation(motor=motor), 1e3, DT)
    xml = f"""<mujoco><option timestep="{DT}" gravity="0 0 0"/>
      <worldbody><body><joint name="j" type="hinge" axis="0 0 1"/>
        <geom type="sphere" size="0.01" pos="0.1 0 0" mass="{mass}"/></body></worldbody>
      <actuator>{act}</actuator><sensor><jointactuatorfrc joint="j"/></sensor></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def test_locked_rotor_torque_rises_with_l_over_r_to_k_v_over_r() -> None:
    model, data = rig(MOTOR, 1e12)
    volts = 10.0
    data.ctrl[0] = volts
    torque = []
    for _ in range(400):
        mujoco.mj_step(model, data)
        torque.append(data.sensordata[0])
    torque = np.array(torque)
    final = MOTOR.gear_ratio * MOTOR.motor_constant * volts / MOTOR.resistance  # joint, N.m
    assert abs(torque[-1] - final) < 1e-6 * final
    # i(t) = V/R (1 - exp(-t R/L)): the 63.2 % point one time constant after the step.
    tau = MOTOR.electrical_time_constant
    crossing = np.argmax(torque >= (1 - math.exp(-1)) * final) * DT
    assert abs(crossing - tau) <= 1.5 * DT


def test_back_emf_limits_the_free_speed_to_v_over_k() -> None:
    model, data = rig(MOTOR, 1e-3)
    data.ctrl[0] = 12.0
    mujoco.mj_step(model, data, 40000)
    speed = 12.0 / (MOTOR.motor_constant * MOTOR.gear_ratio)  # joint rad/s
    assert abs(data.qvel[0] - speed) < 1e-6 * speed


def test_cogging_has_the_stated_period_and_amplitude() -> None:
    motor = DCMotor(
        gear_ratio=5.0, electrical_time_constant=0.0, rotor_inertia=0.0, drive="voltage",
        cogging=Cogging(amplitude=0.02, periods=12, phase=0.4),
    )  # fmt: skip
    model, data = rig(motor, 1e12)
    angles = np.linspace(0.0, 2 * math.pi / 5, 97)  # one motor turn
    torque = []
    for q in angles:
        data.qpos[0], data.qvel[0] = q, 0.0
        mujoco.mj_forward(model, data)
        torque.append(data.sensordata[0])
    torque = np.array(torque)
    motor_angle = 5.0 * angles
    np.testing.assert_allclose(
        torque, 5.0 * 0.02 * np.sin(12 * motor_angle + 0.4), rtol=0, atol=1e-12
    )


def pd() -> ComputedTorque:
    return ComputedTorque(PAPER_PARAMS, Gains(kp=400.0, kd=40.0), False, 10.0)


SINE = trajectory.Sinusoid(centre=(0.0, 0.0, -0.29), amplitude=(0.03, 0.02, 0.01),
                           omega=(6.0, 9.0, 4.0))  # fmt: skip


class _Replay:
    """Applies the given torques, one per control step, whatever the state."""

    kind = "replay"

    def __init__(self, tau: np.ndarray) -> None:
        self.tau, self.k = tau, 0

    def reset(self) -> None:
        self.k = 0

    def __call__(self, q, qdot, ref, dt: float):
        out = self.tau[min(self.k, len(self.tau) - 1)]
        self.k += 1
        return out


@pytest.mark.parametrize("k", [1, 3])
def test_command_delay_of_k_steps_is_the_undelayed_plant_fed_commands_k_steps_late(k) -> None:
    """The closed loop with a k-period command delay (the loop's delay line) equals the
    undelayed plant driven open loop by the same commands shifted by k steps (the first one
    held before t = 0), bit for bit."""
    delayed = Plant(PlantSpec(actuation=Actuation(delay=k * 1e-3)))
    r = simulate(delayed, pd(), SINE, RunConfig(0.3))
    assert r.complete and r.tau_produced is not None
    shifted = np.vstack([np.repeat(r.tau[:1], k, axis=0), r.tau[:-k]])
    np.testing.assert_array_equal(r.tau_produced, shifted)
    replay = simulate(Plant(PlantSpec()), _Replay(shifted), SINE, RunConfig(0.3))
    np.testing.assert_array_equal(replay.q, r.q)
    np.testing.assert_array_equal(replay.qdot, r.qdot)


@pytest.mark.parametrize("pushed", [True, False], ids=["disturbed", "undisturbed"])
@pytest.mark.parametrize("period", [0.001, 0.004])
def test_torque_noise_adds_to_a_joint_torque_disturbance_as_the_open_loop_replay_does(
    period, pushed
) -> None:
    """Drive torque noise, alone or on a run with a joint torque disturbance: the noise acts
    (on top of the disturbance) at every physics substep (1 and 4 per period), and the
    torque recorded as produced is the command plus that noise. The ideal plant driven open
    loop by the recorded produced torque under the same disturbance follows the same path
    (to rounding: the noise enters through the actuator there, qfrc_applied here)."""
    push = (Disturbance("joint_torque", (0.6, -0.4, 0.5), Profile(start=0.05)),)
    noisy = Plant(PlantSpec(actuation=Actuation(torque_noise=0.05)))
    config = RunConfig(0.3, control_period=period, disturbances=push if pushed else ())
    r = simulate(noisy, pd(), SINE, replace(config, seed=3))
    assert r.complete and r.tau_produced is not None
    assert np.abs(r.tau_produced - r.tau).max() > 0.05  # the noise is there
    replay = simulate(Plant(PlantSpec()), _Replay(r.tau_produced), SINE, config)
    np.testing.assert_allclose(replay.q, r.q, rtol=0, atol=1e-10)
    if pushed:
        undisturbed = replace(config, disturbances=())
        calm = simulate(Plant(PlantSpec()), _Replay(r.tau_produced), SINE, undisturbed)
        assert np.abs(calm.q - r.q).max() > 1e-4  # the disturbance is there


def test_ideal_actuation_is_todays_plant() -> None:
    """No actuation section: the generated MJCF is byte for byte the committed ideal model."""
    from delta_sim.plant.mjcf import MODEL_DIR, robot_xml

    text = (MODEL_DIR / "delta_3rrpar_ideal.xml").read_text()
    assert robot_xml(PlantSpec(actuation=Actuation())) == text


def test_torque_noise_has_its_std_and_is_seeded() -> None:
    plant = Plant(PlantSpec(actuation=Actuation(torque_noise=0.05)))
    hold = trajectory.Hold((0.0, 0.02, -0.3))
    runs = [simulate(plant, pd(), hold, RunConfig(2.0, seed=s)) for s in (5, 5, 6)]
    noise = runs[0].tau_produced - runs[0].tau
    assert abs(noise.std() - 0.05) < 0.05 * 0.05  # 6000 draws: 1.8 % standard error
    assert abs(noise.mean()) < 0.005
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    assert not np.array_equal(runs[0].q, runs[2].q)


def test_dcmotor_with_documented_defaults_runs_from_a_scenario() -> None:
    s = parse_scenario(_scenario(actuation={"motor": {"model": "dcmotor"}}))
    spec = s.plant_spec()
    assert spec.actuation.motor == DCMotor()
    r = simulate(Plant(spec), s.controller(s.controllers[0]), s.reference(), s.run_config())
    assert r.complete and r.tau_produced is not None


def test_presets_fill_fields_and_fields_beside_them_win() -> None:
    s = parse_scenario(_scenario(
        sensing={"preset": "industrial", "encoder_counts": 4096},
        actuation={"preset": "industrial", "friction": {"coulomb": 0.1}},
    ))  # fmt: skip
    assert s.sensing.encoder_counts == 4096
    assert s.sensing.velocity.estimator == "filtered"
    act = s.plant_spec().actuation
    assert act.delay == 0.001 and act.motor == DCMotor()
    assert act.friction == Friction(coulomb=0.1, viscous=0.05)


@pytest.mark.parametrize(
    ("section", "where", "words"),
    [
        ({"sensing": {"encoder_counts": -5}}, "sensing.encoder_counts", "must be >= 4, got -5"),
        ({"sensing": {"delay": 0.0015}}, "sensing", "not a whole number of control periods"),
        ({"sensing": {"velocity": {"estimator": "filtered", "cutoff_hz": 600}}}, "sensing",
         "Nyquist"),
        ({"sensing": {"velocity": {"estimator": "kalman"}}}, "sensing.velocity.estimator",
         "'exact', 'difference' or 'filtered'"),
        ({"actuation": {"delay": 0.0015}}, "actuation.delay", "not a whole number of control"),
        ({"actuation": {"motor": {"motor_constant": 0}}}, "actuation.motor.motor_constant",
         "must be > 0.0, got 0"),
        ({"actuation": {"motor": {"resistance": -1}}}, "actuation.motor.resistance",
         "must be > 0.0, got -1"),
        ({"actuation": {"motor": {"model": "ideal", "gear_ratio": 5}}}, "actuation.motor",
         "takes no motor constants"),
        ({"actuation": {"friction": {"static": 0.3, "coulomb": 0.2}}}, "actuation",
         "part of the DC motor model"),
        ({"actuation": {"motor": {}, "friction": {"static": 0.3, "coulomb": 0.2}}}, "actuation",
         "LuGre bristles"),
        ({"sensing": {"preset": "lab"}}, "sensing", "'ideal', 'industrial'"),
    ],
)  # fmt: skip
def test_bad_sensing_and_actuation_name_the_field_the_value_and_what_is_allowed(
    section, where, words
) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(_scenario(**section))
    text = str(caught.value)
    assert where in text and words in text, text


def _scenario(**sections):
    return {
        "name": "s", "duration": 0.2, "trajectory": {"kind": "eq37"},
        "controllers": [{"name": "pd", "kind": "pd", "gains": {"kp": 400.0, "kd": 40.0}}],
        **sections,
    }  # fmt: skip


def test_drive_runs_are_the_same_alone_and_in_a_batch() -> None:
    """DC motors (with their current and LuGre-free friction states), a command delay and
    torque noise in mujoco.batch, beside drives without noise: each run's numbers (the
    produced torque included) do not depend on its batch mates."""

    from delta_sim.sim.closed_loop import simulate_batch
    from delta_sim.sim.config import RunJob

    drives = Actuation(delay=2e-3, motor=DCMotor(), friction=Friction(coulomb=0.1, viscous=0.02),
                       torque_noise=0.05)  # fmt: skip
    spec = PlantSpec(actuation=drives)
    base = RunConfig(0.3, seed=3)
    jobs = [
        RunJob(spec, pd(), SINE, base, "a"),
        RunJob(spec, pd(), SINE, replace(base, seed=4), "b"),
        RunJob(PlantSpec(actuation=replace(drives, delay=1e-3)), pd(), SINE, base, "c"),
        RunJob(PlantSpec(actuation=replace(drives, torque_noise=0.0)), pd(), SINE, base, "quiet"),
        RunJob(PlantSpec(), pd(), SINE, base, "ideal"),
    ]
    together = simulate_batch(jobs)
    for job, r in zip(jobs, together, strict=True):
        (alone,) = simulate_batch([job])
        for name in ("q", "qdot", "tau"):
            np.testing.assert_array_equal(getattr(alone, name), getattr(r, name))
        if r.tau_produced is not None:
            np.testing.assert_array_equal(alone.tau_produced, r.tau_produced)
    assert not np.array_equal(together[0].q, together[1].q)  # other noise seed, other run
