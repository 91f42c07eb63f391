"""The batch group's loop: the runs of one timing and MuJoCo layout stepped together, control
step after control step, until each reaches its duration or stops; then one RunResult each.

Group is the top of four layers (group_state.GroupState: the set-up; plant_step.PlantStep:
the plant's period; control_step.ControlStep: one control step and its check). run() draws
each run's noise and evaluates the disturbance timelines CHUNK control steps at a time
(bounded memory), takes the compiled path when every row is a ComputedTorque and the kernels
are compiled, else the numpy one, drops the rows that end or stop, and reports progress every
100 steps. The commands (N.m) are kept only where they differ from the applied torque
(_commands); _result hands back views of the buffers, the first n samples valid.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from delta_sim.sim.control_step import ControlStep
from delta_sim.sim.group_state import CHUNK
from delta_sim.sim.result import RunResult

__all__ = ["Group"]


class Group(ControlStep):
    """Runs of one timing and MuJoCo layout, stepped together as one mujoco.batch.Batch,
    from their set-up (GroupState) to their results (run)."""

    def run(self, progress: Callable[[int], None]) -> list[RunResult]:
        not_reset = self._reset()
        N, n_sub = self.N, self.n_sub
        live = np.ones(N, dtype=bool)
        for i, why in not_reset.items():
            self._stop(i, why, 0.0)
            live[i] = False
        closure = self._check(np.arange(N), self.q0, self.ref_q0)[0]
        noise = np.zeros((N, CHUNK, 6))
        dist = np.zeros((len(self.dist_sets), CHUNK * n_sub, 9))
        dist_slot = self.dist_uid
        sim_time = 0.0
        done = 0
        n_max = int(self.n.max())
        rows = np.flatnonzero(live)
        changed = bool(not_reset)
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
            c = k % CHUNK
            self.k_now = k
            if c == 0:
                if k:
                    self._commands(k - CHUNK, CHUNK)
                    compacted = k
                for i in np.flatnonzero(self.noisy & live).tolist():
                    m = min(CHUNK, int(self.n[i]) - k)
                    noise[i, :m] = self.rngs[i].standard_normal((m, 6))
                for i, rng in self.tn_rngs.items():
                    if live[i]:
                        m = min(CHUNK, int(self.n[i]) - k)
                        self.tnoise[i, :m] = rng.standard_normal((m, 3))
                if len(self.dist_rows):
                    m = min(CHUNK, n_max - k) * n_sub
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
        self._commands(compacted, min(CHUNK, n_max - compacted))
        return [self._result(i) for i in range(N)]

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
        q_meas, qdot_meas = self.sensors.result(i, n)
        p_slot = int(self.prod_slot[i])
        produced = self.prod_buf[p_slot, :n] if p_slot >= 0 else None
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
            q_meas=q_meas,
            qdot_meas=qdot_meas,
            tau_produced=produced,
        )


_ZERO9 = np.zeros(9)
_ZERO9.setflags(write=False)
