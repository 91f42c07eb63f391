"""The state of a batch group: the runs of one timing and MuJoCo layout, stepped together as
one mujoco.batch.Batch, as they stand before their first control step.

GroupState.__init__ decides everything up front, once: the initial state of every run
(initial.initial_state, assembled by Plant.reset); one model per distinct plant (a private
platform mass for a run whose payload changes); the batch and its views (qpos, qvel, ctrl,
...); the reference at every control instant t_k = k T (closed form, shared by the runs with
the same trajectory, timing and branch) and the hold corrections tau_d(t_k + T/2) - tau_d(t_k)
(N.m, from the controller's own model of Eq. 28) of the ComputedTorque runs, stacked
(distinct, steps, 3); the controller rows (ComputedTorque rows vectorised, any other
Controller per run, a copy where runs share one object); the preallocated (runs, steps, ...)
buffers of every signal; each run's sensor noise (rad, rad/s), faults and divergence limits
(m, rad); and the run state (steps done, status, message).

The group is one object built in layers, a module each, each class adding to the one below:
GroupState (set-up, reset, stop) <- plant_step.PlantStep (the plant's side of a control
period) <- control_step.ControlStep (one control step and its check) <- group.Group (the loop
and the results).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Hashable, Sequence
from typing import Any

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from delta_sim._types import Array, IndexArray
from delta_sim.control.computed_torque import ComputedTorque, ComputedTorqueBatch, Controller
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.trajectory import joint_reference
from delta_sim.plant.plant import Plant
from delta_sim.plant.sensing import delay_steps
from delta_sim.sim.config import RunJob, physics_substeps
from delta_sim.sim.initial import initial_state
from delta_sim.sim.measurement import Measurement

__all__ = ["CHUNK", "GroupState", "hashable"]

CHUNK = 256
"""Control steps of noise and disturbance timeline drawn/evaluated at a time (bounded memory)."""


def hashable(x: Any) -> Hashable:
    """x as a dict key: itself when hashable, else its id."""
    try:
        hash(x)
    except TypeError:
        return id(x)
    return x


class GroupState:
    """Runs of one timing and MuJoCo layout, stepped together as one mujoco.batch.Batch."""

    def __init__(self, jobs: Sequence[RunJob], plants: Sequence[Plant], nthread: int) -> None:
        self.jobs, self.plants = jobs, plants
        N = self.N = len(jobs)
        plant0 = plants[0]
        model0 = plant0.model
        self.dt = float(model0.opt.timestep)
        self.period = jobs[0].config.control_period
        self.n_sub = physics_substeps(self.period, self.dt)
        self.rk4 = model0.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
        # With RK4, qddot at t_k comes from the q1n_acc sensors after the step (see
        # Plant.acc_readout) where every plant has them; else from an mj_forward before it.
        readouts = {
            None if p.acc_readout is None else tuple(np.hstack(p.acc_readout).tolist())
            for p in plants
        }
        same = len(readouts) == 1 and None not in readouts
        self.acc_readout = plants[0].acc_readout if self.rk4 and same else None
        self.n = np.array([round(j.config.duration / self.period) + 1 for j in jobs])
        self.total_steps = int(self.n.sum())
        n_max = int(self.n.max())
        self.qadr, self.dadr = plant0._qadr, plant0._dadr
        self.padr = plant0._platform_qadr
        self.pdadr = int(plant0._platform_dadr)
        # The Euler-family integrators update the velocity first, then the positions with it:
        # their positions are the Stormer-Verlet ones half a step ahead. The loop reads
        # q = qpos - (dt/2) qvel (and p likewise) and starts every run half a step ahead,
        # which makes them second order (docs/model.md); RK4 reads qpos as it is.
        self.half = 0.0 if self.rk4 else 0.5 * self.dt
        self.platform = plant0._platform_body
        self.loop_sites = plant0._loop_sites
        self.names = tuple(model0.body(i).name for i in range(1, model0.nbody))

        # Initial states (the plants' own assembly, Plant.reset), then the models: one per
        # distinct plant, a private copy for a run whose payload changes.
        start = []
        for job, plant in zip(jobs, plants, strict=True):
            c = job.config
            geometry = plant.spec.params.geometry
            p0, pdot0 = initial_state(c.initial, job.trajectory, geometry, c.branch)
            plant.reset(p0, pdot0, branch=c.branch)
            qpos = plant.data.qpos.copy()
            if self.half:
                mujoco.mj_integratePos(plant.model, qpos, plant.data.qvel, self.half)
            start.append((qpos, plant.data.qvel.copy(), float(plant.data.time)))
        self.start = start
        # One model per distinct plant (set_models when they differ). A run whose payload
        # changes gets its own platform mass: a per-simulation field of the batch when all
        # runs share one model, else its own model copy (the two are bit-identical).
        shared = all(p.model is model0 for p in plants)
        changes = any(j.config.payload_changes for j in jobs)
        self.models = [
            p.model if shared or not j.config.payload_changes else copy.copy(p.model)
            for j, p in zip(jobs, plants, strict=True)
        ]
        self.batch = mujoco.batch.Batch(model0, N, min(nthread, N), persistent=True)
        self.body_mass = self.body_inertia = None
        if not shared:
            self.batch.set_models(self.models)
        elif changes:
            self.body_mass = self.batch.expand("body_mass")
            self.body_inertia = self.batch.expand("body_inertia")
        b = self.batch
        self.qpos, self.qvel = b.bind("qpos"), b.bind("qvel")
        self.ctrl, self.time = b.bind("ctrl"), b.bind("time")
        self.qfrc, self.xfrc = b.bind("qfrc_applied"), b.bind("xfrc_applied")
        self.qacc, self.site_xpos = b.bind("qacc"), b.bind("site_xpos")
        self.sensordata = b.bind("sensordata")
        self.xpos, self.xquat = b.bind("xpos"), b.bind("xquat")
        self.warning = b.warning

        # References, shared by runs with the same trajectory, timing and branch.
        refs: dict[Hashable, tuple[Array, JointMotion, Array, JointMotion | None]] = {}
        holds: dict[Hashable, Array] = {}
        self.t: list[Array] = []
        self.ref: list[JointMotion] = []
        self.path: list[Array] = []
        self.hold: list[Array | None] = []
        for job, plant, n in zip(jobs, plants, self.n, strict=True):
            c = job.config
            geometry = plant.spec.params.geometry
            key = (hashable(job.trajectory), int(n), self.period, geometry, c.branch)
            if key not in refs:
                t = np.arange(n) * self.period
                ref = joint_reference(job.trajectory, t, geometry, c.branch)
                refs[key] = (t, ref, job.trajectory(t).p, None)
            t, ref, path, mid = refs[key]
            correction = None
            # ComputedTorque, and any controller with its own hold_corrections (such as
            # control.base_model's), gets the hold correction of its model.
            if c.hold_compensation and hasattr(job.controller, "hold_corrections"):
                if mid is None:
                    mid = joint_reference(job.trajectory, t + 0.5 * self.period, geometry, c.branch)
                    refs[key] = (t, ref, path, mid)
                ctrl = job.controller
                hkey = (key, ctrl.model if isinstance(ctrl, ComputedTorque) else id(ctrl))
                if hkey not in holds:
                    holds[hkey] = job.controller.hold_corrections(ref, mid)
                correction = holds[hkey]
            for arr in (t, ref.q, ref.qdot, ref.qddot, path):
                arr.setflags(write=False)
            self.t.append(t)
            self.ref.append(ref)
            self.path.append(path)
            self.hold.append(correction)
        # Stacks of the distinct references and hold corrections, (U, n_max, 3); a view of
        # the one reference when all runs share it.
        ref_ids: dict[int, int] = {}
        refs.clear()  # the half-period references were only needed for the holds
        self.ref_id = np.array([ref_ids.setdefault(id(r), len(ref_ids)) for r in self.ref])
        unique = {id(r): r for r in self.ref}.values()

        def stack(arrays: Sequence[Array]) -> Array:
            if len(arrays) == 1 and len(arrays[0]) == n_max:
                return arrays[0][None]
            out = np.zeros((len(arrays), n_max, 3))
            for u, a in enumerate(arrays):
                out[u, : len(a)] = a
            return out

        self.ref_stack = tuple(
            stack([getattr(r, name) for r in unique]) for name in ("q", "qdot", "qddot")
        )
        hold_ids: dict[int, int] = {}
        self.hold_id = np.array(
            [-1 if h is None else hold_ids.setdefault(id(h), len(hold_ids)) for h in self.hold]
        )
        held = {id(h): h for h in self.hold if h is not None}.values()
        self.hold_stack = stack(list(held)) if held else np.zeros((1, 1, 3))
        self.q0 = np.zeros((N, 3))
        self.ref_q0 = np.zeros((N, 3))

        # Controllers: ComputedTorque rows vectorised, any other Controller called per run.
        self.ct_rows = np.array(
            [i for i, j in enumerate(jobs) if isinstance(j.controller, ComputedTorque)],
            dtype=np.intp,
        )
        self.ct = ComputedTorqueBatch([jobs[i].controller for i in self.ct_rows])
        self.ct_pos = np.full(N, -1, dtype=np.intp)
        self.ct_pos[self.ct_rows] = np.arange(len(self.ct_rows))
        seen: set[int] = set()
        self.user: dict[int, Controller] = {}
        for i, job in enumerate(jobs):
            if i in set(self.ct_rows.tolist()):
                continue
            ctrl = job.controller
            if id(ctrl) in seen:  # own state per run
                ctrl = copy.deepcopy(ctrl)
            seen.add(id(ctrl))
            self.user[i] = ctrl
        self.has_hold = np.array([h is not None for h in self.hold])
        self.limit = np.array([p.torque_limit for p in plants])[:, None]

        # Buffers (runs, steps, ...); only what varies is stored per run.
        def buffer(*shape: int) -> Array:  # filled now, so memory does not grow while running
            return np.full((N, n_max, *shape), np.nan)

        self.q_buf, self.qdot_buf, self.qddot_buf = buffer(3), buffer(3), buffer(3)
        self.tau_buf, self.p_buf = buffer(3), buffer(3)
        # Commands: a ring of CHUNK steps, kept only where they differ from tau (_commands).
        self.cmd_ring = np.full((N, CHUNK, 3), np.nan)
        self.cmd_diff: list[list[tuple[IndexArray, Array]]] = [[] for _ in range(N)]
        self.closure_buf = buffer()
        variable_gains = [
            i for i, j in enumerate(jobs)
            if not (isinstance(j.controller, ComputedTorque) and j.controller.supervisor is None)
        ]  # fmt: skip
        self.gain_slot = np.full(N, -1, dtype=np.intp)
        self.gain_slot[variable_gains] = np.arange(len(variable_gains))
        self.gain_buf = np.full((len(variable_gains), n_max, 3, 3), np.nan)
        disturbed = [i for i, j in enumerate(jobs) if j.config.disturbances]
        self.dist_rows = np.array(disturbed, dtype=np.intp)
        # One timeline per distinct set of disturbances, shared by the runs that have it.
        sets: dict[Hashable, int] = {}
        self.dist_uid = np.full(N, -1, dtype=np.intp)
        for i in disturbed:
            dist_key = hashable(jobs[i].config.disturbances)
            self.dist_uid[i] = sets.setdefault(dist_key, len(sets))
        self.dist_sets = [jobs[int(np.flatnonzero(self.dist_uid == u)[0])].config.disturbances
                          for u in range(len(sets))]  # fmt: skip
        self.dist_rec = np.full((len(sets), n_max, 9), np.nan)
        self.pose_every = np.array(
            [max(1, round(1.0 / (j.config.display_rate * self.period))) for j in jobs]
        )
        n_pose = (self.n - 1) // self.pose_every + 1
        # float32, as the recording stores them: poses are for display.
        self.pose_buf = np.full((N, int(n_pose.max()), len(self.names), 7), np.nan, np.float32)
        self.signals: dict[int, dict[str, Array]] = {i: {} for i in self.user}

        # Faults, noise and disturbances per run.
        self.noisy = np.array([j.config.noise.active for j in jobs])
        self.q_bias = np.array([j.config.noise.q_bias for j in jobs], dtype=float).reshape(N, 3)
        self.qdot_bias = np.array([j.config.noise.qdot_bias for j in jobs], dtype=float).reshape(
            N, 3
        )
        self.q_std = np.array([j.config.noise.q_std for j in jobs], dtype=float)
        self.qdot_std = np.array([j.config.noise.qdot_std for j in jobs], dtype=float)
        self.rngs = [np.random.default_rng(j.config.seed) for j in jobs]
        self.payloads = [sorted(j.config.payload_changes, key=lambda c: c.time) for j in jobs]
        self.losses = [sorted(j.config.actuator_losses, key=lambda c: c.time) for j in jobs]
        self.alive = np.ones((N, 3))
        self.next_fault = self._next_fault()
        self.any_noise = bool(self.noisy.any())
        self.next_end = int(self.n.min())
        self.errored = False
        self.same_pose = bool(np.all(self.pose_every == self.pose_every[0]))
        self.plant_limit = self.limit[:, 0].copy()
        self.fused = bool(not self.user and self.ct.compiled)
        self.fused_failed: list[tuple[int, str]] = []
        self.joint_limit = np.array([j.config.limits.joint_error for j in jobs])
        self.closure_limit = np.array([j.config.limits.loop_closure for j in jobs])

        # Sensing and actuation beyond the ideal (plant.sensing, plant.actuation): the sensors,
        # ctrl per N.m of command, the drives' torque noise (N.m, its own generator per run so
        # that the sensor noise's draws stay as they were) and produced torque (N.m).
        self.sensors = Measurement(
            jobs, self.period, n_max, self.noisy, self.q_bias, self.qdot_bias, self.q_std,
            self.qdot_std,
        )  # fmt: skip
        self.ctrl_scale = np.array([p.ctrl_scale for p in plants])
        self.tn_std = np.array([p.spec.actuation.torque_noise for p in plants])
        self.tn_rows = np.flatnonzero(self.tn_std > 0)
        self.tn_rngs = {
            i: np.random.default_rng([jobs[i].config.seed, 1]) for i in self.tn_rows.tolist()
        }
        self.tnoise = np.zeros((N, CHUNK, 3))
        readouts = {None if p.torque_readout is None else tuple(p.torque_readout) for p in plants}
        produced = [i for i, p in enumerate(plants) if p.torque_readout is not None]
        self.torque_cols = (
            plants[produced[0]].torque_readout if produced and len(readouts) == 1 else None
        )
        self.prod_slot = np.full(N, -1, dtype=np.intp)
        self.prod_slot[produced] = np.arange(len(produced))
        self.prod_rows = np.array(produced, dtype=np.intp)
        self.prod_buf = np.full((len(produced), n_max if produced else 0, 3), np.nan)
        self.delayed = self._command_delay()
        self.k_now = 0  # the control step being taken (the loop sets it)

        # Indices of the live rows for the physics step, cached per set of live rows (_step).
        self._step_rows: IndexArray | None = None
        self._step_slots: IndexArray | None = None
        self._step_ids: NDArray[np.int32] | None = None
        self._d_rows = self._d_slots = self.dist_rows

        # Run state.
        self.count = np.zeros(N, dtype=np.intp)
        self.status = ["complete"] * N
        self.message = [""] * N

    def _reset(self) -> dict[int, str]:
        """Every run at its initial state (assembled by Plant.reset in __init__), controllers
        reset. Returns, per run whose user controller's reset() raised, why: that run stops
        at t = 0 (the others go on, as for a controller that raises during the run)."""
        b = self.batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        for i, (qpos, qvel, time) in enumerate(self.start):
            self.qpos[i], self.qvel[i], self.time[i] = qpos, qvel, time
        failed = {}
        for i, ctrl in self.user.items():
            try:
                ctrl.reset()
            except Exception as exc:  # a user's controller: keep the other runs going
                failed[i] = f"the controller's reset() raised {type(exc).__name__}: {exc}"
        self.ct.reset()
        if self.sensors.any:
            self.sensors.reset(
                np.array([q[self.qadr] - self.half * v[self.dadr] for q, v, _ in self.start]),
                np.array([v[self.dadr] for _, v, _ in self.start]),
            )
        b.forward()
        return failed

    def _command_delay(self) -> tuple[IndexArray, IndexArray, Array] | None:
        """(rows, delay in control periods, ring (rows, max delay + 1, 3) of past ctrl) of the
        runs whose drives delay the command, or None (see plant_step._delay_commands)."""
        steps = [
            delay_steps(p.spec.actuation.delay, self.period, "actuation.delay", "control period")
            for p in self.plants
        ]
        rows = [i for i, d in enumerate(steps) if d > 0]
        if not rows:
            return None
        delay = np.array([steps[i] for i in rows], dtype=np.intp)
        return np.array(rows, dtype=np.intp), delay, np.zeros((len(rows), delay.max() + 1, 3))

    def _next_fault(self) -> float:
        """Time (s) of the next pending payload change or actuator loss of any run."""
        pending = [c[0].time for c in self.payloads if c] + [c[0].time for c in self.losses if c]
        return min(pending, default=math.inf)

    def _stop(self, i: int, why: str, time: float) -> None:
        if self.status[i] != "complete" or not why:
            return
        self.status[i] = "diverged"
        self.message[i] = f"{self.jobs[i].name}: stopped at t = {time:.3f} s: {why}"
