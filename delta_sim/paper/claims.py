"""Four claims about Table IV, computed from the paper's own error dynamics (Eqs. 34-35), so
that each is a number, not prose:

(a) the PD undisturbed row needs nearly equal initial errors on all three joints; a robot at
    rest at p(0) gives joint 2 none;
(b) with PD's K_P and K_D, no initial error and no stable K_I gives IAE_PID / IAE_PD near the
    paper's 0.17;
(c) a persistent error plus a step disturbance that keeps the disturbed ratio at the paper's
    0.85-0.95 leaves the undisturbed ratio far above 0.17;
(d) under 1 N.m at each joint the steady offset -K_P^-1 M^-1 d makes joint 2 the largest along
    Eq. 37 after 1.15 s, for either assembly branch.

(a)-(c) rest on the exact IAE of delta_sim.paper.error_dynamics (and its grid form for the
searches over gains, start directions and inputs); (d) on the analytic mass matrix M(q) of
delta_sim.model.dynamics along Eq. 37. The paper's figures come from delta_sim.paper.readings.
Units: IAE rad s, e rad, e' rad/s, w rad/s^2, torques N.m, forces N, times s; gains K_P 1/s^2,
K_D 1/s, K_I 1/s^3. `python -m delta_sim.paper` prints them (delta_sim.paper.report);
docs/table4.md explains them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import dynamics, kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.model.params import PAPER_PARAMS, RobotParams
from delta_sim.model.trajectory import joint_reference, paper_eq37
from delta_sim.paper.error_dynamics import (
    ErrorDynamics,
    StepInput,
    grid_iae,
    grid_states,
    linear_iae,
)
from delta_sim.paper.readings import DISTURBANCE_START, PAPER_TABLE4, j2_ratio, per_joint

__all__ = [
    "SHIPPED_GAINS",
    "ClaimA",
    "ClaimB",
    "ClaimC",
    "ClaimD",
    "RatioBound",
    "RatioPoint",
    "claim_a",
    "claim_b",
    "claim_c",
    "claim_d",
    "disturbance_pattern",
    "steady_offsets",
]


# --- claim (a): the PD undisturbed row ---------------------------------------------------------


@dataclass(frozen=True)
class ClaimA:
    """What the PD undisturbed row needs, and what a robot at rest at p(0) gives.

    offset_needed: the equal-rate start, e(0) per joint (rad) that gives the row on its own;
    rate_needed: the start on the path at rest e'(0) per joint (rad/s) that gives it on its own;
    spread: max/min of either (they are proportional to the row: one direction, no sign change);
    rest_rate_error: e'(0) = qdot_d(0) (rad/s) of a robot at rest at p(0), per branch;
    rest_iae: its PD IAE per joint (rad s), per branch; confirmed when joint 2's is below 1 %
    of the others'.
    """

    row: tuple[float, float, float]
    offset_needed: tuple[float, float, float]
    rate_needed: tuple[float, float, float]
    spread: float
    rest_rate_error: dict[str, tuple[float, float, float]]
    rest_iae: dict[str, tuple[float, float, float]]
    confirmed: bool


SHIPPED_GAINS = ErrorDynamics(kp=85.0, kd=2.0 * math.sqrt(85.0), ki=10.0)
"""K_P, K_D, K_I of the shipped scenarios (docs/control.md)."""


def _pd(dyn: ErrorDynamics) -> ErrorDynamics:
    return ErrorDynamics(kp=dyn.kp, kd=dyn.kd)


def claim_a(
    gains: ErrorDynamics = SHIPPED_GAINS,
    params: RobotParams = PAPER_PARAMS,
    horizon: float = 4.0,
) -> ClaimA:
    """Claim (a), computed: with PD's gains, IAE is linear in a one-signed start, so the row
    fixes the initial errors; a robot at rest at p(0) has e'(0) = qdot_d(0), and joint 2's is 0."""
    pd = _pd(gains)
    row = PAPER_TABLE4["pd"].iae_rad
    unit_offset = linear_iae(pd, horizon, e0=1.0)
    unit_rate = linear_iae(pd, horizon, edot0=1.0)
    offset = tuple(v / unit_offset for v in row)
    rate = tuple(v / unit_rate for v in row)
    rest_rate: dict[str, tuple[float, float, float]] = {}
    rest_iae: dict[str, tuple[float, float, float]] = {}
    ok = True
    for branch in ("out", "in"):
        qdot0 = joint_reference(paper_eq37(), 0.0, params.geometry, branch).qdot
        rest_rate[branch] = per_joint(qdot0)
        values = per_joint([linear_iae(pd, horizon, edot0=float(v)) for v in qdot0])
        rest_iae[branch] = values
        ok = ok and values[1] < 0.01 * min(values[0], values[2])
    return ClaimA(
        row=row,
        offset_needed=per_joint(offset),
        rate_needed=per_joint(rate),
        spread=max(row) / min(row),
        rest_rate_error=rest_rate,
        rest_iae=rest_iae,
        confirmed=ok,
    )


# --- claim (b): PID / PD from an initial error -----------------------------------------------


@dataclass(frozen=True)
class RatioPoint:
    """Where a searched ratio is lowest: gains, start direction, horizon and the ratio there,
    from the search grid and recomputed exactly (linear_iae)."""

    kp: float
    kd: float
    ki: float
    e0: float
    edot0: float
    horizon: float
    ratio_grid: float
    ratio_exact: float


@dataclass(frozen=True)
class ClaimB:
    """Lowest IAE_PID / IAE_PD over start directions (e0, e'0) and stable K_I (PID with PD's
    K_P, K_D and a zero integral at t = 0). shipped_*: at the shipped gains; any_*: over the
    K_P, damping-ratio grid; short: horizons 2-5 s, long: long_horizon. Confirmed when every
    floor is above twice the paper's 0.17."""

    paper_ratio: float
    shipped_short: RatioPoint
    shipped_long: RatioPoint
    any_short: RatioPoint
    any_long: RatioPoint
    confirmed: bool


def _paper_ratio(disturbed: bool) -> float:
    pd = "pd_disturbed" if disturbed else "pd"
    pid = "pid_disturbed" if disturbed else "pid"
    return sum(PAPER_TABLE4[pid].iae_rad) / sum(PAPER_TABLE4[pd].iae_rad)


def _start_iae(dyn: ErrorDynamics, starts: Array, h: float, n: int) -> Array:
    """Running IAE (n + 1, N) from each start (e0, e'0) = starts[:, j], by superposition of
    the responses to e0 = 1 and e'0 = 1 on a grid of spacing h."""
    xa = grid_states(dyn, np.array([0.0, 1.0, 0.0, 1.0]), h, n)
    xb = grid_states(dyn, np.array([0.0, 0.0, 1.0, 1.0]), h, n)
    z = xa[:, :1] * starts[0] + xb[:, :1] * starts[1]
    e = xa[:, 1:2] * starts[0] + xb[:, 1:2] * starts[1]
    return grid_iae(e, z, h)


def _stable_ki(kp: float, kd: float, n: int) -> Array:
    """n integral gains spread log-uniformly over the stable range (0, K_P K_D) (1/s^3)."""
    return np.geomspace(1e-3 * kp * kd / 100.0, 0.99 * kp * kd, n)


def _ratio_floor(
    kp: float, kd: float, horizons: Sequence[float], n_dirs: int, n_ki: int, h: float
) -> RatioPoint:
    angles = np.linspace(0.0, math.pi, n_dirs, endpoint=False)
    starts = np.stack([np.cos(angles), math.sqrt(kp) * np.sin(angles)])
    n = math.ceil(max(horizons) / h)
    pd = _start_iae(ErrorDynamics(kp, kd), starts, h, n)
    best: tuple[float, float, int, float] = (math.inf, 0.0, 0, 0.0)
    for ki in _stable_ki(kp, kd, n_ki):
        pid = _start_iae(ErrorDynamics(kp, kd, float(ki)), starts, h, n)
        for horizon in horizons:
            k = round(horizon / h)
            ratio = pid[k] / pd[k]
            j = int(np.argmin(ratio))
            if ratio[j] < best[0]:
                best = (float(ratio[j]), float(ki), j, float(horizon))
    ratio, ki, j, horizon = best
    e0, edot0 = float(starts[0, j]), float(starts[1, j])
    exact = linear_iae(ErrorDynamics(kp, kd, ki), horizon, e0, edot0) / linear_iae(
        ErrorDynamics(kp, kd), horizon, e0, edot0
    )
    return RatioPoint(kp, kd, ki, e0, edot0, horizon, ratio, exact)


def claim_b(
    gains: ErrorDynamics = SHIPPED_GAINS,
    kp_grid: Sequence[float] = (10.0, 85.0, 250.0),
    zeta_grid: Sequence[float] = (1.0, 4.0, 8.0),
    short: Sequence[float] = (2.0, 3.0, 4.0, 5.0),
    long_horizon: float = 60.0,
    n_dirs: int = 90,
    n_ki: int = 30,
) -> ClaimB:
    """Claim (b), computed: the lowest IAE_PID / IAE_PD an initial error can give, searched over
    start directions and stable K_I, at the shipped gains and over a grid of K_P and damping
    ratios zeta (K_D = 2 zeta sqrt(K_P))."""
    shipped = (gains.kp, gains.kd)
    pairs = [shipped] + [(kp, 2.0 * z * math.sqrt(kp)) for kp in kp_grid for z in zeta_grid]
    short_pts = [_ratio_floor(kp, kd, short, n_dirs, n_ki, 4e-3) for kp, kd in pairs]
    long_pts = [_ratio_floor(kp, kd, (long_horizon,), n_dirs, n_ki, 0.02) for kp, kd in pairs]
    any_short = min(short_pts, key=lambda r: r.ratio_exact)
    any_long = min(long_pts, key=lambda r: r.ratio_exact)
    paper = _paper_ratio(disturbed=False)
    return ClaimB(
        paper_ratio=paper,
        shipped_short=short_pts[0],
        shipped_long=long_pts[0],
        any_short=any_short,
        any_long=any_long,
        confirmed=min(any_short.ratio_exact, any_long.ratio_exact) > 2.0 * paper,
    )


# --- claim (c): a persistent error plus the step disturbance ---------------------------------


@dataclass(frozen=True)
class RatioBound:
    """Lowest undisturbed IAE_PID / IAE_PD found with the disturbed ratio inside the band, for
    one set of conditions: gains, the persistent input as a fraction rho of the step, and the
    disturbed ratio and PD undisturbed / disturbed IAE there."""

    kp: float
    kd: float
    ki: float
    rho: float
    undisturbed_ratio: float
    disturbed_ratio: float
    pd_size_ratio: float


@dataclass(frozen=True)
class ClaimC:
    """Claim (c): a persistent input w0 from t = 0 (a model error: PD keeps an offset, PID
    removes it) plus the step w1 from 1.15 s, zero initial error, horizon 4 s. consistent: the
    PD undisturbed / disturbed IAE within 25 % of the paper's 0.054 (so the persistent error has
    the table's size); unconstrained: any rho. Confirmed when the consistent bound is above twice
    the paper's 0.17."""

    paper_undisturbed: float
    band: tuple[float, float]
    paper_size_ratio: float
    consistent: RatioBound
    unconstrained: RatioBound
    confirmed: bool


def _input_iae(
    dyn: ErrorDynamics, rho: Array, h: float, n: int, start: float
) -> tuple[Array, Array]:
    """IAE over n h of the unit persistent input alone, and of rho x it plus the unit step from
    start, for every rho (superposition on the grid)."""
    zero = np.array([0.0, 0.0, 0.0, 1.0])
    a = grid_states(dyn, zero, h, n, [StepInput(1.0, 0.0)])
    b = grid_states(dyn, zero, h, n, [StepInput(1.0, start)])
    alone = grid_iae(a[:, 1], a[:, 0], h)[-1]
    both = grid_iae(a[:, 1:2] * rho + b[:, 1:2], a[:, :1] * rho + b[:, :1], h)[-1]
    return alone, both


def claim_c(
    gains: ErrorDynamics = SHIPPED_GAINS,
    kp_grid: Sequence[float] = (10.0, 85.0, 250.0),
    zeta_grid: Sequence[float] = (1.0, 4.0, 8.0),
    band: tuple[float, float] = (0.85, 0.95),
    horizon: float = 4.0,
    n_ki: int = 40,
) -> ClaimC:
    """Claim (c), computed on a grid of K_P, damping ratio, stable K_I and rho = w0 / w1."""
    h = 5e-3  # s; 1.15 s and the horizon fall on the grid
    n = round(horizon / h)
    size_target = sum(PAPER_TABLE4["pd"].iae_rad) / sum(PAPER_TABLE4["pd_disturbed"].iae_rad)
    mags = np.geomspace(1e-3, 2.0, 160)
    rho = np.concatenate([-mags[::-1], mags])
    start = DISTURBANCE_START
    best: dict[str, RatioBound | None] = {"consistent": None, "unconstrained": None}
    pairs = [(gains.kp, gains.kd)]
    pairs += [(kp, 2.0 * z * math.sqrt(kp)) for kp in kp_grid for z in zeta_grid]
    for kp, kd in pairs:
        pd_alone, pd_both = _input_iae(ErrorDynamics(kp, kd), rho, h, n, start)
        size = np.abs(rho) * pd_alone / pd_both
        sized = np.abs(size / size_target - 1.0) <= 0.25
        for ki in _stable_ki(kp, kd, n_ki):
            pid_alone, pid_both = _input_iae(ErrorDynamics(kp, kd, float(ki)), rho, h, n, start)
            undisturbed = float(pid_alone / pd_alone)
            disturbed = pid_both / pd_both
            inside = (disturbed >= band[0]) & (disturbed <= band[1])
            for key, mask in (("consistent", inside & sized), ("unconstrained", inside)):
                current = best[key]
                if mask.any() and (current is None or undisturbed < current.undisturbed_ratio):
                    j = int(np.flatnonzero(mask)[np.argmin(np.abs(disturbed[mask] - 0.9))])
                    best[key] = RatioBound(
                        kp, kd, float(ki), float(rho[j]), undisturbed, float(disturbed[j]),
                        float(size[j]),
                    )  # fmt: skip
    consistent, unconstrained = best["consistent"], best["unconstrained"]
    if consistent is None or unconstrained is None:
        raise ValueError("no gains on the grid keep the disturbed ratio inside the band")
    paper = _paper_ratio(disturbed=False)
    return ClaimC(
        paper_undisturbed=paper,
        band=band,
        paper_size_ratio=size_target,
        consistent=consistent,
        unconstrained=unconstrained,
        confirmed=consistent.undisturbed_ratio > 2.0 * paper,
    )


# --- claim (d): the joint pattern under 1 N.m at each joint -----------------------------------


@dataclass(frozen=True)
class ClaimD:
    """Mean |(M^-1 d)_i| (rad/s^2) along Eq. 37 from 1.15 s to the horizon for d = 1 N.m at each
    joint, per branch; the steady offset of Eq. 34 is -K_P^-1 M^-1 d, so this is the disturbed
    PD error pattern. j2_ratio: joint 2 over the mean of joints 1 and 3 (paper: 0.833).
    readings: the same ratio for other disturbance readings (single joints, platform forces),
    branch 'out'. offset_iae: the disturbed PD IAE (rad s) the steady offset predicts at the
    shipped K_P when M is taken at the offset state itself (e = -K_P^-1 M(q_d - e)^-1 d, a
    fixed point; None where it leaves the workspace), and its j2 ratio. Confirmed when joint 2
    is the largest for both branches."""

    mean_accel: dict[str, tuple[float, float, float]]
    j2_ratio: dict[str, float]
    offset_iae: dict[str, tuple[float, float, float] | None]
    offset_j2_ratio: dict[str, float | None]
    paper_j2_ratio: float
    readings: dict[str, float]
    confirmed: bool


def disturbance_pattern(
    generalized: Array,
    params: RobotParams = PAPER_PARAMS,
    branch: Branch = "out",
    start: float = DISTURBANCE_START,
    horizon: float = 4.0,
) -> tuple[float, float, float]:
    """Mean |(M(q_d)^-1 tau)_i| (rad/s^2) along Eq. 37 over [start, horizon]: K_P times the mean
    steady PD offset of each joint. tau (N.m) is (3,) for a constant joint torque or (n, 3) on
    the 1 ms grid of that interval (a platform force mapped to the joints)."""
    t = np.arange(start, horizon + 1e-12, 1e-3)
    ref = joint_reference(paper_eq37(), t, params.geometry, branch)
    mass = dynamics.mass_matrix(ref.q, params)
    tau = np.broadcast_to(np.asarray(generalized, dtype=float), (len(t), 3))
    accel = np.linalg.solve(mass, tau[..., None])[..., 0]
    return per_joint(np.mean(np.abs(accel), axis=0))


def steady_offsets(
    torque: ArrayLike,
    kp: float,
    params: RobotParams = PAPER_PARAMS,
    branch: Branch = "out",
    t: Array | None = None,
) -> Array | None:
    """Steady error e(t) (rad), shape (n, 3), of Eq. 34 under a constant joint torque (N.m)
    along Eq. 37 at times t (s; default 1.15-4 s every 10 ms): the fixed point
    e = -K_P^-1 M(q_d - e)^-1 torque, by damped iteration. None if no fixed point is found in
    the workspace (the offset pushes the robot out of it)."""
    t = np.arange(DISTURBANCE_START, 4.0 + 1e-12, 0.01) if t is None else np.asarray(t)
    q_d = joint_reference(paper_eq37(), t, params.geometry, branch).q
    rhs = np.broadcast_to(np.asarray(torque, dtype=float), q_d.shape)[..., None]
    e = np.zeros_like(q_d)
    try:
        for _ in range(400):
            target = -np.linalg.solve(dynamics.mass_matrix(q_d - e, params), rhs)[..., 0] / kp
            if np.max(np.abs(target - e)) < 1e-12:
                return target
            e = e + 0.3 * (target - e)
    except kinematics.UnreachableError:
        return None
    return None


def _platform_force_torques(force: Sequence[float], params: RobotParams, branch: Branch) -> Array:
    """Joint torques equivalent to a platform force f (N): J^-T f (virtual work, Eq. 20)."""
    t = np.arange(DISTURBANCE_START, 4.0 + 1e-12, 1e-3)
    ref = joint_reference(paper_eq37(), t, params.geometry, branch)
    p = paper_eq37()(t).p
    jac = kinematics.jacobian(ref.q, p, params.geometry)
    return np.linalg.solve(
        np.swapaxes(jac, -1, -2), np.broadcast_to(force, (len(t), 3))[..., None]
    )[..., 0]


def claim_d(params: RobotParams = PAPER_PARAMS, horizon: float = 4.0) -> ClaimD:
    """Claim (d), computed from the analytic M(q) along Eq. 37 for both assembly branches."""
    mean_accel = {
        b: disturbance_pattern(np.ones(3), params, b, horizon=horizon) for b in ("out", "in")
    }
    ratios = {b: j2_ratio(v) for b, v in mean_accel.items()}
    readings: dict[str, float] = {}
    for k in range(3):
        unit = np.zeros(3)
        unit[k] = 1.0
        readings[f"joint {k + 1} only"] = j2_ratio(disturbance_pattern(unit, params, "out"))
    for name, force in (("platform force -z", (0, 0, -1.0)), ("platform force +x", (1.0, 0, 0)),
                        ("platform force +y", (0, 1.0, 0))):  # fmt: skip
        tau = _platform_force_torques(force, params, "out")
        readings[name] = j2_ratio(disturbance_pattern(tau, params, "out"))
    offset_iae: dict[str, tuple[float, float, float] | None] = {}
    for b in ("out", "in"):
        t = np.arange(DISTURBANCE_START, horizon + 1e-12, 0.01)
        e = steady_offsets(np.ones(3), SHIPPED_GAINS.kp, params, b, t)
        span = horizon - DISTURBANCE_START
        offset_iae[b] = None if e is None else per_joint(np.mean(np.abs(e), 0) * span)
    largest = all(v[1] > max(v[0], v[2]) for v in mean_accel.values())
    paper = PAPER_TABLE4["pd_disturbed"].iae_rad
    return ClaimD(
        mean_accel=mean_accel,
        j2_ratio=ratios,
        offset_iae=offset_iae,
        offset_j2_ratio={b: None if v is None else j2_ratio(v) for b, v in offset_iae.items()},
        paper_j2_ratio=j2_ratio(paper),
        readings=readings,
        confirmed=largest,
    )
