"""The plant's side of a batch group's control period: what the plant undergoes between two
control instants, for all live rows at once.

The faults due at t_k (a payload change in kg, on the platform's mass and inertia; an actuator
loss, a joint's torque zeroed from then on); the disturbances of each physics substep (joint
torque N.m, platform force N and torque N.m; each distinct set's timeline evaluated CHUNK
control steps at a time, summed as disturbance.total_disturbance sums them) written into
qfrc_applied and xfrc_applied; the n_sub = T / timestep physics substeps on the batch's thread
pool (a MuJoCo error stops its run only); and qddot at t_k (rad/s^2): with RK4 from the
acceleration sensors after the first substep where every plant has them (Plant.acc_readout),
else from qacc after an mj_forward before the step; with the other integrators from qacc after
the first substep. The disturbance write has a compiled kernel (kernels.apply_disturbances)
equal to its numpy code.
"""

from __future__ import annotations

from collections.abc import Hashable

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from delta_sim._types import Array, IndexArray
from delta_sim.compiled import kernels
from delta_sim.plant.disturbance import TARGETS
from delta_sim.sim.group_state import GroupState, hashable

__all__ = ["PlantStep"]


class PlantStep(GroupState):
    """A group's plant side of a control period: faults, disturbances, physics substeps."""

    def _disturbance_chunk(self, times: Array) -> Array:
        """Disturbances (distinct sets, len(times), 9) at the physics substep times (s),
        summed as disturbance.total_disturbance sums them."""
        out = np.zeros((len(self.dist_sets), len(times), 9))
        values: dict[Hashable, Array] = {}
        for slot, disturbances in enumerate(self.dist_sets):
            for d in disturbances:
                key = hashable(d.profile)
                if key not in values:
                    values[key] = d.profile.values(times)
                start = 3 * TARGETS.index(d.target)
                out[slot, :, start : start + 3] += values[key][:, None] * np.asarray(
                    d.magnitude, dtype=float
                )
        return out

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
        if self.delayed is not None:
            self._delay_commands(rows)
        noise = self._torque_noise(rows, c) if len(self.tn_rows) else None
        if len(d_rows):
            self._disturb(d_rows, d_slots, dist, c * n_sub, noise)
        qddot = None
        if self.rk4 and self.acc_readout is None:
            # RK4 leaves a later stage's acceleration in qacc: take it at t_k first
            self.batch.forward(ids)
            qddot = self.qacc[rows[:, None], self.dadr]
            self._produced(rows, c, noise)
        if len(d_rows) and n_sub > 1:  # the disturbance may change within the period
            for j in range(n_sub):
                if j:
                    self._disturb(d_rows, d_slots, dist, c * n_sub + j, noise)
                self._advance(ids, 1)
                if qddot is None:
                    qddot = self._first_qddot(rows, c, noise)
        elif qddot is None and n_sub > 1:
            self._advance(ids, 1)
            qddot = self._first_qddot(rows, c, noise)
            self._advance(ids, n_sub - 1)
        else:
            self._advance(ids, n_sub)
            if qddot is None:
                qddot = self._first_qddot(rows, c, noise)
        assert qddot is not None  # every branch reads it after the first substep at the latest
        return qddot

    def _delay_commands(self, rows: IndexArray) -> None:
        """The drives' command delay of d control periods: each delayed live row's ctrl (just
        set from its command at t_k) goes into its ring and ctrl becomes the one of t_{k-d};
        before t = 0 the drives held the first command."""
        assert self.delayed is not None
        delayed, delay, ring = self.delayed
        at = np.flatnonzero(np.isin(delayed, rows))
        if not len(at):
            return
        i, k, size = delayed[at], self.k_now, ring.shape[1]
        if k == 0:
            ring[at] = self.ctrl[i][:, None, :]
        ring[at, k % size] = self.ctrl[i]
        self.ctrl[i] = ring[at, (k - delay[at]) % size]

    def _torque_noise(self, rows: IndexArray, c: int) -> tuple[IndexArray, Array] | None:
        """(rows, torque N.m) of this period's drive torque noise of the live rows that have
        it, written into qfrc_applied at the actuated joints (rows with a disturbance get it
        added at each substep's write, _disturb)."""
        at = self.tn_rows[np.isin(self.tn_rows, rows)]
        if not len(at):
            return None
        torque = self.tn_std[at, None] * self.tnoise[at, c]
        self.qfrc[at[:, None], self.dadr] = torque
        return at, torque

    def _produced(self, rows: IndexArray, c: int, noise: tuple[IndexArray, Array] | None) -> None:
        """Record the torque the drives produce at t_k (N.m; sensors q1n_torque, computed at
        the start of a step) plus the torque noise, for the rows that have drives beyond the
        ideal."""
        if self.torque_cols is None:
            return
        at = self.prod_rows[np.isin(self.prod_rows, rows)]
        if not len(at):
            return
        torque = self.sensordata[at[:, None], self.torque_cols]
        if noise is not None:
            noisy, values = noise
            where = np.searchsorted(at, noisy)
            torque[where] += values
        self.prod_buf[self.prod_slot[at], self.k_now] = torque

    def _first_qddot(
        self, rows: IndexArray, c: int, noise: tuple[IndexArray, Array] | None
    ) -> Array:
        """qddot (rad/s^2) at the start of the substep just taken: from the acceleration
        sensors with RK4 (Plant.acc_readout), from qacc with the other integrators. Records
        the produced torque of the same instant (_produced)."""
        self._produced(rows, c, noise)
        if self.acc_readout is not None:
            cols, divisors = self.acc_readout
            return self.sensordata[rows[:, None], cols] / divisors
        return self.qacc[rows[:, None], self.dadr]

    def _disturb(
        self, d_rows: IndexArray, d_slots: IndexArray, dist: Array, col: int,
        noise: tuple[IndexArray, Array] | None = None,
    ) -> None:  # fmt: skip
        """Apply substep col of each disturbed row's set (dist (sets, substeps, 9)), as
        Plant.set_disturbance, plus the period's drive torque noise of the rows that have it."""
        if kernels.ENABLED:
            kernels.apply_disturbances(
                d_rows, d_slots, dist, col, self.dadr, self.platform, self.qfrc, self.xfrc
            )
        else:
            d = dist[d_slots, col]
            self.qfrc[d_rows[:, None], self.dadr] = d[:, :3]
            self.xfrc[d_rows, self.platform, :3] = d[:, 3:6]
            self.xfrc[d_rows, self.platform, 3:] = d[:, 6:]
        if noise is not None:
            noisy, values = noise
            both = np.isin(noisy, d_rows)
            if both.any():
                self.qfrc[noisy[both][:, None], self.dadr] += values[both]

    def _advance(self, ids: NDArray[np.int32] | None, nstep: int) -> None:
        try:
            self.batch.step(ids, nstep=nstep)
        except mujoco.batch.SimulationError as exc:
            for i in np.asarray(exc.ids).tolist():
                self._stop(i, f"MuJoCo error: {self.batch.error(i)}", float(self.time[i]))
            self.errored = True
