"""Figures of merit of a pick-and-place run: what a datasheet quotes and what a cycle costs.

From the recorded signals and the reference's schedule (delta_sim.model.pick_place.CycleSchedule)
alone, so `inspect` recomputes what `run` printed. The cycle time is the reference's (the run
holds it when the platform settles within every dwell: `settled`); the settling criterion is
ISO 9283 style: the platform within `tolerance` (m) of the pick or place point, from some
instant until the robot leaves it. Energy is the mechanical work of the drives without
recuperation, sum_i |tau_i qdot_i| integrated over the completed cycles.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from delta_sim._types import Array
from delta_sim.model.pick_place import CycleSchedule

__all__ = ["CycleMetrics", "CycleSpec", "cycle_metrics", "settling_time"]


@dataclass(frozen=True)
class CycleSpec:
    """What the cycle metrics need beside the signals: the reference's schedule, the accuracy
    asked at pick and place (m) and the drives' torque limit (N.m)."""

    schedule: CycleSchedule
    tolerance: float
    torque_limit: float


@dataclass(frozen=True)
class CycleMetrics:
    """Cycle time (s), picks per minute, cycles completed within the run; Cartesian error
    |p_d - p| along the path from the first departure to the last arrival (peak and RMS, m);
    the largest distance (m) from the pick / place point at the instants the reference arrives
    there; the longest settling time (s) after an arrival, None if some arrival does not
    settle within its dwell (then settled is False); the time (s) some joint's command was at
    or beyond the torque limit; the energy (J) per completed cycle."""

    cycle_time_s: float
    picks_per_minute: float
    cycles_completed: int
    path_error_max_m: float
    path_error_rms_m: float
    pick_error_m: float
    place_error_m: float
    settling_time_s: float | None
    settled: bool
    torque_limit_time_s: float
    energy_per_cycle_j: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def settling_time(t: Array, error: Array, arrival: float, leave: float, tol: float) -> float | None:
    """Time (s) from arrival until error (m, sampled at t) stays <= tol up to leave; None when
    the error exceeds tol at the last sample before leave (the point is left unsettled) or no
    sample lies in [arrival, leave].

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0.0, 1.0, 0.1)
    >>> e = np.array([5, 4, 3, 2, 0.5, 0.15, 0.1, 0.1, 0.1, 0.1]) * 1e-3
    >>> round(settling_time(t, e, 0.2, 0.9, 2e-4), 6)  # within 0.2 mm from t = 0.5 s
    0.3
    >>> settling_time(t, e, 0.0, 0.3, 2e-4) is None
    True
    """
    inside = (t >= arrival - 1e-9) & (t <= leave + 1e-9)
    idx = np.flatnonzero(inside)
    if idx.size == 0 or error[idx[-1]] > tol:
        return None
    above = idx[error[idx] > tol]
    if above.size == 0:
        return max(0.0, float(t[idx[0]] - arrival))
    return max(0.0, float(t[above[-1] + 1] - arrival))


def cycle_metrics(
    spec: CycleSpec, t: Array, p: Array, p_d: Array, tau: Array, tau_command: Array, qdot: Array
) -> CycleMetrics:
    """Cycle metrics of one run from its signals sampled at the control instants t (s):
    p, p_d platform position and reference (m), tau applied and tau_command commanded torque
    (N.m), qdot joint rates (rad/s), each (n, 3)."""
    s = spec.schedule
    end = float(t[-1]) if len(t) else -np.inf
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    done = s.departures <= end + 1e-9
    cycles_completed = int(np.count_nonzero(done[1::2]))
    moving = (t >= s.motion_start - 1e-9) & (t <= s.motion_end + 1e-9)
    path = np.linalg.norm(p_d[moving] - p[moving], axis=-1)
    pick_err, place_err, settle = 0.0, 0.0, []
    for k in np.flatnonzero(s.arrivals <= end + 1e-9):
        target, arrival = s.targets[k], float(s.arrivals[k])
        error = np.linalg.norm(p - target, axis=-1)
        at = int(np.clip(np.searchsorted(t, arrival - 1e-9), 0, len(t) - 1))
        if s.is_pick[k]:
            pick_err = max(pick_err, float(error[at]))
        else:
            place_err = max(place_err, float(error[at]))
        settle.append(
            settling_time(t, error, arrival, min(float(s.departures[k]), end), spec.tolerance)
        )
    times = [x for x in settle if x is not None]
    settled = bool(settle) and len(times) == len(settle)
    at_limit = np.any(np.abs(tau_command) >= spec.torque_limit, axis=-1)
    energy = 0.0
    if cycles_completed:
        stop = s.motion_start + cycles_completed * s.cycle_time
        window = (t >= s.motion_start - 1e-9) & (t <= stop + 1e-9)
        power = np.sum(np.abs(tau[window] * qdot[window]), axis=-1)
        energy = float(np.trapezoid(power, t[window])) / cycles_completed if power.size > 1 else 0.0
    return CycleMetrics(
        cycle_time_s=float(s.cycle_time),
        picks_per_minute=60.0 / float(s.cycle_time),
        cycles_completed=cycles_completed,
        path_error_max_m=float(path.max()) if path.size else 0.0,
        path_error_rms_m=float(np.sqrt(np.mean(path**2))) if path.size else 0.0,
        pick_error_m=pick_err,
        place_error_m=place_err,
        settling_time_s=max(times) if settled else None,
        settled=settled,
        torque_limit_time_s=float(np.count_nonzero(at_limit)) * period,
        energy_per_cycle_j=energy,
    )
