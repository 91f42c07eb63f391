"""The pick-and-place cycle Delta robots are bought for, as a platform reference.

The standard ("Adept") cycle: from the pick point up by `height`, across by `span`, down to the
place point, a dwell, and back the same way; N cycles. Vendors quote it as 25 mm up, 305 mm
across, 25 mm down (ABB IRB 360, Omron Quattro); this robot is smaller, but that span fits its
usable workspace along x (docs/pick_place.md).

Each straight piece (rise, traverse, descent) is a rest-to-rest 1-D motion computed by Ruckig
(time-optimal and jerk-limited under velocity, acceleration and jerk limits). Corners are blended
by overlapping the pieces: the traverse starts once the rise is within `blend` of the approach
height, the descent once the traverse is within `blend` of its end (and the rise is done), so the
path passes within `blend` of every corner. The platform motion is the sum of the pieces, each
an exact piecewise cubic (Ruckig's seven phases of constant jerk), so p, pdot, pddot and the jerk
are exact at any time, vectorised over t.

The limits are Cartesian norms: |pdot| <= max_speed, |pddot| <= max_acceleration, |jerk| <=
max_jerk. Where two pieces overlap (a blend) their vectors add, and two orthogonal vectors
each within limit / sqrt(2) sum to within the limit: so a blended cycle plans every piece with
per-axis limits limit / sqrt(2), an unblended one (nothing overlaps) with the full limits.
(Only a vertical and a horizontal piece ever overlap.) Each piece is then Ruckig's
time-optimal profile for its per-axis limits, and the cycle time never rises with a limit and
never falls with the span (each piece and trigger is monotone in them; it rises with the span
when the blend is at most half the height). A search of per-axis shares between 1/sqrt(2)
and 1 against the exact peaks was tried and dropped: it made the shipped cycle 5 % shorter,
but doubling the jerk limit could lengthen a cycle by 4 % (the feasible shares jump).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import ruckig
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model.trajectory import CartesianMotion

__all__ = [
    "CycleSchedule",
    "MotionLimits",
    "PickPlace",
    "RestToRest",
    "from_section",
    "rest_to_rest",
]

Vector3 = tuple[float, float, float]

_FLOOR = 1.0 / math.sqrt(2.0)  # per-axis share that keeps the norm of a sum of two within limit


@dataclass(frozen=True)
class MotionLimits:
    """Cartesian limits of the platform: speed (m/s), acceleration (m/s^2), jerk (m/s^3)."""

    max_speed: float
    max_acceleration: float
    max_jerk: float

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_acceleration", "max_jerk"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    def scaled(self, k: float) -> MotionLimits:
        """The same path k times faster: speed * k, acceleration * k^2, jerk * k^3."""
        return MotionLimits(self.max_speed * k, self.max_acceleration * k**2, self.max_jerk * k**3)


@dataclass(frozen=True)
class RestToRest:
    """A 1-D rest-to-rest motion from 0 to `distance` (m), starting at t0 (s): piecewise cubic.

    breaks (s, absolute, n + 1 increasing) bound n phases of constant jerk j (m/s^3); p, v, a
    are position (m), velocity (m/s) and acceleration (m/s^2) at the start of each phase.
    """

    breaks: Array
    p: Array
    v: Array
    a: Array
    j: Array

    @property
    def start(self) -> float:
        return float(self.breaks[0])

    @property
    def end(self) -> float:
        return float(self.breaks[-1])

    @property
    def distance(self) -> float:
        dt = self.breaks[-1] - self.breaks[-2]
        p, v, a, j = self.p[-1], self.v[-1], self.a[-1], self.j[-1]
        return float(p + v * dt + a * dt**2 / 2 + j * dt**3 / 6)

    def shifted(self, t0: float) -> RestToRest:
        """The same motion starting at t0 (s)."""
        return RestToRest(self.breaks - self.breaks[0] + t0, self.p, self.v, self.a, self.j)

    def evaluate(self, t: Array) -> tuple[Array, Array, Array, Array]:
        """Position, velocity, acceleration, jerk at times t (s): at rest at 0 before the
        start, at rest at distance after the end."""
        k = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.j) - 1)
        dt = np.clip(t, self.breaks[0], self.breaks[-1]) - self.breaks[k]
        p0, v0, a0, j = self.p[k], self.v[k], self.a[k], self.j[k]
        inside = (t >= self.breaks[0]) & (t < self.breaks[-1])
        pos = p0 + v0 * dt + a0 * dt**2 / 2 + j * dt**3 / 6
        vel = np.where(inside, v0 + a0 * dt + j * dt**2 / 2, 0.0)
        acc = np.where(inside, a0 + j * dt, 0.0)
        return pos, vel, acc, np.where(inside, j, 0.0)

    def time_at(self, position: float) -> float:
        """The first time (s) at which the motion reaches position (m), 0 <= position <=
        distance (the motion is monotone: its velocity never changes sign): the phase that
        crosses it, then bisection of that phase's cubic to 1e-13 s."""
        starts = [float(x) for x in self.breaks]
        for k in range(len(self.j)):
            p0, v0, a0, j = (float(x[k]) for x in (self.p, self.v, self.a, self.j))
            length = starts[k + 1] - starts[k]

            def at(dt: float, p0: float = p0, v0: float = v0, a0: float = a0,
                   j: float = j) -> float:  # fmt: skip
                return p0 + v0 * dt + a0 * dt * dt / 2 + j * dt**3 / 6

            if at(length) < position and k < len(self.j) - 1:
                continue
            lo, hi = 0.0, length
            while hi - lo > 1e-13:
                mid = 0.5 * (lo + hi)
                if at(mid) < position:
                    lo = mid
                else:
                    hi = mid
            return starts[k] + hi
        return self.end


def rest_to_rest(distance: float, speed: float, acceleration: float, jerk: float) -> RestToRest:
    """Ruckig's time-optimal jerk-limited motion from rest at 0 to rest at distance (m > 0)
    under |v| <= speed (m/s), |a| <= acceleration (m/s^2), |j| <= jerk (m/s^3), from t = 0."""
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [float(distance)]
    inp.max_velocity = [float(speed)]
    inp.max_acceleration = [float(acceleration)]
    inp.max_jerk = [float(jerk)]
    out = ruckig.Trajectory(1)
    result = ruckig.Ruckig(1).calculate(inp, out)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ValueError(
            f"Ruckig found no motion over {distance} m with limits {speed} m/s, "
            f"{acceleration} m/s^2, {jerk} m/s^3: {result}"
        )
    profile = out.profiles[0][0]
    durations = np.asarray(profile.t, dtype=float)
    keep = durations > 0.0
    breaks = np.concatenate([[0.0], np.cumsum(durations[keep])])
    return RestToRest(
        breaks=breaks,
        p=np.asarray(profile.p[:7], dtype=float)[keep],
        v=np.asarray(profile.v[:7], dtype=float)[keep],
        a=np.asarray(profile.a[:7], dtype=float)[keep],
        j=np.asarray(profile.j, dtype=float)[keep],
    )


@dataclass(frozen=True)
class CycleSchedule:
    """When the reference is where: the instants (s) it arrives at rest at the pick and place
    points and leaves them, which point each is (m), and the cycle time (s)."""

    arrivals: Array  # (n,) s, the reference at rest at its target from here
    departures: Array  # (n,) s, the reference leaves (the end of the dwell)
    targets: Array  # (n, 3) m
    is_pick: Array  # (n,) bool
    cycle_time: float  # s, one pick -> place -> pick cycle including both dwells
    cycles: int
    motion_start: float  # s, the first departure from the pick point
    motion_end: float  # s, the last arrival


@dataclass(frozen=True)
class PickPlace:
    """N pick-and-place cycles between pick = centre - span/2 u and place = centre + span/2 u,
    u = (cos heading, sin heading, 0), approach `height` above both (m, rad, s).

    The platform holds at the pick point until t_start, then: rise, traverse, descent (blended
    by `blend`), dwell at place, and back; after a dwell at the pick point the next cycle
    starts. After the last cycle it holds at the pick point. `limits` are Cartesian (module
    docstring); `scale` runs the same path scale times faster (MotionLimits.scaled).
    """

    centre: Vector3
    span: float
    limits: MotionLimits
    height: float = 0.025
    heading: float = 0.0
    blend: float = 0.0
    dwell: float = 0.0
    cycles: int = 1
    t_start: float = 0.0
    scale: float = 1.0
    _plan: _Plan = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        centre = tuple(float(v) for v in self.centre)
        if len(centre) != 3 or not all(math.isfinite(v) for v in centre):
            raise ValueError(f"centre must be three finite numbers, got {self.centre!r}")
        object.__setattr__(self, "centre", centre)
        for name in ("span", "height", "scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("blend", "dwell", "t_start"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        if not math.isfinite(self.heading):
            raise ValueError(f"heading must be finite, got {self.heading!r}")
        if self.blend > min(self.height, self.span / 2):
            raise ValueError(
                f"blend {self.blend} m must be at most the height {self.height} m and half the "
                f"span {self.span / 2} m"
            )
        if not (isinstance(self.cycles, int) and self.cycles >= 1):
            raise ValueError(f"cycles must be an integer >= 1, got {self.cycles!r}")
        object.__setattr__(self, "_plan", _plan(self))

    @property
    def direction(self) -> Array:
        return np.array([math.cos(self.heading), math.sin(self.heading), 0.0])

    @property
    def pick(self) -> Array:
        return np.asarray(self.centre) - 0.5 * self.span * self.direction

    @property
    def place(self) -> Array:
        return np.asarray(self.centre) + 0.5 * self.span * self.direction

    @property
    def corners(self) -> Array:
        """The four corners of the unblended path (m): above pick, above place."""
        up = np.array([0.0, 0.0, self.height])
        return np.array([self.pick + up, self.place + up])

    @property
    def schedule(self) -> CycleSchedule:
        return self._plan.schedule

    @property
    def axis_share(self) -> tuple[float, float, float]:
        """The per-axis share k of each limit (speed, acceleration, jerk) the pieces use:
        1 without a blend, 1/sqrt(2) with one (module docstring)."""
        return self._plan.share

    @property
    def end(self) -> float:
        """The time (s) the last cycle ends (the last arrival at pick plus its dwell)."""
        return float(self.schedule.departures[-1])

    def evaluate(self, t: ArrayLike) -> tuple[Array, Array, Array, Array]:
        """p (m), pdot (m/s), pddot (m/s^2), jerk (m/s^3) at times t (s), each (..., 3)."""
        return _evaluate(self._plan, self, np.asarray(t, dtype=float))

    def __call__(self, t: ArrayLike) -> CartesianMotion:
        p, v, a, _ = self.evaluate(t)
        return CartesianMotion(p=p, pdot=v, pddot=a)


@dataclass(frozen=True)
class _Plan:
    vertical: tuple[tuple[RestToRest, float], ...]  # (motion, sign): +1 up, -1 down
    horizontal: tuple[tuple[RestToRest, float], ...]  # +1 towards place, -1 back
    schedule: CycleSchedule
    share: tuple[float, float, float]
    vertical_table: RestToRest
    horizontal_table: RestToRest


def _axis_table(pieces: tuple[tuple[RestToRest, float], ...]) -> RestToRest:
    """One axis's pieces (which never overlap on one axis) as a single piecewise cubic: each
    piece's phases with its sign and the offset of the pieces before it, and phases of rest
    between them, before the first (from far back) and after the last; so evaluating the axis
    is one search over its phases, not one pass per piece."""
    breaks, p, v, a, j = [-1e9], [0.0], [0.0], [0.0], [0.0]
    offset = 0.0
    for motion, sign in sorted(pieces, key=lambda piece: piece[0].start):
        breaks += [float(x) for x in motion.breaks[:-1]]
        p += [offset + sign * float(x) for x in motion.p]
        v += [sign * float(x) for x in motion.v]
        a += [sign * float(x) for x in motion.a]
        j += [sign * float(x) for x in motion.j]
        offset += sign * motion.distance
        breaks.append(motion.end)  # rest until the next piece
        p.append(offset)
        v.append(0.0)
        a.append(0.0)
        j.append(0.0)
    breaks.append(1e12)
    return RestToRest(*(np.asarray(x, dtype=float) for x in (breaks, p, v, a, j)))


def _cubic(table: RestToRest, t: Array) -> tuple[Array, Array, Array, Array]:
    k = np.clip(np.searchsorted(table.breaks, t, side="right") - 1, 0, len(table.j) - 1)
    dt = t - table.breaks[k]
    p0, v0, a0, j = table.p[k], table.v[k], table.a[k], table.j[k]
    return (
        p0 + v0 * dt + a0 * dt**2 / 2 + j * dt**3 / 6,
        v0 + a0 * dt + j * dt**2 / 2,
        a0 + j * dt,
        j,
    )


def _evaluate(plan: _Plan, spec: PickPlace, t: Array) -> tuple[Array, Array, Array, Array]:
    z = _cubic(plan.vertical_table, t)
    s = _cubic(plan.horizontal_table, t)
    u = spec.direction
    up = np.array([0.0, 0.0, 1.0])
    base = spec.pick
    result = [
        s[k][..., None] * u + z[k][..., None] * up + (base if k == 0 else 0.0) for k in range(4)
    ]
    return result[0], result[1], result[2], result[3]


def _schedule(
    spec: PickPlace, share: tuple[float, float, float]
) -> tuple[_Plan, tuple[float, float, float]]:
    """The pieces and their timing for per-axis limits share * limits."""
    limits = spec.limits.scaled(spec.scale)
    speed, acc, jerk = (
        limits.max_speed * share[0],
        limits.max_acceleration * share[1],
        limits.max_jerk * share[2],
    )
    lift = rest_to_rest(spec.height, speed, acc, jerk)
    cross = rest_to_rest(spec.span, speed, acc, jerk)
    # Triggers: the traverse starts once the rise is within blend of the top; the descent once
    # the traverse is within blend of its end and the rise is done.
    lead_in = lift.time_at(spec.height - spec.blend) if spec.blend > 0 else lift.end
    lead_out = cross.time_at(spec.span - spec.blend) if spec.blend > 0 else cross.end
    vertical: list[tuple[RestToRest, float]] = []
    horizontal: list[tuple[RestToRest, float]] = []
    arrivals, departures, targets, is_pick = [], [], [], []
    t = spec.t_start
    first = t
    for _ in range(spec.cycles):
        for sign, target, picking in ((1.0, spec.place, False), (-1.0, spec.pick, True)):
            rise = lift.shifted(t)
            across = cross.shifted(t + lead_in)
            descent_start = max(across.start + lead_out, rise.end)
            descent = lift.shifted(descent_start)
            vertical += [(rise, 1.0), (descent, -1.0)]
            horizontal.append((across, sign))
            arrive = max(descent.end, across.end)
            arrivals.append(arrive)
            departures.append(arrive + spec.dwell)
            targets.append(target)
            is_pick.append(picking)
            t = arrive + spec.dwell
    schedule = CycleSchedule(
        arrivals=np.array(arrivals),
        departures=np.array(departures),
        targets=np.array(targets),
        is_pick=np.array(is_pick),
        cycle_time=(t - first) / spec.cycles,
        cycles=spec.cycles,
        motion_start=first,
        motion_end=float(arrivals[-1]),
    )
    plan = _Plan(tuple(vertical), tuple(horizontal), schedule, share,
                 _axis_table(tuple(vertical)), _axis_table(tuple(horizontal)))  # fmt: skip
    return plan, share


def _plan(spec: PickPlace) -> _Plan:
    """Each piece at its full limits without a blend (nothing overlaps); with one, at
    1/sqrt(2) of each limit (module docstring: the sum of two then stays within every limit,
    and the cycle is monotone in the limits and the span)."""
    share = (1.0, 1.0, 1.0) if spec.blend == 0 else (_FLOOR, _FLOOR, _FLOOR)
    return _schedule(spec, share)[0]


def from_section(section: Mapping[str, Any]) -> PickPlace:
    """The PickPlace a scenario's `trajectory:` section of kind pick_place describes (its keys
    as delta_sim.experiment.schema.PickPlaceTrajectory names them; kind and settle_tolerance
    are not the motion's and are ignored). ValueError naming a missing or bad field."""
    data = {k: v for k, v in section.items() if k not in ("kind", "settle_tolerance")}
    try:
        limits = MotionLimits(
            data.pop("max_speed"), data.pop("max_acceleration"), data.pop("max_jerk")
        )
        centre = tuple(data.pop("centre"))
    except KeyError as exc:
        raise ValueError(f"pick_place: {exc.args[0]} is missing") from None
    return PickPlace(centre=centre, limits=limits, **data)
