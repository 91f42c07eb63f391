"""The checks of a scenario against the robot, run before it is accepted.

The schema (delta_sim.experiment.schema) checks each field on its own; these checks need the
whole scenario and the robot's model. reference_problem follows the reference at every point
the run evaluates it (the control instants and, with hold compensation, the half-period
points): each must be reachable, away from the inverse and direct singularities by
singularity_margin, with finite velocity and acceleration; the initial point too. plant_problem
builds the MuJoCo plant and assembles it at the initial state, as the run does. Each returns
the first problem as a message naming the time and the point, or None.

The Scenario model's validator runs both, so a scenario that cannot be followed is never built;
check_reference (delta_sim.experiment.scenario) raises the same message as a ScenarioError for
a scenario built without validation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from delta_sim.experiment.schema import ControllerSpec, InitialSection
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.model.trajectory import CartesianMotion, Trajectory
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.config import RunConfig, payload_problem
from delta_sim.sim.initial import initial_state
from delta_sim.sim.limits import control_steps

__all__ = ["CHECK_CHUNK", "Checkable", "plant_problem", "reference_problem"]

CHECK_CHUNK = 100_000  # reference points checked per vectorised call (bounds its memory)


class Checkable(Protocol):
    """What the checks read of a scenario; delta_sim.experiment.scenario.Scenario is one.

    A protocol rather than that class: Scenario's own validator runs these checks, so this
    module cannot import it without an import cycle.
    """

    @property
    def duration(self) -> float: ...
    @property
    def control_rate(self) -> float: ...
    @property
    def hold_compensation(self) -> bool: ...
    @property
    def singularity_margin(self) -> float: ...
    @property
    def branch(self) -> Branch: ...
    @property
    def initial(self) -> InitialSection: ...
    @property
    def controllers(self) -> Sequence[ControllerSpec]: ...
    def plant_spec(self) -> PlantSpec: ...
    def reference(self) -> Trajectory: ...
    def run_config(self, spec: ControllerSpec | None = None) -> RunConfig: ...


def _reference_points(scenario: Checkable) -> tuple[np.ndarray, np.ndarray]:
    """Every time (s) at which the run evaluates the reference, and which ones are half-period
    points: the control instants k T of closed_loop.simulate and, with hold compensation, the
    points k T + T/2 (the last one is past the end of the run)."""
    period = 1.0 / scenario.control_rate
    n = control_steps(scenario.duration, scenario.control_rate)
    t = np.arange(n) * period
    if not scenario.hold_compensation:
        return t, np.zeros(n, dtype=bool)
    both = np.empty(2 * n)
    both[0::2], both[1::2] = t, t + 0.5 * period
    mid = np.zeros(2 * n, dtype=bool)
    mid[1::2] = True
    return both, mid


def _first_problem(
    scenario: Checkable,
    times: np.ndarray,
    points: np.ndarray,
    what: str,
    motion: CartesianMotion | None,
) -> tuple[int, str] | None:
    """(index, message) of the first point that cannot be followed, or None."""
    geometry = scenario.plant_spec().params.geometry
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        return k, f"{what} is not finite at t = {_time(times[k])} s"
    try:
        q = kinematics.actuated_angles(points, geometry, scenario.branch)
    except kinematics.UnreachableError:
        for k in range(len(times)):
            try:
                kinematics.actuated_angles(points[k], geometry, scenario.branch)
            except kinematics.UnreachableError as exc:
                reason = str(exc).split(": p = ")[0]
                return k, (
                    f"{what} leaves the workspace at t = {_time(times[k])} s, "
                    f"p = {_point(points[k])} m: {reason}"
                )
        raise
    s = kinematics.singularity(q, points, geometry)
    worst = np.minimum(s.inverse, s.direct)
    bad = np.flatnonzero(~(worst >= scenario.singularity_margin))
    if bad.size:
        k = int(bad[0])
        kind = "an inverse (B)" if s.inverse[k] < s.direct[k] else "a direct (A)"
        return k, (
            f"{what} comes near {kind} singularity at t = {_time(times[k])} s, "
            f"p = {_point(points[k])} m (measure {worst[k]:.3g} < singularity_margin "
            f"{scenario.singularity_margin})"
        )
    if motion is not None:
        # Away from both singularities J = B^-1 A is well conditioned, so the joint velocity
        # and acceleration are finite exactly when the platform's are.
        ok = np.isfinite(motion.pdot).all(axis=1) & np.isfinite(motion.pddot).all(axis=1)
        if not ok.all():
            k = int(np.argmin(ok))
            return k, f"{what} has no finite velocity or acceleration at t = {_time(times[k])} s"
    return None


def reference_problem(scenario: Checkable) -> str | None:
    """Why the run's reference cannot be followed, or None.

    Checks exactly the points the run evaluates (every control instant and, with hold
    compensation, every half-period point; see _reference_points), and the initial point
    (p(0) + initial.offset, or the assembly at q_d(0) + initial.joint_offset): each
    reachable, away from singularities by singularity_margin, with finite motion.
    Vectorised in chunks of CHECK_CHUNK points (about 4 us per point); MAX_CONTROL_STEPS
    (delta_sim.sim.limits) bounds the total.
    """
    reference = scenario.reference()
    geometry = scenario.plant_spec().params.geometry
    found: tuple[int, str] | None = None
    try:
        with np.errstate(all="ignore"):
            p0, _ = initial_state(
                scenario.initial.condition(), reference, geometry, scenario.branch
            )
    except kinematics.UnreachableError as exc:  # a joint offset (a Cartesian one never raises)
        with np.errstate(all="ignore"):
            start = reference(0.0).p.reshape(1, 3)
        if _first_problem(scenario, np.zeros(1), start, "the reference", None) is None:
            joint_offset = list(scenario.initial.joint_offset or ())
            return f"initial.joint_offset {joint_offset} rad has no assembly: {exc}"
        # else the reference itself is unreachable at t = 0: reported below with its point
    else:
        found = _first_problem(scenario, np.zeros(1), p0.reshape(1, 3), "the initial point", None)
    if found is not None:
        return found[1]
    times, mid = _reference_points(scenario)
    for begin in range(0, len(times), CHECK_CHUNK):
        chunk = times[begin : begin + CHECK_CHUNK]
        with np.errstate(all="ignore"):
            motion = reference(chunk)
        found = _first_problem(scenario, chunk, motion.p, "the reference", motion)
        if found is not None:
            k, problem = found
            if mid[begin + k]:
                problem += " (a half-period point, used by hold compensation)"
            return problem
    return None


def plant_problem(scenario: Checkable) -> str | None:
    """Why the MuJoCo plant cannot be built from the scenario's plant section or assembled at
    the initial state, or a payload change would leave its platform without mass, or None.
    Builds it as the run does (about 12 ms)."""
    try:
        plant = Plant(scenario.plant_spec())
        config = scenario.run_config(scenario.controllers[0])
        geometry = plant.spec.params.geometry
        p0, pdot0 = initial_state(config.initial, scenario.reference(), geometry, config.branch)
        with np.errstate(all="ignore"):
            plant.reset(p0, pdot0, branch=config.branch)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return (
            f"plant: MuJoCo cannot build or assemble the robot from these parameters "
            f"(geometry, masses, payload): {first.removeprefix('Error: ')}"
        )
    if bad := payload_problem(plant.platform_mass, config.payload_changes):
        return f"faults.payload_changes[{bad[0]}]: {bad[1]}"
    return None


def _time(t: float) -> str:
    """Milliseconds shown as 0.001 s steps, finer instants (half-period points) in full."""
    return f"{t:.3f}" if abs(t * 1000 - round(t * 1000)) < 1e-6 else f"{t:.6g}"


def _point(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in p) + ")"
