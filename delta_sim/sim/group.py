"""The batch group: runs of one timing and MuJoCo layout stepped together as one
mujoco.batch.Batch, from their set-up to their results (closed_loop groups the jobs and runs
one Group after another; see its docstring for the data flow).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from delta_sim._types import Array, BoolArray, IndexArray
from delta_sim.compiled import kernels
from delta_sim.control.computed_torque import (
    ComputedTorque,
    ComputedTorqueBatch,
    Controller,
    ControlOutput,
)
from delta_sim.model.fastmodel import evaluate_many
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.trajectory import joint_reference
from delta_sim.plant.disturbance import TARGETS
from delta_sim.plant.plant import Plant
from delta_sim.sim.config import RunJob, physics_substeps
from delta_sim.sim.initial import initial_state
from delta_sim.sim.result import RunResult

__all__ = ["Group"]


def _beyond(value: float, limit: float) -> str:
    """value with as few digits (at least 3) as show that it is above limit: 1.0004, not 1."""
    for digits in range(3, 18):
        text = f"{value:.{digits}g}"
        if float(text) > limit:
            return text
    return repr(value)


_CHUNK = 256
"""Control steps of noise and disturbance timeline drawn/evaluated at a time (bounded memory)."""


def _hashable(x: Any) -> Hashable:
    try:
        hash(x)
    except TypeError:
        return id(x)
    return x


class Group:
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
            start.append((plant.data.qpos.copy(), plant.data.qvel.copy(), float(plant.data.time)))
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
            key = (_hashable(job.trajectory), int(n), self.period, geometry, c.branch)
            if key not in refs:
                t = np.arange(n) * self.period
                ref = joint_reference(job.trajectory, t, geometry, c.branch)
                refs[key] = (t, ref, job.trajectory(t).p, None)
            t, ref, path, mid = refs[key]
            correction = None
            if c.hold_compensation and isinstance(job.controller, ComputedTorque):
                if mid is None:
                    mid = joint_reference(job.trajectory, t + 0.5 * self.period, geometry, c.branch)
                    refs[key] = (t, ref, path, mid)
                hkey = (key, job.controller.model)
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
        # Commands: a ring of _CHUNK steps, kept only where they differ from tau (_commands).
        self.cmd_ring = np.full((N, _CHUNK, 3), np.nan)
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
            dist_key = _hashable(jobs[i].config.disturbances)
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

        # Indices of the live rows for the physics step, cached per set of live rows (_step).
        self._step_rows: IndexArray | None = None
        self._step_slots: IndexArray | None = None
        self._step_ids: NDArray[np.int32] | None = None
        self._d_rows = self._d_slots = self.dist_rows

        # Run state.
        self.count = np.zeros(N, dtype=np.intp)
        self.status = ["complete"] * N
        self.message = [""] * N

    # --- set-up ---------------------------------------------------------------------------

    def _reset(self) -> None:
        """Every run at its initial state (assembled by Plant.reset in __init__), controllers
        reset."""
        b = self.batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        for i, (qpos, qvel, time) in enumerate(self.start):
            self.qpos[i], self.qvel[i], self.time[i] = qpos, qvel, time
        for ctrl in self.user.values():
            ctrl.reset()
        self.ct.reset()
        b.forward()

    def _disturbance_chunk(self, times: Array) -> Array:
        """Disturbances (distinct sets, len(times), 9) at the physics substep times (s),
        summed as disturbance.total_disturbance sums them."""
        out = np.zeros((len(self.dist_sets), len(times), 9))
        values: dict[Hashable, Array] = {}
        for slot, disturbances in enumerate(self.dist_sets):
            for d in disturbances:
                key = _hashable(d.profile)
                if key not in values:
                    profile = d.profile
                    values[key] = np.array([profile(t) for t in times.tolist()])
                start = 3 * TARGETS.index(d.target)
                out[slot, :, start : start + 3] += values[key][:, None] * np.asarray(
                    d.magnitude, dtype=float
                )
        return out

    # --- the loop -------------------------------------------------------------------------

    def run(self, progress: Callable[[int], None]) -> list[RunResult]:
        self._reset()
        N, n_sub = self.N, self.n_sub
        live = np.ones(N, dtype=bool)
        closure = self._check(np.arange(N), self.q0, self.ref_q0)[0]
        noise = np.zeros((N, _CHUNK, 6))
        dist = np.zeros((len(self.dist_sets), _CHUNK * n_sub, 9))
        dist_slot = self.dist_uid
        sim_time = 0.0
        done = 0
        n_max = int(self.n.max())
        rows = np.arange(N)
        changed = False
        # The compiled path checks a step at the start of the next one, in the same call as
        # the controllers (fewer calls between two physics steps: the batch's threads wait
        # for work only ~20 us before they sleep). pending: step `last` of rows is unchecked.
        pending, last = False, -1
        compacted = 0  # commands of steps before this are compacted (_commands)
        for k in range(n_max):
            if changed or k == self.next_end:
                if pending:
                    self._check_step(last, rows, closure, live)
                    pending = False
                live &= k < self.n
                rows = np.flatnonzero(live)
                self.next_end = int(self.n[live].min()) if len(rows) else n_max
                changed = False
                if not len(rows):
                    break
            c = k % _CHUNK
            if c == 0:
                if k:
                    self._commands(k - _CHUNK, _CHUNK)
                    compacted = k
                for i in np.flatnonzero(self.noisy & live).tolist():
                    m = min(_CHUNK, int(self.n[i]) - k)
                    noise[i, :m] = self.rngs[i].standard_normal((m, 6))
                if len(self.dist_rows):
                    m = min(_CHUNK, n_max - k) * n_sub
                    times = np.empty(m)
                    for j in range(m):
                        times[j] = sim_time
                        sim_time += self.dt
                    dist[:, :m] = self._disturbance_chunk(times)
                    # Recorded: each set at the control instants (its first substeps).
                    self.dist_rec[:, k : k + m // n_sub] = dist[:, :m:n_sub]
            if self.fused:
                stepped = self._fused_step(
                    k, c, rows, noise, closure, dist, dist_slot, pending, live
                )
                pending = False
                if self.fused_failed:
                    for i, why in self.fused_failed:
                        self._stop(i, why, self.period * k)
                        live[i] = False
                    self.fused_failed = []
                if stepped is not rows:
                    changed = True
                    rows = stepped
                done += len(rows)
                if not len(rows):
                    continue
                pending, last = True, k
                if self.errored:
                    changed |= self._check_step(k, rows, closure, live)
                    pending = False
            else:
                done += self._numpy_step(k, c, rows, noise, closure, dist, dist_slot, live)
                changed |= not live[rows].all()
                rows = rows[live[rows]]
                if not len(rows):
                    continue
                self.count[rows] = k + 1
                changed |= self._check_step(k, rows, closure, live)
            if (k + 1) % 100 == 0:
                progress(done)
        if pending:
            self._check_step(last, rows, closure, live)
        self._commands(compacted, min(_CHUNK, n_max - compacted))
        return [self._result(i) for i in range(N)]

    def _check_step(self, k: int, rows: IndexArray, closure: Array, live: BoolArray) -> bool:
        """Check step k of rows (just taken): closure updated; rows that must stop are stopped
        (at t_{k+1}) and marked not live. Returns whether any stopped."""
        q_d = self.ref_stack[0][self.ref_id[rows], k]
        now, error, code = self._check(rows, self.q_buf[rows, k], q_d)
        closure[rows] = now
        if not (code.any() or self.errored):
            return False
        self._stop_diverged(rows, now, error, code, self.period * (k + 1), live)
        self.errored = False
        return True

    def _stop_diverged(
        self, rows: IndexArray, now: Array, error: Array, code: IndexArray, time: float,
        live: BoolArray,
    ) -> None:  # fmt: skip
        """Stop (at time, s) and mark not live the rows that _check's results say must stop."""
        for i, why in self._diverged(rows, now, error, code):
            self._stop(i, why, time)
            live[i] = False

    def _commands(self, k0: int, m: int) -> None:
        """Keep the commands of steps k0 .. k0 + m - 1 (the ring's first m columns) where they
        differ from the applied torque bit for bit, then clear the ring. Commands equal the
        applied torque except under saturation or actuator loss, so storing only the others
        saves 24 bytes per run-step (58 MB of a 600 s, 4-run scenario)."""
        if m <= 0:
            return
        ring = self.cmd_ring[:, :m]
        tau = self.tau_buf[:, k0 : k0 + m]
        differs = (ring.view(np.int64) != tau.view(np.int64)).any(axis=2)
        for i in np.flatnonzero(differs.any(axis=1)).tolist():
            at = np.flatnonzero(differs[i])
            self.cmd_diff[i].append((k0 + at, ring[i, at].copy()))
        self.cmd_ring.fill(np.nan)

    def _poses(self, k: int, rows: IndexArray) -> None:
        if self.same_pose:
            if k % self.pose_every[0] == 0:
                j = k // self.pose_every[0]
                self.pose_buf[rows, j, :, :3] = self.xpos[rows, 1:]
                self.pose_buf[rows, j, :, 3:] = self.xquat[rows, 1:]
            return
        pose = rows[k % self.pose_every[rows] == 0]
        if len(pose):
            j = k // self.pose_every[pose]
            self.pose_buf[pose, j, :, :3] = self.xpos[pose, 1:]
            self.pose_buf[pose, j, :, 3:] = self.xquat[pose, 1:]

    def _fused_step(
        self, k: int, c: int, rows: IndexArray, noise: Array, closure: Array, dist: Array,
        dist_slot: IndexArray, check: bool, live: BoolArray,
    ) -> IndexArray:  # fmt: skip
        """Step k of ComputedTorque-only rows with the compiled kernels (see _numpy_step),
        after, when check, the check of step k - 1 of the same rows in the same compiled call.
        Returns the rows stepped: rows itself unless some stopped."""
        self._poses(k, rows)
        t_k = self.period * k
        if t_k + 1e-12 >= self.next_fault:
            self._faults(rows, t_k)
        R = len(rows)
        ok = np.empty(R, dtype=np.bool_)
        now, error, code = np.empty(R), np.empty(R), np.zeros(R, dtype=np.intp)
        state, (tables, output_limit) = self.ct.compiled_state()
        kernels.fused_step(
            check, rows, self.ct_pos[rows], k, c, self.qpos, self.qvel, self.qadr, self.dadr,
            self.padr, self.noisy, self.q_bias, self.qdot_bias, self.q_std, self.qdot_std,
            noise, self.ref_id, *self.ref_stack, self.hold_id, self.hold_stack, self.period,
            *state, *tables, output_limit, self.alive, self.plant_limit, self.ctrl, closure,
            self.q_buf, self.qdot_buf, self.tau_buf, self.cmd_ring, self.p_buf,
            self.closure_buf, self.gain_slot, self.gain_buf, self.count, self.site_xpos,
            self.warning, self.loop_sites, self.closure_limit, self.joint_limit, now, error,
            code, ok,
        )  # fmt: skip
        if not ok.all():
            if check and code.any():
                self._stop_diverged(rows, now, error, code, t_k, live)
            rows = self._fused_failures(k, c, rows, ok, code == 0, noise)
            if not len(rows):
                return rows
        self.qddot_buf[rows, k] = self._step(rows, c, dist, dist_slot)
        return rows

    def _fused_failures(
        self, k: int, c: int, rows: IndexArray, ok: BoolArray, checked: BoolArray, noise: Array
    ) -> IndexArray:
        """Rows that passed the check (checked) but whose model state was degenerate in the
        compiled step (not ok): stopped with the single-state model's verdict at the measured
        state. Returns the rows that go on."""
        for r in np.flatnonzero(~ok & checked).tolist():
            i = int(rows[r])
            q = self.qpos[i, self.qadr] + 0.0
            qdot = self.qvel[i, self.dadr] + 0.0
            if self.noisy[i]:
                q = q + self.q_bias[i] + self.q_std[i] * noise[i, c, :3]
                qdot = qdot + self.qdot_bias[i] + self.qdot_std[i] * noise[i, c, 3:]
            model = self.ct.models[self.ct_pos[i]]
            _, _, failures = evaluate_many([model], q[None], qdot[None])
            why = failures[0] if failures else "the model is singular there"
            self.fused_failed.append(
                (i, f"the controller's model failed at the measured state: {why}")
            )
        return rows[ok]

    def _numpy_step(
        self, k: int, c: int, rows: IndexArray, noise: Array, closure: Array, dist: Array,
        dist_slot: IndexArray, live: BoolArray,
    ) -> int:  # fmt: skip
        """Step k of the live rows with numpy and per-run calls of user controllers: sense,
        control, faults, physics, record. Marks rows whose controller failed as not live;
        returns the number of run-steps done."""
        qpos = self.qpos[rows]
        q = qpos[:, self.qadr]
        qdot = self.qvel[rows][:, self.dadr]
        p = qpos[:, self.padr : self.padr + 3]
        self._poses(k, rows)
        q_meas, qdot_meas = q, qdot
        if self.any_noise:
            noisy = self.noisy[rows]
            if noisy.any():
                r = rows[noisy]
                q_meas, qdot_meas = q.copy(), qdot.copy()
                q_meas[noisy] = q[noisy] + self.q_bias[r] + self.q_std[r, None] * noise[r, c, :3]
                qdot_meas[noisy] = (
                    qdot[noisy] + self.qdot_bias[r] + self.qdot_std[r, None] * noise[r, c, 3:]
                )
        tau, command, gains, failed = self._control(k, rows, q_meas, qdot_meas)
        t_k = self.period * k
        if failed:
            for at, why in failed.items():
                i = int(rows[at])
                self._stop(i, why, t_k)
                live[i] = False
            keep = np.array([at not in failed for at in range(len(rows))])
            rows, q, qdot, p = rows[keep], q[keep], qdot[keep], p[keep]
            tau, command, gains = tau[keep], command[keep], gains[keep]
            if not len(rows):
                return 0
        if t_k + 1e-12 >= self.next_fault:
            self._faults(rows, t_k)
        limit = self.limit[rows]
        applied = np.clip(tau * self.alive[rows], -limit, limit)  # what the actuators give
        self.ctrl[rows] = applied
        qddot = self._step(rows, c, dist, dist_slot)
        # Record step k: every signal at t_k.
        self.q_buf[rows, k], self.qdot_buf[rows, k], self.qddot_buf[rows, k] = q, qdot, qddot
        self.tau_buf[rows, k], self.cmd_ring[rows, c], self.p_buf[rows, k] = applied, command, p
        self.closure_buf[rows, k] = closure[rows]
        if len(self.gain_buf):
            slots = self.gain_slot[rows]
            has = slots >= 0
            if has.any():
                self.gain_buf[slots[has], k] = gains[has]
        return len(rows)

    def _check(self, rows: IndexArray, q: Array, q_d: Array) -> tuple[Array, Array, IndexArray]:
        """Loop closure (m), largest joint error (rad) and stop code of rows after a step (see
        kernels.check_runs); q the true angles and q_d the reference at the step's t_k."""
        if kernels.ENABLED:
            return kernels.check_runs(
                rows, self.qpos, self.qvel, self.site_xpos, self.warning, self.loop_sites, q,
                q_d, self.closure_limit, self.joint_limit,
            )  # fmt: skip
        qpos, qvel = self.qpos[rows], self.qvel[rows]
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        warned = self.warning[rows, :, 1].any(axis=1)
        x = self.site_xpos[rows]
        gap = x[:, self.loop_sites[:, 0]] - x[:, self.loop_sites[:, 1]]
        closure = np.sqrt((gap * gap).sum(axis=2).max(axis=1))
        error = np.max(np.abs(q_d - q), axis=1)
        code = np.select(
            [~finite, warned, closure > self.closure_limit[rows], error > self.joint_limit[rows]],
            [1, 2, 3, 4],
            0,
        )
        return closure, error, code

    def _control(
        self, k: int, rows: IndexArray, q: Array, qdot: Array
    ) -> tuple[Array, Array, Array, dict[int, str]]:
        """Torque (saturated by the controller), command and gains of the live rows."""
        pos = self.ct_pos[rows]
        if not self.user:  # every row a ComputedTorque: no per-run work at all
            return self._computed_torque(k, rows, pos, q, qdot)
        n = len(rows)
        tau, command = np.empty((n, 3)), np.empty((n, 3))
        gains = np.full((n, 3, 3), np.nan)
        failed: dict[int, str] = {}
        is_ct = pos >= 0
        if is_ct.any():
            ct_at = np.flatnonzero(is_ct)
            ct_out = self._computed_torque(k, rows[is_ct], pos[is_ct], q[is_ct], qdot[is_ct])
            tau[is_ct], command[is_ct], gains[is_ct] = ct_out[:3]
            failed = {int(ct_at[j]): why for j, why in ct_out[3].items()}
        for at in np.flatnonzero(~is_ct):
            i = int(rows[at])
            ref = self.ref[i]
            motion = JointMotion(q=ref.q[k], qdot=ref.qdot[k], qddot=ref.qddot[k])
            try:
                raw = self.user[i](q[at].copy(), qdot[at].copy(), motion, self.period)
                out = raw if isinstance(raw, ControlOutput) else ControlOutput(tau=raw)
                tau[at] = np.broadcast_to(np.asarray(out.tau, dtype=np.float64), (3,))
                command[at] = tau[at] if out.tau_command is None else out.tau_command
                if out.gains is not None:
                    gains[at] = out.gains
                self._signals(i, k, out.signals)
            except Exception as exc:  # a user's controller: keep the other runs going
                failed[int(at)] = f"the controller raised {type(exc).__name__}: {exc}"
                continue
            if not np.all(np.isfinite(tau[at])):
                failed[int(at)] = f"the controller returned a non-finite torque {tau[at]}"
        return tau, command, gains, failed

    def _computed_torque(
        self, k: int, rows: IndexArray, pos: IndexArray, q: Array, qdot: Array
    ) -> tuple[Array, Array, Array, dict[int, str]]:
        """The ComputedTorque rows in one vectorised (or compiled) call."""
        ref = self.ref_id[rows]
        q_d, qdot_d, qddot_d = (stack[ref, k] for stack in self.ref_stack)
        hold = None
        hold_id = self.hold_id[rows]
        if hold_id.max() >= 0:
            hold = self.hold_stack[hold_id, k] * (hold_id >= 0)[:, None]
        step = self.ct.step(
            pos, q, qdot, q_d, qdot_d, qddot_d, np.full(len(rows), self.period), hold
        )
        why = "the controller's model failed at the measured state"
        failed = {j: f"{why}: {exc}" for j, exc in step.failures.items()}
        return step.tau, step.command, step.gains, failed

    def _signals(self, i: int, k: int, signals: Any) -> None:
        store = self.signals[i]
        for name, value in dict(signals).items():
            value = np.asarray(value, dtype=float)
            if name not in store:
                store[name] = np.full((int(self.n[i]), *value.shape), np.nan)
            store[name][k] = value

    def _next_fault(self) -> float:
        """Time (s) of the next pending payload change or actuator loss of any run."""
        pending = [c[0].time for c in self.payloads if c] + [c[0].time for c in self.losses if c]
        return min(pending, default=math.inf)

    def _faults(self, rows: IndexArray, t_k: float) -> None:
        """Payload changes and actuator losses due at t_k (s)."""
        changed = False
        for i in rows.tolist():
            pending = self.payloads[i]
            while pending and pending[0].time <= t_k + 1e-12:
                self._set_payload(i, pending.pop(0).extra_kg)
                changed = True
            losses = self.losses[i]
            while losses and losses[0].time <= t_k + 1e-12:
                self.alive[i, losses.pop(0).joint - 1] = 0.0
        if changed and self.body_mass is None:
            self.batch.set_models(self.models)
        self.next_fault = self._next_fault()

    def _set_payload(self, i: int, extra_kg: float) -> None:
        """As Plant.set_payload_change, on run i's own model."""
        plant = self.plants[i]
        mass = plant._platform_mass + extra_kg
        if not mass > 0:
            raise ValueError(f"platform mass would become {mass} kg")
        inertia = plant._platform_inertia * mass / plant._platform_mass
        if self.body_mass is not None and self.body_inertia is not None:
            self.body_mass[i, self.platform] = mass
            self.body_inertia[i, self.platform] = inertia
        else:
            self.models[i].body_mass[self.platform] = mass
            self.models[i].body_inertia[self.platform] = inertia

    def _step(self, rows: IndexArray, c: int, dist: Array, dist_slot: IndexArray) -> Array:
        """One control period of the live rows: the substeps with their disturbances
        (dist_slot: each run's disturbance set, -1 none). Returns qddot at t_k (rad/s^2)."""
        if rows is not self._step_rows or dist_slot is not self._step_slots:
            # The live rows change rarely (a run ends or stops): index them once per change.
            self._step_rows, self._step_slots = rows, dist_slot
            self._step_ids = None if len(rows) == self.N else rows.astype(np.int32)
            if len(self.dist_rows):
                slots = dist_slot[rows]
                self._d_rows, self._d_slots = rows[slots >= 0], slots[slots >= 0]
            else:
                self._d_rows = self._d_slots = self.dist_rows
        ids, d_rows, d_slots = self._step_ids, self._d_rows, self._d_slots
        n_sub = self.n_sub
        if len(d_rows):
            self._disturb(d_rows, d_slots, dist, c * n_sub)
        qddot = None
        if self.rk4 and self.acc_readout is None:
            # RK4 leaves a later stage's acceleration in qacc: take it at t_k first
            self.batch.forward(ids)
            qddot = self.qacc[rows[:, None], self.dadr]
        if len(d_rows) and n_sub > 1:  # the disturbance may change within the period
            for j in range(n_sub):
                if j:
                    self._disturb(d_rows, d_slots, dist, c * n_sub + j)
                self._advance(ids, 1)
                if qddot is None:
                    qddot = self._first_qddot(rows)
        elif qddot is None and n_sub > 1:
            self._advance(ids, 1)
            qddot = self._first_qddot(rows)
            self._advance(ids, n_sub - 1)
        else:
            self._advance(ids, n_sub)
            if qddot is None:
                qddot = self._first_qddot(rows)
        assert qddot is not None  # every branch reads it after the first substep at the latest
        return qddot

    def _first_qddot(self, rows: IndexArray) -> Array:
        """qddot (rad/s^2) at the start of the substep just taken: from the acceleration
        sensors with RK4 (Plant.acc_readout), from qacc with the other integrators."""
        if self.acc_readout is not None:
            cols, divisors = self.acc_readout
            return self.sensordata[rows[:, None], cols] / divisors
        return self.qacc[rows[:, None], self.dadr]

    def _disturb(self, d_rows: IndexArray, d_slots: IndexArray, dist: Array, col: int) -> None:
        """Apply substep col of each disturbed row's set (dist (sets, substeps, 9)), as
        Plant.set_disturbance."""
        if kernels.ENABLED:
            kernels.apply_disturbances(
                d_rows, d_slots, dist, col, self.dadr, self.platform, self.qfrc, self.xfrc
            )
            return
        d = dist[d_slots, col]
        self.qfrc[d_rows[:, None], self.dadr] = d[:, :3]
        self.xfrc[d_rows, self.platform, :3] = d[:, 3:6]
        self.xfrc[d_rows, self.platform, 3:] = d[:, 6:]

    def _advance(self, ids: NDArray[np.int32] | None, nstep: int) -> None:
        try:
            self.batch.step(ids, nstep=nstep)
        except mujoco.batch.SimulationError as exc:
            for i in np.asarray(exc.ids).tolist():
                self._stop(i, f"MuJoCo error: {self.batch.error(i)}", float(self.time[i]))
            self.errored = True

    def _diverged(
        self, rows: IndexArray, closure: Array, error: Array, code: IndexArray
    ) -> list[tuple[int, str]]:
        """(run, why) of the rows that must stop after this step, from _check's results."""
        out: list[tuple[int, str]] = []
        for at in range(len(rows)):
            i = int(rows[at])
            if self.status[i] != "complete":  # stopped by a MuJoCo error during the step
                out.append((i, ""))
            elif code[at] == 1:
                out.append((i, "the state is not finite (NaN or inf)"))
            elif code[at] == 2:
                numbers = self.warning[i, :, 1]
                names = {
                    mujoco.mjtWarning(w).name: int(numbers[w]) for w in np.flatnonzero(numbers)
                }
                out.append((i, f"MuJoCo warning {names}"))
            elif code[at] == 3:
                limit = float(self.closure_limit[i])
                measured = _beyond(float(closure[at]), limit)
                out.append((i, f"loop-closure error {measured} m exceeds {limit} m"))
            elif code[at] == 4:
                limit = float(self.joint_limit[i])
                measured = _beyond(float(error[at]), limit)
                out.append((i, f"joint error {measured} rad exceeds {limit} rad"))
        return out

    def _stop(self, i: int, why: str, time: float) -> None:
        if self.status[i] != "complete" or not why:
            return
        self.status[i] = "diverged"
        self.message[i] = f"{self.jobs[i].name}: stopped at t = {time:.3f} s: {why}"

    def _result(self, i: int) -> RunResult:
        n = int(self.count[i])
        slot = self.gain_slot[i]
        if slot >= 0:
            gains = self.gain_buf[slot, :n]
        else:
            base = self.ct.base[self.ct_pos[i]].copy()
            base.setflags(write=False)
            gains = np.broadcast_to(base, (n, 3, 3))
        if self.dist_uid[i] >= 0:
            disturbance = self.dist_rec[self.dist_uid[i], :n]
        else:
            disturbance = np.broadcast_to(_ZERO9, (n, 9))
        tau = self.tau_buf[i, :n]
        if self.cmd_diff[i]:
            command = tau.copy()
            for at, values in self.cmd_diff[i]:
                command[at] = values
        else:  # equal to tau at every step: the same values, read-only
            command = tau.view()
            command.setflags(write=False)
        every = int(self.pose_every[i])
        m = (n - 1) // every + 1 if n else 0
        pose = self.pose_buf[i, :m]
        ref = self.ref[i]
        return RunResult(
            controller=self.jobs[i].name,
            t=self.t[i][:n],
            q=self.q_buf[i, :n],
            qdot=self.qdot_buf[i, :n],
            qddot=self.qddot_buf[i, :n],
            q_d=ref.q[:n],
            qdot_d=ref.qdot[:n],
            qddot_d=ref.qddot[:n],
            tau=tau,
            tau_command=command,
            gains=gains,
            disturbance=disturbance,
            p=self.p_buf[i, :n],
            p_d=self.path[i][:n],
            loop_closure=self.closure_buf[i, :n],
            pose_t=self.t[i][::every][:m],
            body_pos=pose[:, :, :3],
            body_quat=pose[:, :, 3:],
            body_names=self.names,
            n=n,
            status=self.status[i],  # type: ignore[arg-type]
            message=self.message[i],
            signals={name: v[:n] for name, v in self.signals.get(i, {}).items()},
        )


_ZERO9 = np.zeros(9)
_ZERO9.setflags(write=False)
