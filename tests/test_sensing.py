"""The joint sensors (plant.sensing, sim.measurement) against closed forms: encoder counts,
velocity by difference, the low-pass filter's frequency response, the measurement delay, and
ideal sensing leaving today's numbers alone. Every closed-loop test runs on both paths."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from delta_sim.control.computed_torque import ComputedTorque, ControlOutput, Gains
from delta_sim.model import dynamics, trajectory
from delta_sim.model.params import PAPER_PARAMS
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.plant.sensing import Sensing, SensorNoise, VelocityEstimate, lowpass
from delta_sim.sim.closed_loop import simulate, simulate_batch
from delta_sim.sim.config import RunConfig, RunJob
from delta_sim.sim.measurement import Measurement

pytestmark = pytest.mark.usefixtures("kernel_path")

T = 1e-3
# A sinusoid in Cartesian space: every joint moves, at up to ~1 rad/s.
SINE = trajectory.Sinusoid(
    centre=(0.0, 0.0, -0.29), amplitude=(0.03, 0.02, 0.01), omega=(6.0, 9.0, 4.0)
)


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(PlantSpec())


def pd(kp: float = 400.0) -> ComputedTorque:
    return ComputedTorque(PAPER_PARAMS, Gains(kp=kp, kd=2 * math.sqrt(kp)), False, 10.0)


class Told:
    """A user controller that records what it is told (q, qdot as signals): PD plus gravity."""

    kind = "told"

    def reset(self) -> None:
        pass

    def __call__(self, q, qdot, ref, dt: float) -> ControlOutput:
        tau = 200.0 * (ref.q - q) + 20.0 * (ref.qdot - qdot) + dynamics.gravity(q, PAPER_PARAMS)
        return ControlOutput(tau=tau, signals={"q": q, "qdot": qdot})


def run(plant: Plant, sensing: Sensing, controller=None, duration: float = 0.5, **config):
    cfg = RunConfig(duration, sensing=sensing, **config)
    return simulate(plant, controller or pd(), SINE, cfg)


def test_encoder_positions_are_whole_counts_within_half_a_count(plant) -> None:
    counts = 2**12
    r = run(plant, Sensing(encoder_counts=counts))
    assert r.complete and r.q_meas is not None
    step = 2 * math.pi / counts
    # Each reading is a whole number of counts times one count, bit for bit.
    np.testing.assert_array_equal(r.q_meas, np.round(r.q_meas / step) * step)
    assert np.abs(r.q_meas - r.q).max() <= step / 2 * (1 + 1e-12)
    assert np.abs(r.q_meas - r.q).max() > step / 4  # coarse enough to be seen


def test_difference_of_a_constant_speed_motion_is_the_speed_within_a_count_per_period() -> None:
    """The estimator alone on q = q0 + w t (a constant-speed joint) sampled at T: every
    difference of the quantized positions is w to within one count per period."""
    counts = 2**14
    step = 2 * math.pi / counts
    w = np.array([0.3, -0.8, 1.2])
    jobs = [RunJob(PlantSpec(), _Ramp(w), trajectory.Hold((0.0, 0.0, -0.29)), RunConfig(
        0.2, sensing=Sensing(encoder_counts=counts, velocity=VelocityEstimate("difference"))
    ), "ramp")]  # fmt: skip
    (r,) = simulate_batch(jobs)
    assert r.qdot_meas is not None and r.q_meas is not None
    # The plant is driven, not kinematic; compare with the measured positions' own speed.
    true_rate = np.diff(r.q, axis=0) / T
    assert np.abs(r.qdot_meas[1:] - true_rate).max() <= step / T * (1 + 1e-9)
    np.testing.assert_allclose(np.diff(r.q_meas, axis=0) / T, r.qdot_meas[1:], rtol=0, atol=1e-9)


class _Ramp:
    """A controller that drives each joint at the constant speed w (stiff PD on a ramp)."""

    kind = "ramp"

    def __init__(self, w: np.ndarray) -> None:
        self.w, self.q0 = w, None

    def reset(self) -> None:
        self.q0 = None

    def __call__(self, q, qdot, ref, dt: float):
        if self.q0 is None:
            self.q0, self.k = q.copy(), 0
        target = self.q0 + self.w * self.k * dt
        self.k += 1
        return 4000.0 * (target - q) + 120.0 * (self.w - qdot) + dynamics.gravity(q, PAPER_PARAMS)


@pytest.mark.parametrize("order", [1, 2])
def test_filtered_velocity_has_the_filters_analytic_gain_and_phase(order, kernel_path) -> None:
    """The group's sensors fed a sampled joint sinusoid q = sin(w t) (its true rate w cos(w t)):
    in steady state qdot_meas / qdot at w equals the closed form of the bilinear Butterworth
    low-pass times the backward difference, written out here from K = tan(pi fc T), not taken
    from the code. Both paths: numpy (measure) and compiled (measure_compiled)."""
    fc = 50.0  # Hz
    sensing = Sensing(velocity=VelocityEstimate("filtered", cutoff_hz=fc, order=order))
    job = RunJob(PlantSpec(), pd(), SINE, RunConfig(1.0, sensing=sensing), "s")
    K = math.tan(math.pi * fc * T)
    for w in (2.0, 60.0, 300.0):  # rad/s: well below, near and above the cutoff (314 rad/s)
        n = 4000
        sensors = Measurement([job], T, n, *_noise_off())
        sensors.reset(np.zeros((1, 3)), np.full((1, 3), w))
        t = np.arange(n) * T
        q, qdot = np.sin(w * t), w * np.cos(w * t)
        rows = np.array([0])
        for k in range(n):
            qk = np.full((1, 3), q[k])
            if kernel_path == "compiled":
                qpos, qvel = np.zeros((1, 22)), np.zeros((1, 21))
                qpos[0, [0, 5, 10]], qvel[0, [0, 4, 8]] = q[k], qdot[k]
                sensors.measure_compiled(
                    k, 0, rows, qpos, qvel, np.array([0, 5, 10]), np.array([0, 4, 8]),
                    np.zeros((1, 1, 6)),
                )  # fmt: skip
            else:
                sensors.measure(k, 0, rows, qk, np.full((1, 3), qdot[k]), np.zeros((1, 1, 6)))
        est = sensors.qdot_buf[0, n // 2 :, 0]
        tt = t[n // 2 :]
        basis = np.column_stack([np.cos(w * tt), np.sin(w * tt)])
        a = np.linalg.lstsq(basis, est, rcond=None)[0]
        measured = complex(a[0], -a[1]) / w  # the true rate's phasor is w (a cosine)
        z = np.exp(1j * w * T)
        if order == 1:
            lp = K * (1 + 1 / z) / ((1 + K) + (K - 1) / z)
        else:
            s2 = math.sqrt(2)
            num = K**2 * (1 + 2 / z + 1 / z**2)
            den = (1 + s2 * K + K**2) + 2 * (K**2 - 1) / z + (1 - s2 * K + K**2) / z**2
            lp = num / den
        expected = lp * (1 - 1 / z) / (1j * w * T)
        assert abs(measured - expected) < 1e-9, (w, measured, expected)


def _noise_off():
    return (np.zeros(1, dtype=bool), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1))


def test_lowpass_is_minus_3_db_at_its_cutoff() -> None:
    for order in (1, 2):
        b, a = lowpass(order, 150.0, T)
        z = np.exp(1j * 2 * math.pi * 150.0 * T)
        h = np.polyval(b[::-1], 1 / z) / np.polyval(a[::-1], 1 / z)
        assert abs(abs(h) - 1 / math.sqrt(2)) < 1e-12


@pytest.mark.parametrize("integrator", ["RK4", "implicitfast"])
@pytest.mark.parametrize("k", [1, 3])
def test_measurement_delay_of_k_periods_reads_the_true_state_k_periods_earlier(
    plant, k, integrator
) -> None:
    """Also with implicitfast, whose state is read at the half step (q = qpos - dt/2 qvel):
    the delayed samples, those before t = 0 included, are that readout's."""
    if integrator != "RK4":
        plant = Plant(PlantSpec(integrator=integrator))
    r = run(plant, Sensing(delay=k * T), controller=Told(), duration=0.3)
    assert r.complete and r.q_meas is not None and r.qdot_meas is not None
    np.testing.assert_array_equal(r.q_meas[k:], r.q[:-k])
    np.testing.assert_array_equal(r.qdot_meas[k:], r.qdot[:-k])
    np.testing.assert_array_equal(r.signals["q"], r.q_meas)  # what the controller was told
    # Before t = 0 the robot moved as at t = 0: q0 - j T qdot0 for the j-th period back.
    for j in range(1, k + 1):
        np.testing.assert_allclose(r.q_meas[k - j], r.q[0] - j * T * r.qdot[0], atol=1e-15)


def test_delayed_loop_equals_the_undelayed_loop_fed_the_shifted_measurements(plant) -> None:
    """Closed loop with a 2-period measurement delay vs the same controller, undelayed, told
    the recorded measurements: identical physics, bit for bit (the delay is exactly a shift
    of the controller's inputs and nothing else)."""
    k = 2
    delayed = run(plant, Sensing(delay=k * T), controller=Told(), duration=0.2)
    replay = _Replay(delayed.q_meas, delayed.qdot_meas)
    undelayed = run(plant, Sensing(), controller=replay, duration=0.2)
    for name in ("q", "qdot", "tau", "p"):
        np.testing.assert_array_equal(getattr(undelayed, name), getattr(delayed, name))


class _Replay(Told):
    """Told, but told the given measurements instead of what the plant says."""

    def __init__(self, q_meas, qdot_meas) -> None:
        self.q_meas, self.qdot_meas, self.k = q_meas, qdot_meas, 0

    def reset(self) -> None:
        self.k = 0

    def __call__(self, q, qdot, ref, dt: float) -> ControlOutput:
        out = super().__call__(self.q_meas[self.k], self.qdot_meas[self.k], ref, dt)
        self.k += 1
        return out


def test_ideal_sensing_is_todays_loop_bit_for_bit(plant) -> None:
    noise = SensorNoise(q_std=1e-4, qdot_std=1e-3)
    a = run(plant, Sensing(), noise=noise, seed=4)
    b = simulate(plant, pd(), SINE, RunConfig(0.5, noise=noise, seed=4))
    assert a.q_meas is None and a.tau_produced is None
    for name in ("q", "qdot", "qddot", "tau", "p", "loop_closure"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_sensed_runs_are_the_same_alone_and_in_a_batch() -> None:
    spec = PlantSpec()
    sensing = Sensing(
        encoder_counts=2**16, velocity=VelocityEstimate("filtered", cutoff_hz=100.0), delay=T
    )
    base = RunConfig(0.3, sensing=sensing, noise=SensorNoise(q_std=1e-5), seed=1)
    jobs = [
        RunJob(spec, pd(), SINE, base, "a"),
        RunJob(spec, pd(900.0), SINE, replace(base, seed=2, sensing=Sensing()), "b"),
        RunJob(spec, pd(), SINE, replace(base, sensing=replace(sensing, delay=3 * T)), "c"),
    ]
    together = simulate_batch(jobs)
    for job, r in zip(jobs, together, strict=True):
        (alone,) = simulate_batch([job])
        for name in ("q", "qdot", "tau"):
            np.testing.assert_array_equal(getattr(alone, name), getattr(r, name))
        if r.q_meas is not None:
            np.testing.assert_array_equal(alone.q_meas, r.q_meas)
            np.testing.assert_array_equal(alone.qdot_meas, r.qdot_meas)


@pytest.mark.parametrize(
    ("sensing", "message"),
    [
        ({"delay": 0.0015}, "sensing.delay 0.0015 s is not a whole number of control periods"),
        (
            {"velocity": {"estimator": "filtered", "cutoff_hz": 500.0}},
            "below the control rate's Nyquist frequency 500 Hz",
        ),
        ({"velocity": {"estimator": "filtered"}}, "needs cutoff_hz"),
    ],
)
def test_bad_sensing_is_rejected_naming_the_field(sensing, message) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        s = Sensing(**{k: (VelocityEstimate(**v) if k == "velocity" else v)
                       for k, v in sensing.items()})  # fmt: skip
        RunConfig(1.0, sensing=s)


@pytest.mark.parametrize("estimator", ["exact", "difference"])
@pytest.mark.parametrize("controller", ["computed_torque", "user"])
def test_a_measurement_is_the_delayed_state_plus_the_bias_and_the_run_s_own_noise(
    plant, estimator, controller
) -> None:
    """Written out from the recorded true states: q_meas[k] = q[k - d] + q_bias + q_std z_k,
    with z the run's generator (its seed, six standard normals per control step, q's the
    first three) and, before t = 0, the motion of t = 0 continued backwards; qdot_meas[k] the
    same with qdot (exact), or the difference of consecutive q_meas over T (difference, whose
    first one starts from the position one period before the delayed start, biased). Both
    the ComputedTorque path (kernels.measure) and the user-controller path
    (Measurement.measure)."""
    d, seed = 2, 11
    noise = SensorNoise(
        q_std=1e-4, qdot_std=1e-2, q_bias=(1e-3, -2e-3, 5e-4), qdot_bias=(0.02, 0.0, -0.01)
    )
    sensing = Sensing(velocity=VelocityEstimate(estimator), delay=d * T)
    told = Told() if controller == "user" else None
    r = run(plant, sensing, controller=told, duration=0.2, noise=noise, seed=seed)
    assert r.q_meas is not None and r.qdot_meas is not None
    n = len(r.t)
    z = np.random.default_rng(seed).standard_normal((n, 6))
    earlier = np.arange(d, 0, -1)[:, None] * T  # t_{-d}, ..., t_{-1} before t = 0
    q_true = np.vstack([r.q[0] - earlier * r.qdot[0], r.q])[:n]
    qdot_true = np.vstack([np.repeat(r.qdot[:1], d, axis=0), r.qdot])[:n]
    q_meas = q_true + np.array(noise.q_bias) + noise.q_std * z[:, :3]
    np.testing.assert_allclose(r.q_meas, q_meas, rtol=0, atol=1e-12)
    if estimator == "exact":
        qdot_meas = qdot_true + np.array(noise.qdot_bias) + noise.qdot_std * z[:, 3:]
    else:
        before = r.q[0] - (d + 1) * T * r.qdot[0] + np.array(noise.q_bias)
        qdot_meas = np.diff(np.vstack([before, q_meas]), axis=0) / T
    np.testing.assert_allclose(r.qdot_meas, qdot_meas, rtol=0, atol=1e-9)
    assert np.abs(r.qdot[0]).max() > 0.05  # a moving start: the backward continuation matters


@pytest.mark.parametrize("order", [1, 2])
def test_the_filter_starts_at_its_steady_state_for_the_starting_speed(plant, order) -> None:
    """Before t = 0 the joint is taken to have moved at its t = 0 speed, so the low-pass,
    started at its steady state for that input, passes the first difference unchanged: the
    first filtered rate is qdot(0) (the first difference of exact positions is qdot(0) to
    rounding, see the test above), where a filter started at rest would give b0 qdot(0)."""
    sensing = Sensing(velocity=VelocityEstimate("filtered", cutoff_hz=50.0, order=order))
    r = run(plant, sensing, duration=0.01)
    assert r.qdot_meas is not None and np.abs(r.qdot[0]).max() > 0.05
    np.testing.assert_allclose(r.qdot_meas[0], r.qdot[0], rtol=0, atol=1e-9)
    b, _ = lowpass(order, 50.0, T)
    assert abs(b[0] - 1.0) > 0.5  # at rest the first output would be far from qdot(0)
