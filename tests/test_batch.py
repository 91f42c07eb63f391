"""The batched closed loop: every run gives the same numbers in a batch as alone, whatever
shares its batch, in which order, on how many threads; a diverging run is frozen and kept."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from delta_sim.control.computed_torque import ComputedTorque, ControlOutput, Gains
from delta_sim.experiment.scenario import load_scenario, parse_scenario
from delta_sim.model import trajectory
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.params import PAPER_PARAMS, RobotParams
from delta_sim.plant.disturbance import Disturbance, Profile
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.config import PayloadChange, RunConfig, RunJob, SensorNoise
from delta_sim.sim.initial import InitialCondition
from delta_sim.sim.metrics import metrics_of
from delta_sim.sim.result import RunResult

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
ARRAYS = (
    "t", "q", "qdot", "qddot", "q_d", "qdot_d", "qddot_d", "tau", "tau_command", "gains",
    "disturbance", "p", "p_d", "loop_closure", "pose_t", "body_pos", "body_quat",
)  # fmt: skip


def _pd(params: RobotParams) -> ComputedTorque:
    """The PD computed-torque controller of these batches (K_P 100, K_D 20, 10 N.m)."""
    return ComputedTorque(params, Gains(kp=100.0, kd=20.0), False, 10.0)


def assert_same_run(a: RunResult, b: RunResult) -> None:
    """Bit for bit: MuJoCo's batch is bit-identical to one MjData per run, and nothing else in
    a run's arithmetic may depend on the rest of the batch."""
    assert (a.controller, a.n, a.status, a.message) == (b.controller, b.n, b.status, b.message)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
    assert metrics_of(a) == metrics_of(b)


def shortened(path: Path, duration: float = 1.5):
    data = load_scenario(path).model_dump(mode="json")
    data["duration"] = duration
    return parse_scenario(data, f"{path.name} ({duration} s)")


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_shipped_scenario_gives_each_run_the_same_numbers_in_a_batch_as_alone(path) -> None:
    jobs = shortened(path).jobs()
    together = simulate_batch(jobs, nthread=2)
    for job, run in zip(jobs, together, strict=True):
        (alone,) = simulate_batch([job], nthread=1)
        assert_same_run(alone, run)


class PDPlusGravity:
    """A user controller through the Controller protocol only: PD on the joint error plus the
    model's gravity torque, logging its error norm."""

    kind = "pd_gravity"

    def __init__(self) -> None:
        from delta_sim.model import dynamics

        self._gravity = dynamics.gravity
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def __call__(self, q, qdot, ref: JointMotion, dt: float) -> ControlOutput:
        self.calls += 1
        e, edot = ref.q - q, ref.qdot - qdot
        tau = np.clip(0.8 * e + 0.05 * edot + self._gravity(q, PAPER_PARAMS), -10.0, 10.0)
        return ControlOutput(tau=tau, signals={"error_norm": float(np.linalg.norm(e))})


def mixed_jobs() -> list[RunJob]:
    """Runs that must not see each other: noise (own seeds), a payload change, an actuator
    loss, sinusoidal disturbances, another plant, another control rate, a user controller,
    and one run that diverges early."""
    faults = shortened(ROOT / "scenarios" / "faults.yaml", 1.0).jobs()
    disturbed = shortened(ROOT / "scenarios" / "disturbance.yaml", 1.3).jobs()
    base = disturbed[3]
    kick = Disturbance("joint_torque", (1e3, 0.0, 0.0), Profile(start=0.1))
    diverging = RunJob(
        base.plant, base.controller, base.trajectory,
        dataclasses.replace(base.config, disturbances=(kick,)), "diverging",
    )  # fmt: skip
    noisy = RunJob(
        base.plant, base.controller, base.trajectory,
        dataclasses.replace(base.config, noise=SensorNoise(q_std=1e-3, qdot_std=1e-2), seed=7),
        "noisy_fuzzy_pid",
    )  # fmt: skip
    slow = RunJob(
        base.plant, base.controller, base.trajectory,
        dataclasses.replace(base.config, control_period=0.004, duration=1.0), "fuzzy_pid_250hz",
    )  # fmt: skip
    pd = _pd(PAPER_PARAMS)
    hold = trajectory.Hold(point=(0.0, 0.02, -0.3))
    user = RunJob(PlantSpec(), PDPlusGravity(), hold, RunConfig(0.5), "user")
    from delta_sim.sim.config import ActuatorLoss

    lossy = RunJob(PlantSpec(), pd, hold, RunConfig(0.6, actuator_losses=(ActuatorLoss(0.2, 2),)),
                   "lossy")  # fmt: skip
    heavy = RunConfig(0.5, payload_changes=(PayloadChange(0.2, 0.1),))
    heavier = RunJob(PlantSpec(), pd, hold, heavy, "heavier")
    return [*faults, disturbed[0], diverging, noisy, slow, heavier, user, lossy, disturbed[3]]


def test_mixed_batches_in_any_order_and_thread_count_equal_each_run_alone() -> None:
    jobs = mixed_jobs()
    alone = [simulate_batch([job], nthread=1)[0] for job in jobs]
    assert alone[jobs.index(next(j for j in jobs if j.name == "diverging"))].status == "diverged"
    assert sum(r.complete for r in alone) == len(jobs) - 1
    assert "error_norm" in alone[-3].signals and alone[-3].signals["error_norm"].shape == (501,)
    for nthread, order in ((1, jobs), (2, jobs[::-1]), (2, jobs[1::2] + jobs[::2])):
        together = simulate_batch(order, nthread=nthread)
        for job, run in zip(order, together, strict=True):
            assert_same_run(alone[jobs.index(job)], run)


def test_a_diverging_run_is_frozen_and_kept_while_the_others_complete() -> None:
    jobs = mixed_jobs()
    runs = {r.controller: r for r in simulate_batch(jobs, nthread=2)}
    bad = runs["diverging"]
    assert bad.status == "diverged" and bad.message.startswith("diverging: stopped at t = 0.1")
    assert 100 < bad.n < 200 and len(bad.t) == bad.n and np.all(np.isfinite(bad.q))
    assert bad.t[-1] == pytest.approx(bad.n * 0.001 - 0.001)
    assert all(r.complete for name, r in runs.items() if name != "diverging")


def test_progress_counts_every_control_step_of_every_run() -> None:
    jobs = mixed_jobs()[:3]
    seen: list[int] = []
    simulate_batch(jobs, progress=seen.append)
    total = sum(round(j.config.duration / j.config.control_period) + 1 for j in jobs)
    assert seen[-1] == total and seen == sorted(seen)


def test_compiled_batch_freezes_a_diverging_run_as_alone_and_as_the_numpy_loop(monkeypatch) -> None:
    """ComputedTorque runs only (the compiled path, whose divergence check runs in the same
    call as the next step's controllers): a run that diverges among others stops at the same
    step with the same message as alone and as in the pure numpy loop, and the others do not
    notice it."""
    from delta_sim.compiled import kernels

    jobs = [j for j in mixed_jobs() if isinstance(j.controller, ComputedTorque)]
    assert any(j.name == "diverging" for j in jobs) and len(jobs) >= 5
    together = simulate_batch(jobs, nthread=2)
    assert together[[j.name for j in jobs].index("diverging")].status == "diverged"
    for job, run in zip(jobs, together, strict=True):
        assert_same_run(simulate_batch([job], nthread=1)[0], run)
    monkeypatch.setattr(kernels, "ENABLED", False)
    plain = simulate_batch(jobs, nthread=2)
    for a, b in zip(together, plain, strict=True):
        assert (a.n, a.status, a.message) == (b.n, b.status, b.message)


def test_progress_adds_the_steps_of_every_group() -> None:
    """Runs at 1 kHz and at 250 Hz are two groups, stepped one after the other: the progress
    of the second starts where the first ended, and the last report is every step of both."""
    jobs = mixed_jobs()
    two = [jobs[0], next(j for j in jobs if j.name == "fuzzy_pid_250hz")]
    seen: list[int] = []
    simulate_batch(two, progress=seen.append)
    steps = [round(j.config.duration / j.config.control_period) + 1 for j in two]
    assert steps == [1001, 251]
    assert seen[-1] == sum(steps) and seen == sorted(seen) and steps[0] + 100 in seen


@pytest.mark.parametrize("shared", [True, False])
def test_a_payload_change_sets_the_platform_mass_and_inertia_as_the_plant_does(shared) -> None:
    """The loop's payload change (one model per distinct plant, or the batch's per-run fields
    when every run shares one) sets the platform's mass and inertia as Plant.set_payload_change
    does: the inertia scaled with the mass."""
    from delta_sim.plant.plant import Plant
    from delta_sim.sim.group import Group

    pd = _pd(PAPER_PARAMS)
    hold = trajectory.Hold(point=(0.0, 0.02, -0.3))
    heavy = RunConfig(0.1, payload_changes=(PayloadChange(0.05, 0.2),))
    jobs = [RunJob(PlantSpec(), pd, hold, heavy, "heavy")]
    if not shared:
        jobs.append(RunJob(PlantSpec(payload=0.1), pd, hold, RunConfig(0.1), "other"))
    group = Group(jobs, [Plant(j.plant) for j in jobs], 1)
    assert (group.body_mass is not None) == shared
    group._set_payload(0, 0.2)
    ref = Plant(PlantSpec())
    ref.set_payload_change(0.2)
    body = ref.model.body("platform").id
    if shared:
        assert group.body_mass is not None and group.body_inertia is not None
        mass, inertia = group.body_mass[0, body], group.body_inertia[0, body]
    else:
        mass, inertia = group.models[0].body_mass[body], group.models[0].body_inertia[body]
    assert mass == ref.model.body_mass[body] and mass == pytest.approx(0.4 + 0.2)
    np.testing.assert_array_equal(inertia, ref.model.body_inertia[body])
    assert inertia[0] > ref._platform_inertia[0] * 1.4  # scaled up with the 1.5x mass


def test_a_mujoco_error_in_one_simulation_stops_that_run_only(monkeypatch) -> None:
    """mujoco.batch's contract for a MuJoCo error (SimulationError: the failing simulations
    keep the state they had before the call, the others run to completion, Batch.error(i)
    says why), played by a Batch whose simulation 1 fails in the 60th step call: that run
    stops with MuJoCo's message at the instant of the state it kept, with its samples up to
    there as alone; the others complete as alone. No shipped model can raise mid-run (no
    contacts or limits to overflow the arena), so the contract is played, not provoked."""
    import mujoco.batch

    real = mujoco.batch.Batch

    class Failing(real):  # type: ignore[misc, valid-type]
        def step(self, ids=None, nstep: int = 1, stage: int = 0) -> None:
            self.calls = getattr(self, "calls", 0) + 1
            chosen = np.arange(self.nsim) if ids is None else np.asarray(ids)
            if self.calls != 60 or 1 not in chosen:
                return super().step(ids, nstep, stage)
            super().step(chosen[chosen != 1].astype(np.int32), nstep, stage)
            raise mujoco.batch.SimulationError(np.array([1]), "arena overflow (played)")

        def error(self, i: int) -> str:
            return "arena overflow (played)" if i == 1 else super().error(i)

    pd = _pd(PAPER_PARAMS)
    jobs = [
        RunJob(PlantSpec(), pd, trajectory.paper_eq37(), RunConfig(0.2), name)
        for name in ("a", "b", "c")
    ]
    alone = [simulate_batch([job], nthread=1)[0] for job in jobs]
    monkeypatch.setattr(mujoco.batch, "Batch", Failing)
    together = simulate_batch(jobs, nthread=1)
    failed = together[1]
    assert failed.status == "diverged"
    assert failed.message == "b: stopped at t = 0.059 s: MuJoCo error: arena overflow (played)"
    assert failed.n == 60 and failed.t[-1] == pytest.approx(0.059, abs=1e-12)
    for name in ("q", "qdot", "tau", "p"):
        np.testing.assert_array_equal(getattr(failed, name), getattr(alone[1], name)[:60])
    assert_same_run(alone[0], together[0])
    assert_same_run(alone[2], together[2])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_a_run_whose_measured_state_the_model_refuses_stops_alone_among_others(
    monkeypatch, compiled: bool
) -> None:
    """Run b's encoders are so noisy (0.2 rad) that at t = 0.032 s its measured state has no
    assembly: the compiled step hands that row back and b stops with the model's verdict;
    the rows after it in the same step (c) and before it (a) go on as alone, and the message
    is the numpy loop's."""
    from delta_sim.compiled import kernels

    if compiled and not kernels.ENABLED:
        pytest.skip("compiled kernels disabled (numba missing or DELTA_SIM_KERNELS=numpy)")
    monkeypatch.setattr(kernels, "ENABLED", compiled)
    pd = _pd(PAPER_PARAMS)
    hold = trajectory.Hold(point=(0.0, 0.02, -0.3))
    noisy = RunConfig(0.3, noise=SensorNoise(q_std=0.2), seed=1)
    jobs = [
        RunJob(PlantSpec(), pd, hold, RunConfig(0.3, noise=SensorNoise(q_std=1e-3)), "a"),
        RunJob(PlantSpec(), pd, hold, noisy, "b"),
        RunJob(PlantSpec(), pd, trajectory.paper_eq37(), RunConfig(0.3), "c"),
    ]
    together = simulate_batch(jobs, nthread=1)
    failed = together[1]
    assert failed.status == "diverged" and failed.n == 32
    assert failed.message.startswith(
        "b: stopped at t = 0.032 s: the controller's model failed at the measured state: "
        "no assembly for q = ["
    )
    for job, run in zip(jobs, together, strict=True):
        assert_same_run(simulate_batch([job], nthread=1)[0], run)
    assert together[0].complete and together[2].complete


def test_a_user_controller_whose_reset_raises_stops_at_t_0_and_the_others_run_as_alone() -> None:
    """The run's message names the exception's type and text; it has no samples (it never
    took a step), and the runs before and after it in the batch equal their runs alone."""

    class NoReset(PDPlusGravity):
        def reset(self) -> None:
            raise RuntimeError("cannot reset")

    hold = trajectory.Hold(point=(0.0, 0.02, -0.3))
    pd = _pd(PAPER_PARAMS)
    jobs = [
        RunJob(PlantSpec(), PDPlusGravity(), hold, RunConfig(0.2), "a"),
        RunJob(PlantSpec(), NoReset(), hold, RunConfig(0.2), "stuck"),
        RunJob(PlantSpec(), pd, hold, RunConfig(0.2), "c"),
    ]
    together = simulate_batch(jobs, nthread=1)
    stuck = together[1]
    assert stuck.status == "diverged" and stuck.n == 0
    assert stuck.message == (
        "stuck: stopped at t = 0.000 s: the controller's reset() raised RuntimeError: cannot reset"
    )
    for i in (0, 2):
        assert together[i].complete
        assert_same_run(simulate_batch([jobs[i]], nthread=1)[0], together[i])


def test_runs_on_plants_whose_hinge_axes_differ_each_read_their_own_accelerations() -> None:
    """With RK4 the loop reads qddot from the q1n_acc sensors divided by the hinge axis's
    component (Plant.acc_readout); a limb frame turned by 0.05 rad makes that component
    0.99875 instead of 1. Side by side with a plant of the paper's geometry, each run reads its
    own plant's accelerations: the batch equals each run alone, bit for bit."""
    geometry = dataclasses.replace(PAPER_PARAMS.geometry, phi=(0.0, math.pi / 2 + 0.05, math.pi))
    turned = dataclasses.replace(PAPER_PARAMS, geometry=geometry)
    readouts = [Plant(spec).acc_readout for spec in (PlantSpec(), PlantSpec(params=turned))]
    assert readouts[0] is not None and readouts[1] is not None
    np.testing.assert_array_equal(readouts[0][0], readouts[1][0])
    assert abs(readouts[1][1][1]) == pytest.approx(math.cos(0.05)) != abs(readouts[0][1][1])
    jobs = [
        RunJob(PlantSpec(), _pd(PAPER_PARAMS), trajectory.paper_eq37(), RunConfig(0.3), "paper"),
        RunJob(PlantSpec(params=turned), _pd(turned), trajectory.paper_eq37(), RunConfig(0.3), "t"),
    ]
    together = simulate_batch(jobs, nthread=1)
    for job, run in zip(jobs, together, strict=True):
        assert run.complete
        assert_same_run(simulate_batch([job], nthread=1)[0], run)


@pytest.mark.parametrize("branch", ["out", "in"])
def test_a_joint_space_start_in_a_batch_assembles_each_plant_at_its_offset_angles(branch) -> None:
    """initial.joint_offset through the loop: the first sample's angles are q_d(0) + offset on
    the run's branch, at rest, beside a run started on the trajectory; each as alone."""
    offset = np.array([0.12, -0.07, 0.2])
    start = InitialCondition(kind="rest", joint_offset=tuple(offset))
    ref = trajectory.paper_eq37()
    jobs = [
        RunJob(PlantSpec(), _pd(PAPER_PARAMS), ref, RunConfig(0.05, branch=branch), "on"),
        RunJob(
            PlantSpec(),
            _pd(PAPER_PARAMS),
            ref,
            RunConfig(0.05, initial=start, branch=branch),
            "off",
        ),
    ]
    together = simulate_batch(jobs, nthread=1)
    q_d0 = trajectory.joint_reference(ref, 0.0, PAPER_PARAMS.geometry, branch).q
    np.testing.assert_allclose(together[1].q[0], q_d0 + offset, rtol=0, atol=1e-9)
    np.testing.assert_allclose(together[1].qdot[0], 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(together[0].q[0], q_d0, rtol=0, atol=1e-9)
    for job, run in zip(jobs, together, strict=True):
        assert_same_run(simulate_batch([job], nthread=1)[0], run)


@dataclasses.dataclass
class _Lifted:
    """A user's trajectory that cannot be hashed (a dataclass with eq and no frozen): a hold
    lifted by dz (m). Two of them with different dz are different references."""

    point: tuple[float, float, float]
    dz: float

    def __call__(self, t):
        return trajectory.Hold(point=(*self.point[:2], self.point[2] + self.dz))(t)


def test_runs_with_trajectories_that_cannot_be_hashed_each_follow_their_own() -> None:
    """References are shared between runs by trajectory; a trajectory that cannot be a dict
    key is told apart by identity: two different ones are two references, and one object
    given to two runs gives both the same."""
    pd = _pd(PAPER_PARAMS)
    low, high = _Lifted((0.0, 0.02, -0.3), 0.0), _Lifted((0.0, 0.02, -0.3), 0.02)
    with pytest.raises(TypeError):
        hash(low)
    jobs = [
        RunJob(PlantSpec(), pd, low, RunConfig(0.2), "low"),
        RunJob(PlantSpec(), pd, high, RunConfig(0.2), "high"),
        RunJob(PlantSpec(), pd, low, RunConfig(0.2, seed=2), "low again"),
    ]
    together = simulate_batch(jobs, nthread=1)
    for job, run in zip(jobs, together, strict=True):
        assert run.complete
        assert_same_run(simulate_batch([job], nthread=1)[0], run)
    np.testing.assert_allclose(together[1].p_d[:, 2] - together[0].p_d[:, 2], 0.02, atol=1e-12)
