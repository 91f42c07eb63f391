"""The run loop: one controller driving the plant along a trajectory, every signal buffered.

Data flows one way: the reference is computed for all control instants up front (closed form,
vectorised), then each control step reads the (possibly noisy) sensors, asks the controller for
a torque, holds it for the physics steps of one control period while the disturbances act, and
writes the step into preallocated arrays. The run stops early, cleanly, when it diverges; what
was simulated until then is kept and marked incomplete.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim import kinematics
from delta_sim._types import PARAMETERS, NonNegativeFloat, PositiveFloat, Vector3
from delta_sim.control import ComputedTorque
from delta_sim.disturbance import Disturbance, total_disturbance
from delta_sim.initial import InitialCondition, initial_state
from delta_sim.kinematics import Branch, JointMotion
from delta_sim.plant import Plant, PlantSpec
from delta_sim.trajectory import Trajectory, joint_reference

__all__ = [
    "ActuatorLoss",
    "DivergenceLimits",
    "InitialCondition",
    "PayloadChange",
    "RunConfig",
    "RunJob",
    "RunResult",
    "SensorNoise",
    "physics_substeps",
    "simulate",
    "simulate_batch",
]

Array = NDArray[np.float64]


@checked_dataclass(frozen=True, config=PARAMETERS)
class SensorNoise:
    """Gaussian noise (standard deviations) and constant biases on the measured joint angles
    (rad) and rates (rad/s); drawn from a generator seeded by the run's seed."""

    q_std: NonNegativeFloat = 0.0
    qdot_std: NonNegativeFloat = 0.0
    q_bias: Vector3 = (0.0, 0.0, 0.0)
    qdot_bias: Vector3 = (0.0, 0.0, 0.0)

    @property
    def active(self) -> bool:
        return bool(self.q_std or self.qdot_std or any(self.q_bias) or any(self.qdot_bias))


@checked_dataclass(frozen=True, config=PARAMETERS)
class PayloadChange:
    """From time (s) on, the plant's platform carries extra_kg more (the controller's model
    does not know); extra_kg in [-0.3, 10] (the paper's platform is 0.4 kg)."""

    time: NonNegativeFloat
    extra_kg: Annotated[float, Field(ge=-0.3, le=10.0, allow_inf_nan=False)]


@checked_dataclass(frozen=True, config=PARAMETERS)
class ActuatorLoss:
    """From time (s) on, joint (1-3) gets zero torque whatever the controller commands."""

    time: NonNegativeFloat
    joint: Annotated[int, Field(ge=1, le=3)]


@checked_dataclass(frozen=True, config=PARAMETERS)
class DivergenceLimits:
    """A run stops when the loop-closure error (m) or any joint error (rad) exceeds these,
    when the state is not finite, or when MuJoCo raises a warning."""

    loop_closure: PositiveFloat = 1e-3
    joint_error: PositiveFloat = 1.0


@dataclass(frozen=True)
class RunConfig:
    """Timing and conditions of one run. control_period must be a whole number of physics
    timesteps; poses for 3D display are kept at display_rate (Hz)."""

    duration: float
    control_period: float = 0.001
    display_rate: float = 50.0
    initial: InitialCondition = field(default_factory=InitialCondition)
    disturbances: tuple[Disturbance, ...] = ()
    noise: SensorNoise = field(default_factory=SensorNoise)
    seed: int = 0
    branch: Branch = "out"
    hold_compensation: bool = True
    limits: DivergenceLimits = field(default_factory=DivergenceLimits)
    payload_changes: tuple[PayloadChange, ...] = ()
    actuator_losses: tuple[ActuatorLoss, ...] = ()


@dataclass
class RunResult:
    """Every signal of one run, sampled at the control instants t (s); the first n are valid.

    q, qdot, qddot: actual actuated joint motion (rad, rad/s, rad/s^2); q_d, qdot_d, qddot_d:
    reference; tau: applied torque, tau_command: unsaturated (N.m); gains: (n, 3 joints,
    kp ki kd); disturbance: (n, 9) joint torque (N.m), platform force (N), platform torque
    (N.m); p, p_d: platform actual and desired (m); loop_closure (m). Poses: body positions
    (m) and quaternions (w, x, y, z) at pose_t.
    """

    controller: str
    t: Array
    q: Array
    qdot: Array
    qddot: Array
    q_d: Array
    qdot_d: Array
    qddot_d: Array
    tau: Array
    tau_command: Array
    gains: Array
    disturbance: Array
    p: Array
    p_d: Array
    loop_closure: Array
    pose_t: Array
    body_pos: Array
    body_quat: Array
    body_names: tuple[str, ...]
    n: int = 0
    status: Literal["complete", "diverged"] = "complete"
    message: str = ""

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def truncated(self) -> RunResult:
        """The valid part of every signal."""
        n = self.n
        m = int(np.searchsorted(self.pose_t, self.t[n - 1], side="right")) if n else 0
        fields = {
            name: getattr(self, name)[:n]
            for name in (
                "t", "q", "qdot", "qddot", "q_d", "qdot_d", "qddot_d", "tau", "tau_command",
                "gains", "disturbance", "p", "p_d", "loop_closure",
            )
        }  # fmt: skip
        return RunResult(
            controller=self.controller,
            pose_t=self.pose_t[:m],
            body_pos=self.body_pos[:m],
            body_quat=self.body_quat[:m],
            body_names=self.body_names,
            n=n,
            status=self.status,
            message=self.message,
            **fields,
        )


def _allocate(controller: str, n: int, n_pose: int, names: tuple[str, ...]) -> RunResult:
    z3 = lambda: np.full((n, 3), np.nan)  # noqa: E731
    return RunResult(
        controller=controller,
        t=np.full(n, np.nan),
        q=z3(), qdot=z3(), qddot=z3(), q_d=z3(), qdot_d=z3(), qddot_d=z3(),
        tau=z3(), tau_command=z3(), gains=np.full((n, 3, 3), np.nan),
        disturbance=np.full((n, 9), np.nan), p=z3(), p_d=z3(), loop_closure=np.full(n, np.nan),
        pose_t=np.full(n_pose, np.nan), body_pos=np.full((n_pose, len(names), 3), np.nan),
        body_quat=np.full((n_pose, len(names), 4), np.nan), body_names=names,
    )  # fmt: skip


def physics_substeps(control_period: float, timestep: float) -> int:
    """Physics steps per control period; ValueError unless the control period (s) is a whole
    number (>= 1) of physics timesteps (s). The one place this rule lives."""
    n_sub = round(control_period / timestep)
    if n_sub < 1 or not math.isclose(n_sub * timestep, control_period, rel_tol=1e-9):
        raise ValueError(
            f"control_rate {1 / control_period:g} Hz must divide the physics rate "
            f"{1 / timestep:g} Hz (timestep {timestep} s)"
        )
    return n_sub


def simulate(
    plant: Plant,
    controller: ComputedTorque,
    trajectory: Trajectory,
    config: RunConfig,
    name: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> RunResult:
    """Run one controller on the plant along the trajectory; never raises on divergence.

    progress, if given, is called with the number of control steps done, every 100 steps.
    """
    dt = plant.model.opt.timestep
    n_sub = physics_substeps(config.control_period, dt)
    n = round(config.duration / config.control_period) + 1
    t = np.arange(n) * config.control_period
    geometry = plant.spec.params.geometry
    ref = joint_reference(trajectory, t, geometry, config.branch)
    path = trajectory(t).p
    corrections = None
    if config.hold_compensation:
        ref_mid = joint_reference(
            trajectory, t + 0.5 * config.control_period, geometry, config.branch
        )
        corrections = controller.hold_corrections(ref, ref_mid)
    pose_every = max(1, round(1.0 / (config.display_rate * config.control_period)))
    names = tuple(plant.model.body(i).name for i in range(1, plant.model.nbody))
    out = _allocate(name or controller.kind, n, (n - 1) // pose_every + 1, names)

    p0, pdot0 = initial_state(config.initial, trajectory, geometry, config.branch)
    plant.reset(p0, pdot0, branch=config.branch)
    plant.set_disturbance()
    controller.reset()
    rng = np.random.default_rng(config.seed)
    noise = config.noise
    disturbances: Sequence[Disturbance] = config.disturbances
    limits = config.limits
    dist_vec = np.zeros(9)
    alive = np.ones(3)
    payloads = sorted(config.payload_changes, key=lambda c: c.time)

    closure = plant.loop_closure_error()
    for k in range(n):
        q, qdot, p = plant.q, plant.qdot, plant.platform_position
        if k % pose_every == 0:
            j = k // pose_every
            out.pose_t[j] = t[k]
            out.body_pos[j] = plant.data.xpos[1:]
            out.body_quat[j] = plant.data.xquat[1:]
        q_meas, qdot_meas = q, qdot
        if noise.active:
            q_meas = q + np.asarray(noise.q_bias) + noise.q_std * rng.standard_normal(3)
            qdot_meas = qdot + np.asarray(noise.qdot_bias) + noise.qdot_std * rng.standard_normal(3)
        ref_k = JointMotion(q=ref.q[k], qdot=ref.qdot[k], qddot=ref.qddot[k])
        status = None
        try:
            command = controller(
                q_meas,
                qdot_meas,
                ref_k,
                config.control_period,
                None if corrections is None else corrections[k],
            )
        except (kinematics.UnreachableError, np.linalg.LinAlgError) as exc:
            status = f"the controller's model failed at the measured state: {exc}"
        if status is None:
            while payloads and payloads[0].time <= t[k] + 1e-12:
                plant.set_payload_change(payloads.pop(0).extra_kg)
            for loss in config.actuator_losses:
                if loss.time <= t[k] + 1e-12:
                    alive[loss.joint - 1] = 0.0
            applied = command.tau * alive
            for _ in range(n_sub):
                if disturbances:
                    dist_vec = total_disturbance(disturbances, plant.time)
                    plant.set_disturbance(dist_vec[:3], dist_vec[3:6], dist_vec[6:])
                plant.step(applied)
            out.t[k], out.q[k], out.qdot[k] = t[k], q, qdot
            out.qddot[k] = plant.qddot
            out.q_d[k], out.qdot_d[k], out.qddot_d[k] = ref.q[k], ref.qdot[k], ref.qddot[k]
            out.tau[k], out.tau_command[k], out.gains[k] = (
                applied,
                command.tau_command,
                command.gains,
            )
            out.disturbance[k] = dist_vec
            out.p_d[k] = path[k]
            out.p[k] = p
            out.loop_closure[k] = closure
            out.n = k + 1
            closure = plant.loop_closure_error()
            status = _diverged(plant, closure, q, ref.q[k], limits)
        if status is not None:
            out.status = "diverged"
            out.message = f"{out.controller}: stopped at t = {plant.time:.3f} s: {status}"
            break
        if progress is not None and k % 100 == 0:
            progress(k)
    return out if out.complete else out.truncated()


def _diverged(
    plant: Plant, closure: float, q: Array, q_d: Array, limits: DivergenceLimits
) -> str | None:
    """Why the run must stop after this step, or None; closure is the loop closure now (m)."""
    data = plant.data
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        return "the state is not finite (NaN or inf)"
    warnings = plant.warnings()
    if warnings:
        return f"MuJoCo warning {warnings}"
    if closure > limits.loop_closure:
        return f"loop-closure error {closure:.3g} m exceeds {limits.loop_closure} m"
    error = np.max(np.abs(q_d - q))
    if error > limits.joint_error:
        return f"joint error {error:.3g} rad exceeds {limits.joint_error} rad"
    return None


@dataclass(frozen=True)
class RunJob:
    """One run to simulate: the plant it runs on, its controller, reference and conditions.

    A scenario gives one job per controller entry; a study gives one per sample and entry.
    """

    plant: PlantSpec
    controller: ComputedTorque
    trajectory: Trajectory
    config: RunConfig
    name: str


def simulate_batch(
    jobs: Sequence[RunJob],
    nthread: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[RunResult]:
    """Simulate every job; results in the order of jobs, each equal to the job run alone.

    progress, if given, is called with the total number of control steps done so far.
    nthread: threads for the physics (None: the machine's cores).
    """
    del nthread
    plants: dict[PlantSpec, Plant] = {}
    results: list[RunResult] = []
    done = 0
    for job in jobs:
        plant = plants.get(job.plant)
        if plant is None:
            plant = plants[job.plant] = Plant(job.plant)
        steps_before = done

        def advance(k: int, base: int = steps_before) -> None:
            if progress is not None:
                progress(base + k)

        result = simulate(plant, job.controller, job.trajectory, job.config, job.name, advance)
        done += round(job.config.duration / job.config.control_period) + 1
        if progress is not None:
            progress(done)
        results.append(result)
    return results
