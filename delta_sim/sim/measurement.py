"""The joint sensors of a batch group's runs: what each controller is told at t_k.

For the runs whose sensing is not ideal (plant.sensing.Sensing: encoders, a velocity
estimator, a measurement delay), Measurement keeps, per run, the delay line of the true joint
state at the control instants (delay + 1 of them, a ring), the last measured position and the
low-pass filter's state, and turns the true q, qdot at t_k into q_meas, qdot_meas (rad,
rad/s) by plant.sensing's chain: the state `delay` periods earlier, plus bias and noise (the
run's SensorNoise, drawn as for an ideal sensor), rounded to whole encoder counts; the rate
exact (plus noise), by backward difference of the measured positions, or that difference
through the Butterworth low-pass (transposed direct form II, scipy.signal.lfilter's). Both
are kept for the run's result (q_meas, qdot_meas).

Two paths with the same arithmetic, bit for bit: numpy (measure) and the compiled
kernels.measure (measure_compiled, which writes into q_in and qdot_in for the compiled
control step). Runs with ideal sensing take neither: the control step adds their noise as
before, so their numbers are unchanged.

Before t = 0 each run is taken to have moved as it moves at t = 0 (reset): the delay line holds
q0 - j T qdot0 for the j-th past period, the previous measured position is that of period -1,
and the filter is at its steady state for the input qdot0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from delta_sim._types import Array, BoolArray, IndexArray
from delta_sim.compiled import kernels
from delta_sim.plant.sensing import delay_steps, lowpass, quantize
from delta_sim.sim.config import RunJob

__all__ = ["ESTIMATORS", "Measurement"]

ESTIMATORS = ("exact", "difference", "filtered")
"""Estimator codes (their index) of the compiled path."""


class Measurement:
    """The sensors of the runs of one batch group (see the module)."""

    def __init__(
        self, jobs: Sequence[RunJob], period: float, n_max: int, noisy: BoolArray,
        q_bias: Array, qdot_bias: Array, q_std: Array, qdot_std: Array,
    ) -> None:  # fmt: skip
        N = len(jobs)
        self.period = period
        sensing = [j.config.sensing for j in jobs]
        self.active = np.array([not s.ideal for s in sensing], dtype=np.bool_)
        self.any = bool(self.active.any())
        self.rows = np.flatnonzero(self.active)
        self.slot = np.full(N, -1, dtype=np.intp)
        self.slot[self.rows] = np.arange(len(self.rows))
        self.delay = np.array(
            [delay_steps(s.delay, period, "sensing.delay", "control period") for s in sensing],
            dtype=np.intp,
        )
        self.L = int(self.delay.max()) + 1 if N else 1
        self.res = np.array([s.resolution for s in sensing])
        self.est = np.array([ESTIMATORS.index(s.velocity.estimator) for s in sensing])
        self.b, self.a = np.zeros((N, 3)), np.zeros((N, 3))
        self.zi = np.zeros((N, 2))
        for i, s in enumerate(sensing):
            v = s.velocity
            if v.estimator == "filtered":
                from scipy import signal  # only where a filter is used: see sensing.lowpass

                assert v.cutoff_hz is not None
                self.b[i], self.a[i] = lowpass(v.order, v.cutoff_hz, period)
                zi = signal.lfilter_zi(self.b[i, : v.order + 1], self.a[i, : v.order + 1])
                self.zi[i, : len(zi)] = zi
        self.noisy, self.q_bias, self.qdot_bias = noisy, q_bias, qdot_bias
        self.q_std, self.qdot_std = q_std, qdot_std
        self.ring_q, self.ring_qd = np.zeros((N, self.L, 3)), np.zeros((N, self.L, 3))
        self.q_prev, self.z = np.zeros((N, 3)), np.zeros((N, 3, 2))
        self.q_in, self.qdot_in = np.zeros((N, 3)), np.zeros((N, 3))
        m = len(self.rows)
        self.q_buf = np.full((m, n_max if m else 0, 3), np.nan)
        self.qdot_buf = np.full((m, n_max if m else 0, 3), np.nan)

    def reset(self, q0: Array, qdot0: Array) -> None:
        """Fill the delay lines and estimators with each run's past (see the module) from the
        true initial joint state q0, qdot0 (N, 3)."""
        T = self.period
        for i in self.rows.tolist():
            for j in range(self.L):
                self.ring_q[i, (-j) % self.L] = q0[i] - j * T * qdot0[i]
                self.ring_qd[i, (-j) % self.L] = qdot0[i]
            before = q0[i] - (self.delay[i] + 1) * T * qdot0[i]
            if self.noisy[i]:
                before = before + self.q_bias[i]
            self.q_prev[i] = quantize(before, float(self.res[i]))
            self.z[i] = self.zi[i][None, :] * qdot0[i][:, None]

    def measure(
        self, k: int, c: int, rows: IndexArray, q: Array, qdot: Array, noise: Array
    ) -> tuple[Array, Array]:
        """q_meas, qdot_meas (len(rows), 3) of the sensed rows at step k from their true q,
        qdot at t_k (noise: the group's chunk, column c); recorded. numpy."""
        T, L = self.period, self.L
        at = k % L
        self.ring_q[rows, at], self.ring_qd[rows, at] = q, qdot
        src = (k - self.delay[rows]) % L
        qs, qds = self.ring_q[rows, src], self.ring_qd[rows, src]
        noisy = self.noisy[rows]
        if noisy.any():
            r = rows[noisy]
            qs[noisy] = qs[noisy] + self.q_bias[r] + self.q_std[r, None] * noise[r, c, :3]
            qds[noisy] = qds[noisy] + self.qdot_bias[r] + self.qdot_std[r, None] * noise[r, c, 3:]
        res = self.res[rows]
        counted = res > 0
        if counted.any():
            step = res[counted, None]
            qs[counted] = np.floor(qs[counted] / step + 0.5) * step
        est = self.est[rows]
        qdot_m = qds
        differ = est > 0
        if differ.any():
            r = rows[differ]
            x = (qs[differ] - self.q_prev[r]) / T
            out = x
            filtered = est[differ] == 2
            if filtered.any():
                f = r[filtered]
                xf = x[filtered]
                b, a, z = self.b[f], self.a[f], self.z[f]
                y = b[:, 0:1] * xf + z[:, :, 0]
                z0 = b[:, 1:2] * xf - a[:, 1:2] * y + z[:, :, 1]
                z1 = b[:, 2:3] * xf - a[:, 2:3] * y
                self.z[f, :, 0], self.z[f, :, 1] = z0, z1
                out = x.copy()
                out[filtered] = y
            qdot_m = qds.copy()
            qdot_m[differ] = out
        self.q_prev[rows] = qs
        slots = self.slot[rows]
        self.q_buf[slots, k], self.qdot_buf[slots, k] = qs, qdot_m
        return qs, qdot_m

    def measure_compiled(
        self, k: int, c: int, rows: IndexArray, qpos: Array, qvel: Array, qadr: IndexArray,
        dadr: IndexArray, noise: Array, half: float = 0.0,
    ) -> None:  # fmt: skip
        """As measure, for the sensed rows among rows, with the compiled kernel: reads the true
        state from the batch's qpos, qvel (the positions minus half times the rates, as the
        control step reads them) and writes q_in, qdot_in (N, 3) at those rows."""
        kernels.measure(
            rows, self.active, k, c, qpos, qvel, qadr, dadr, half, self.delay, self.ring_q,
            self.ring_qd, self.noisy, self.q_bias, self.qdot_bias, self.q_std, self.qdot_std,
            noise, self.res, self.est, self.period, self.q_prev, self.b, self.a, self.z,
            self.slot, self.q_in, self.qdot_in, self.q_buf, self.qdot_buf,
        )  # fmt: skip

    def result(self, i: int, n: int) -> tuple[Array | None, Array | None]:
        """Run i's recorded q_meas, qdot_meas (n, 3), or (None, None) for ideal sensing."""
        s = int(self.slot[i])
        if s < 0:
            return None, None
        return self.q_buf[s, :n], self.qdot_buf[s, :n]
