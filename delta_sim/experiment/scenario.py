"""Scenario files: one YAML file describes one experiment, validated when it is loaded.

The schema is pydantic (unknown keys are errors); a bad file raises ScenarioError whose message
names the file, the field path, the bad value and what is allowed. After the schema, the
trajectory is checked against the robot: a reference that leaves the workspace or comes near a
singularity is rejected before anything runs, with the first bad time and point.

All quantities are SI: m, rad, s, kg, N, N.m; gains in 1/s^2 (kp), 1/s^3 (ki), 1/s (kd).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    Field,
    ModelWrapValidatorHandler,
    ValidationError,
    field_validator,
    model_validator,
)

from delta_sim.control.computed_torque import (
    ComputedTorque,
    Controller,
    FuzzySupervisor,
    GainBounds,
)
from delta_sim.control.fuzzy import FuzzySystem
from delta_sim.experiment.messages import MAX_ERRORS, depth_problem, error_lines
from delta_sim.experiment.schema import (
    MAX_ITEMS,
    RUN_NAME,
    ControllerSpec,
    Eq37Trajectory,
    FaultsSection,
    InitialSection,
    ModelSection,
    PlantSection,
    QuinticTrajectory,
    SinusoidTrajectory,
    Strict,
    TrajectorySection,
)
from delta_sim.model import kinematics
from delta_sim.model import trajectory as trajectories
from delta_sim.model.params import Masses, RobotParams
from delta_sim.plant.disturbance import Disturbance
from delta_sim.plant.mjcf import PlantOptions
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.closed_loop import (
    DivergenceLimits,
    RunConfig,
    RunJob,
    SensorNoise,
    physics_substeps,
)
from delta_sim.sim.initial import initial_state
from delta_sim.sim.limits import TIMESTEP_MAX, TIMESTEP_MIN, check_size, control_steps

__all__ = [
    "Scenario",
    "ScenarioError",
    "check_reference",
    "load_scenario",
    "parse_scenario",
    "plant_problem",
    "reference_problem",
]


CHECK_CHUNK = 100_000  # reference points checked per vectorised call (bounds its memory)


class ScenarioError(ValueError):
    """A scenario file that cannot be run, with a message meant for the user."""


class Scenario(Strict):
    """One experiment. paper_disturbance_reading states how the paper's "D = 1 N.m on the
    mobile platform" is read: as a torque at each actuated joint, as a torque or a force on the
    platform, or not used."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$")]
    description: Annotated[str, Field(max_length=4000)] = ""
    duration: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)]
    timestep: Annotated[float, Field(ge=TIMESTEP_MIN, le=TIMESTEP_MAX, allow_inf_nan=False)] = (
        PlantSpec.timestep
    )
    control_rate: Annotated[float, Field(ge=0.1, le=100_000, allow_inf_nan=False)] = 1000.0
    display_rate: Annotated[float, Field(ge=0.01, le=1000, allow_inf_nan=False)] = 50.0
    seed: Annotated[int, Field(ge=0, lt=2**64)] = 0
    branch: Literal["out", "in"] = "out"
    hold_compensation: bool = True
    singularity_margin: Annotated[float, Field(gt=0, lt=1)] = 0.1
    plant: PlantSection = PlantSection()
    model: ModelSection = ModelSection()
    trajectory: TrajectorySection
    initial: InitialSection = InitialSection()
    controllers: Annotated[list[ControllerSpec], Field(min_length=1, max_length=MAX_ITEMS)]
    # A pydantic field (copied per instance); ruff cannot see that Strict is a BaseModel.
    disturbances: Annotated[list[Disturbance], Field(max_length=MAX_ITEMS)] = []  # noqa: RUF012
    paper_disturbance_reading: Literal[
        "joint_torque", "platform_torque", "platform_force", "none"
    ] = "none"
    noise: SensorNoise = SensorNoise()
    faults: FaultsSection = FaultsSection()
    limits: DivergenceLimits = DivergenceLimits()

    @model_validator(mode="wrap")
    @classmethod
    def _unknown_keys_are_extra(
        cls, data: Any, handler: ModelWrapValidatorHandler[Scenario]
    ) -> Scenario:
        """Sections that are parameter dataclasses report an unknown key as an unexpected
        keyword argument; report it as every other section does (an extra, forbidden key)."""
        try:
            return handler(data)
        except ValidationError as exc:
            errors = exc.errors()
            if not any(e["type"] == "unexpected_keyword_argument" for e in errors):
                raise
            for e in errors:
                if e["type"] == "unexpected_keyword_argument":
                    e["type"] = "extra_forbidden"
            try:
                renamed = ValidationError.from_exception_data(exc.title, errors)  # type: ignore[arg-type]
            except Exception:  # an error pydantic cannot rebuild: keep the original
                raise exc from None
            raise renamed from None

    @field_validator("controllers")
    @classmethod
    def _unique_names(cls, value: list[ControllerSpec]) -> list[ControllerSpec]:
        names = [c.name for c in value]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"controller names must be unique, repeated: {', '.join(dupes)}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        try:
            physics_substeps(1.0 / self.control_rate, self.timestep)
        except ValueError as exc:
            rate = 1.0 / self.timestep
            raise ValueError(
                f"{exc}; allowed: {rate:g} Hz divided by a whole number "
                f"({', '.join(f'{rate / k:g}' for k in (1, 2, 4, 5, 10))}, ... Hz)"
            ) from None
        targets = {d.target for d in self.disturbances}
        reading = self.paper_disturbance_reading
        if reading != "none" and reading not in targets:
            raise ValueError(
                f"paper_disturbance_reading is {reading!r} but no disturbance has that target"
            )
        return self

    @model_validator(mode="after")
    def _runnable(self) -> Scenario:
        """Within the limits (delta_sim.sim.limits) and every reference point the run evaluates
        reachable and away from singularities: the same checks for a file and for Python."""
        check_size(
            self.duration, self.timestep, self.control_rate, self.display_rate,
            len(self.controllers),
        )  # fmt: skip
        problem = reference_problem(self) or plant_problem(self)
        if problem is not None:
            raise ValueError(problem)
        return self

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level fields changed, validated as a file is (ScenarioError).

        Examples
        --------
        >>> from delta_sim import load_scenario
        >>> short = load_scenario("scenarios/nominal.yaml").replace(duration=0.1)
        >>> short.duration, [c.name for c in short.controllers]
        (0.1, ['pd', 'pid', 'fuzzy_pd', 'fuzzy_pid'])
        """
        what = ", ".join(f"{k}={v!r}" for k, v in changes.items())
        return parse_scenario({**self.model_dump(), **changes}, f"{self.name} ({what})")

    # --- building the objects the run needs ------------------------------------------------

    def plant_spec(self) -> PlantSpec:
        options = {f.name: getattr(self.plant, f.name) for f in fields(PlantOptions)}
        return PlantSpec(
            params=self.plant.robot.apply(RobotParams()), timestep=self.timestep, **options
        )

    def model_params(self) -> RobotParams:
        base = self.model.robot.apply(RobotParams())
        m, s = base.masses, self.model.mass_scale
        masses = Masses(m_p=m.m_p * s + self.model.payload, m_a=m.m_a * s, m_b=m.m_b * s, g=m.g)
        return RobotParams(geometry=base.geometry, masses=masses)

    def reference(self) -> trajectories.Trajectory:
        t = self.trajectory
        if isinstance(t, Eq37Trajectory):
            return trajectories.paper_eq37()
        if isinstance(t, SinusoidTrajectory):
            return trajectories.Sinusoid(t.centre, t.amplitude, t.omega, t.phase)
        if isinstance(t, QuinticTrajectory):
            return trajectories.QuinticMove(t.start, t.goal, t.duration, t.t_start)
        return trajectories.Hold(t.point)

    def controller(self, spec: ControllerSpec) -> ComputedTorque:
        gains = spec.gains.gains()
        supervisor = None
        if spec.fuzzy is not None:
            high = spec.fuzzy.high
            bounds = GainBounds(low=gains, high=high.gains())
            supervisor = FuzzySupervisor(
                bounds=bounds,
                scaling=spec.fuzzy.scaling,
                system=FuzzySystem(n_points=spec.fuzzy.n_points),
            )
        return ComputedTorque(
            self.model_params(),
            gains,
            integral=spec.kind in ("pid", "fuzzy_pid"),
            torque_limit=self.plant.torque_limit,
            supervisor=supervisor,
            anti_windup=spec.anti_windup,
        )

    def run_config(self, spec: ControllerSpec | None = None) -> RunConfig:
        """The conditions of the run of spec (None: a user's controller, which every
        disturbance of the scenario acts on)."""
        disturbed = spec is None or spec.disturbed
        return RunConfig(
            duration=self.duration,
            control_period=1.0 / self.control_rate,
            display_rate=self.display_rate,
            initial=self.initial.condition(),
            disturbances=tuple(self.disturbances) if disturbed else (),
            noise=self.noise,
            seed=self.seed,
            branch=self.branch,
            hold_compensation=self.hold_compensation,
            limits=self.limits,
            payload_changes=tuple(self.faults.payload_changes),
            actuator_losses=tuple(self.faults.actuator_losses),
        )

    def jobs(
        self,
        controllers: Mapping[str, Controller] | None = None,
        scenario_controllers: bool = True,
    ) -> list[RunJob]:
        """One job per controller entry, in the scenario's order (none if scenario_controllers
        is False), then one per user controller (run name -> Controller, see
        delta_sim.control.computed_torque.Controller) on the same plant, reference and conditions,
        every disturbance of the scenario included. ValueError for a bad or repeated run name or
        more runs than the limits allow (delta_sim.sim.limits), TypeError for an object that is not
        a Controller."""
        user = _checked_user_controllers(self, controllers or {}, scenario_controllers)
        plant, reference = self.plant_spec(), self.reference()
        specs = self.controllers if scenario_controllers else []
        # The scenario's limits hold for the runs actually made, the user's included.
        check_size(
            self.duration, self.timestep, self.control_rate, self.display_rate,
            len(specs) + len(user),
        )  # fmt: skip
        return [
            *(
                RunJob(plant, self.controller(spec), reference, self.run_config(spec), spec.name)
                for spec in specs
            ),
            *(RunJob(plant, c, reference, self.run_config(), name) for name, c in user.items()),
        ]

    def resolved(
        self,
        controllers: Mapping[str, Controller] | None = None,
        scenario_controllers: bool = True,
    ) -> dict[str, Any]:
        """The scenario with every default filled in, as plain JSON-able data.

        With the arguments of jobs(), its ``controllers`` lists the runs that jobs() gives:
        the scenario's entries (unless scenario_controllers is False), then one entry per user
        controller, ``{"name", "kind" (its kind), "disturbed": true, "type" (module.class)}``.
        Such a document describes the runs but is not a scenario file: a user's kind is not a
        scenario kind.
        """
        data = self.model_dump(mode="json")
        if not scenario_controllers:
            data["controllers"] = []
        for name, c in (controllers or {}).items():
            cls = type(c)
            data["controllers"].append(
                {
                    "name": name,
                    "kind": str(c.kind),
                    "disturbed": True,
                    "type": f"{cls.__module__}.{cls.__qualname__}",
                }
            )
        return data


def _checked_user_controllers(
    scenario: Scenario, controllers: Mapping[str, Controller], scenario_controllers: bool
) -> dict[str, Controller]:
    """The user's controllers, checked: names valid and not taken by a scenario entry that
    also runs, each object a Controller (kind, reset(), called per step), and one run at
    least in all."""
    taken = {c.name for c in scenario.controllers} if scenario_controllers else set()
    for name, c in controllers.items():
        if not isinstance(name, str) or not re.match(RUN_NAME, name):
            raise ValueError(
                f"run name {name!r}: 1 to 40 letters, digits, '_' or '-' (it names the run "
                "in the recording)"
            )
        if name in taken:
            raise ValueError(
                f"run name {name!r} is already a controller of scenario {scenario.name!r}; "
                "choose another name or pass scenario_controllers=False"
            )
        if not isinstance(c, Controller):
            missing = [a for a in ("kind", "reset", "__call__") if not hasattr(c, a)]
            raise TypeError(
                f"controller {name!r} ({type(c).__name__}) is not a delta_sim Controller: "
                f"it lacks {', '.join(missing)}"
            )
    if not taken and not controllers:
        raise ValueError(f"scenario {scenario.name!r}: no run left (no controller given)")
    return dict(controllers)


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate already-parsed YAML data; raises ScenarioError naming source and fields."""
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{source}: a scenario must be a mapping of keys to values, got {type(data).__name__}"
        )
    problem = depth_problem(data)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        lines = error_lines(exc)
    except RecursionError:
        lines = ["nested too deeply to be a scenario"]
    more = len(lines) - MAX_ERRORS
    shown = lines[:MAX_ERRORS] + ([f"({more} more)"] if more > 0 else [])
    if len(shown) == 1:
        raise ScenarioError(f"{source}: {shown[0]}")
    raise ScenarioError(f"{source}: invalid scenario:\n  " + "\n  ".join(shown))


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        A YAML scenario file (see ``scenarios/`` and ``python -m delta_sim schema``).

    Returns
    -------
    Scenario
        Validated, every default filled in; ``Scenario.replace`` changes fields,
        ``delta_sim.run`` runs it.

    Raises
    ------
    ScenarioError
        For a missing or unreadable file, bad YAML, a schema error (the message names the
        file, the field path, the bad value and what is allowed) or a reference that leaves the
        workspace or comes near a singularity.

    Examples
    --------
    >>> from delta_sim import load_scenario
    >>> scenario = load_scenario("scenarios/disturbance.yaml")
    >>> scenario.name, scenario.duration, [c.kind for c in scenario.controllers]
    ('disturbance', 4.0, ['pd', 'pid', 'fuzzy_pd', 'fuzzy_pid'])
    >>> scenario.disturbances[0].target, scenario.disturbances[0].magnitude
    ('joint_torque', (1.0, 1.0, 1.0))
    >>> load_scenario("scenarios/no_such_file.yaml")
    Traceback (most recent call last):
    ...
    delta_sim.experiment.scenario.ScenarioError: scenarios/no_such_file.yaml: no such scenario file
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise ScenarioError(f"{path}: nested too deeply to be a scenario") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(f"{path}: not valid YAML{where}: {problem}") from None
    return parse_scenario(data, str(path))


def _reference_points(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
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
    scenario: Scenario, times: np.ndarray, points: np.ndarray, what: str, motion: Any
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
        kind = "inverse (B)" if s.inverse[k] < s.direct[k] else "direct (A)"
        return k, (
            f"{what} comes near an {kind} singularity at t = {_time(times[k])} s, "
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


def reference_problem(scenario: Scenario) -> str | None:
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


def plant_problem(scenario: Scenario) -> str | None:
    """Why the MuJoCo plant cannot be built from the scenario's plant section or assembled at
    the initial state, or None. Builds it as the run does (about 12 ms)."""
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
    return None


def check_reference(scenario: Scenario, source: str) -> None:
    """Raise ScenarioError, naming source, the time and the point, if reference_problem finds
    one (Scenario's own validator already runs it; this is for callers that build a scenario
    with model_construct)."""
    problem = reference_problem(scenario)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem}")


def _time(t: float) -> str:
    """Milliseconds shown as 0.001 s steps, finer instants (half-period points) in full."""
    return f"{t:.3f}" if abs(t * 1000 - round(t * 1000)) < 1e-6 else f"{t:.6g}"


def _point(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in p) + ")"
