"""One control step of a batch group's live rows, and the check that follows it.

Sense (q in rad, qdot in rad/s and p in m from the batch state, plus each run's seeded noise
and bias), control (the computed-torque law of Eq. 28, tau = M-hat(q) u + H-hat(q, qdot), for
the ComputedTorque rows in one vectorised call; any other Controller once per run, its output
checked by delta_sim.control.output; a controller that fails or returns a torque of the wrong
shape or type stops its own run only), apply (actuator losses, then the plant's
torque range, N.m), the plant's period (plant_step) and record (the step's signals into the
buffers, the poses at the display rate). Two paths, the same arithmetic: _numpy_step (numpy,
the only one that calls user controllers) and _fused_step (ComputedTorque rows only, one
compiled call, kernels.fused_step, which also checks the previous step). The check, per run:
finite state, MuJoCo warnings, loop closure (m) and the largest joint error |q_d - q| (rad)
against its DivergenceLimits; a run that fails is stopped with a message giving the measured
value.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from delta_sim._types import Array, BoolArray, IndexArray
from delta_sim.compiled import kernels
from delta_sim.control.output import check_output
from delta_sim.model.fastmodel import evaluate_many
from delta_sim.model.kinematics import JointMotion
from delta_sim.sim.plant_step import PlantStep

__all__ = ["ControlStep"]


def _beyond(value: float, limit: float) -> str:
    """value with as few digits (at least 3) as show that it is above limit: 1.0004, not 1."""
    for digits in range(3, 18):
        text = f"{value:.{digits}g}"
        if float(text) > limit:
            return text
    return repr(value)


class ControlStep(PlantStep):
    """A group's control step of the live rows (numpy or compiled) and its check."""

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
        sensors = self.sensors
        if sensors.any:
            sensors.measure_compiled(
                k, c, rows, self.qpos, self.qvel, self.qadr, self.dadr, noise, self.half
            )
        kernels.fused_step(
            check, rows, self.ct_pos[rows], k, c, self.qpos, self.qvel, self.qadr, self.dadr,
            self.padr, self.pdadr, self.half, self.noisy, self.q_bias, self.qdot_bias,
            self.q_std, self.qdot_std, noise, sensors.active, sensors.q_in, sensors.qdot_in,
            self.ref_id, *self.ref_stack, self.hold_id, self.hold_stack, self.period, *state,
            *tables, output_limit,
            self.alive, self.plant_limit, self.ctrl_scale, self.ctrl, closure,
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
            if self.half:
                q = q - self.half * qdot
            if self.sensors.active[i]:
                q, qdot = self.sensors.q_in[i].copy(), self.sensors.qdot_in[i].copy()
            elif self.noisy[i]:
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
        qpos, qvel = self.qpos[rows], self.qvel[rows]
        q = qpos[:, self.qadr]
        qdot = qvel[:, self.dadr]
        p = qpos[:, self.padr : self.padr + 3]
        if self.half:  # the Euler family's positions are half a step ahead (GroupState.half)
            q = q - self.half * qdot
            p = p - self.half * qvel[:, self.pdadr : self.pdadr + 3]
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
        if self.sensors.any:
            sensed = self.sensors.active[rows]
            if sensed.any():
                q_s, qdot_s = self.sensors.measure(
                    k, c, rows[sensed], q[sensed], qdot[sensed], noise
                )
                q_meas, qdot_meas = q_meas.copy(), qdot_meas.copy()
                q_meas[sensed], qdot_meas[sensed] = q_s, qdot_s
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
        applied = np.clip(tau * self.alive[rows], -limit, limit)  # what the actuators are told
        self.ctrl[rows] = applied * self.ctrl_scale[rows, None]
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
            hold = self.hold_id[i]
            extra = {} if hold < 0 else {"hold_correction": self.hold_stack[hold, k].copy()}
            try:
                raw = self.user[i](q[at].copy(), qdot[at].copy(), motion, self.period, **extra)
            except Exception as exc:  # a user's controller: keep the other runs going
                failed[int(at)] = f"the controller raised {type(exc).__name__}: {exc}"
                continue
            try:  # what it returned, checked before anything of it is used or recorded
                out = check_output(raw)
                self._signals(i, k, out.signals)
            except ValueError as exc:
                failed[int(at)] = f"its controller ({self._who(i)}) returned {exc}"
                continue
            tau[at] = out.tau
            command[at] = tau[at] if out.tau_command is None else out.tau_command
            if out.gains is not None:
                gains[at] = out.gains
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

    def _who(self, i: int) -> str:
        """The user controller of run i, for a message: its class and kind."""
        ctrl = self.user[i]
        try:
            kind = repr(ctrl.kind)
        except Exception as exc:  # a user's property
            kind = f"unknown ({type(exc).__name__})"
        return f"{type(ctrl).__name__}, kind {kind}"

    def _signals(self, i: int, k: int, signals: Mapping[str, Any]) -> None:
        """Record step k of run i's named signals (checked arrays, check_output); a signal's
        shape is fixed by its first step (ValueError, naming it, if it changes)."""
        store = self.signals[i]
        for name, value in signals.items():
            value = np.asarray(value, dtype=np.float64)
            if name not in store:
                store[name] = np.full((int(self.n[i]), *value.shape), np.nan)
            elif store[name].shape[1:] != value.shape:
                raise ValueError(
                    f"signal {name!r} of shape {value.shape} at step {k}; expected the shape "
                    f"of its first step, {store[name].shape[1:]}"
                )
            store[name][k] = value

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
