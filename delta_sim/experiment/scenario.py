"""Scenario files: one YAML file describes one experiment, validated when it is loaded.

The Scenario model is the whole file: its sections (delta_sim.experiment.schema), the checks
across them (a control rate that divides the physics rate, a run within delta_sim.sim.limits, a
reference and a plant that can be followed and built: delta_sim.experiment.checks) and what a run
is built from (plant spec, controller model, reference, controllers, jobs). parse_scenario and
load_scenario validate data or a file; a bad one raises ScenarioError whose message names the
file, the field path, the bad value and what is allowed (worded by delta_sim.experiment.messages).
A reference that leaves the workspace or comes near a singularity is rejected before anything
runs, with the first bad time and point.

All quantities are SI: m, rad, s, kg, N, N.m; gains in 1/s^2 (kp), 1/s^3 (ki), 1/s (kd).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Hashable, Mapping
from dataclasses import fields
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    Field,
    ModelWrapValidatorHandler,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from delta_sim._types import Array
from delta_sim.control.base_model import BaseModelComputedTorque
from delta_sim.control.computed_torque import (
    ComputedTorque,
    Controller,
    FuzzySupervisor,
    GainBounds,
)
from delta_sim.control.fuzzy import FuzzySystem
from delta_sim.experiment.checks import plant_problem, reference_problem
from delta_sim.experiment.identified import load_identified
from delta_sim.experiment.messages import MAX_ERRORS, depth_problem, error_lines
from delta_sim.experiment.schema import (
    MAX_ITEMS,
    RUN_NAME,
    ActuationSection,
    ControllerSpec,
    Eq37Trajectory,
    FaultsSection,
    InitialSection,
    ModelSection,
    PickPlaceTrajectory,
    PlantSection,
    QuinticTrajectory,
    SensingSection,
    SinusoidTrajectory,
    Strict,
    TrajectorySection,
)
from delta_sim.model import trajectory as trajectories
from delta_sim.model.params import Masses, RobotParams
from delta_sim.plant.disturbance import Disturbance
from delta_sim.plant.mjcf import PlantOptions
from delta_sim.plant.plant import PlantSpec
from delta_sim.plant.sensing import delay_steps
from delta_sim.sim.config import (
    DivergenceLimits,
    RunConfig,
    RunJob,
    SensorNoise,
    physics_substeps,
)
from delta_sim.sim.cycle_metrics import CycleSpec
from delta_sim.sim.limits import TIMESTEP_MAX, TIMESTEP_MIN, check_size

__all__ = [
    "Scenario",
    "ScenarioError",
    "check_reference",
    "cycle_spec_of",
    "load_scenario",
    "parse_scenario",
]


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
    sensing: SensingSection = SensingSection()
    actuation: ActuationSection = ActuationSection()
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
        if self.noise.active and self.sensing.noise.active:
            raise ValueError(
                "noise and sensing.noise are the same thing: give the sensor noise once, as "
                "sensing.noise (the top-level noise section is its older name)"
            )
        self.sensing.sensing().check(1.0 / self.control_rate)
        delay_steps(self.actuation.delay, 1.0 / self.control_rate, "actuation.delay",
                    "control period")  # fmt: skip
        self.plant_spec()  # the drives' delay and time constants against the timestep
        if self.model.identified is not None:
            load_identified(self.model.identified)
        targets = {d.target for d in self.disturbances}
        reading = self.paper_disturbance_reading
        if reading != "none" and reading not in targets:
            raise ValueError(
                f"paper_disturbance_reading is {reading!r} but no disturbance has that target"
            )
        return self

    @model_validator(mode="after")
    def _runnable(self, info: ValidationInfo) -> Scenario:
        """Within the limits (delta_sim.sim.limits) and every reference point the run evaluates
        reachable and away from singularities: the same checks for a file and for Python.

        A parse_scenario context may carry memo, a dict in which the reference's and the
        plant's verdicts are kept by what decides them (a study checks each distinct reference
        and plant once), or trusted, for data this process already validated with these same
        checks (a study variant on its worker, validated when the study made it): then they are not
        run again."""
        context = info.context or {}
        if context.get("trusted"):
            return self
        check_size(
            self.duration, self.timestep, self.control_rate, self.display_rate,
            len(self.controllers),
        )  # fmt: skip
        memo = context.get("memo")
        problem = _memoized(memo, ("reference", self._reference_key()), reference_problem, self)
        if problem is None:
            key = (
                "plant", self.plant_spec(), self.initial, self._reference_key(),
                tuple(self.faults.payload_changes),
            )  # fmt: skip
            problem = _memoized(memo, key, plant_problem, self)
        if problem is not None:
            raise ValueError(problem)
        return self

    def _reference_key(self) -> str:
        """What decides the reference check's verdict, as one string: the trajectory, the
        instants it is evaluated at, the geometry and branch, the margin and hold points."""
        fields = ("trajectory", "duration", "control_rate", "branch", "singularity_margin",
                  "hold_compensation")  # fmt: skip
        data = self.model_dump(include=set(fields))
        data["geometry"] = self.plant.robot.geometry.model_dump()
        return json.dumps(data, sort_keys=True, default=str)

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
            params=self.plant.robot.apply(RobotParams()), timestep=self.timestep,
            actuation=self.actuation.actuation(), **options,
        )  # fmt: skip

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
        if isinstance(t, PickPlaceTrajectory):
            return t.motion()
        return trajectories.Hold(t.point)

    def cycle_spec(self) -> CycleSpec | None:
        """What the cycle metrics need (delta_sim.sim.cycle_metrics) for a pick_place
        reference: its schedule, settle_tolerance and plant.torque_limit; None otherwise."""
        t = self.trajectory
        if not isinstance(t, PickPlaceTrajectory):
            return None
        return CycleSpec(t.motion().schedule, t.settle_tolerance, self.plant.torque_limit)

    def controller(self, spec: ControllerSpec) -> Controller:
        """spec's controller: ComputedTorque on the paper's model, or on the identified one
        (model.identified) the same law through its base parameters."""
        if self.model.identified is not None:
            identified = load_identified(self.model.identified)
            return self.base_model_controller(spec, identified.beta, identified.independent)
        return ComputedTorque(
            self.model_params(),
            spec.gains.gains(),
            integral=spec.kind in ("pid", "fuzzy_pid"),
            torque_limit=self.plant.torque_limit,
            supervisor=self._supervisor(spec),
            anti_windup=spec.anti_windup,
        )

    def base_model_controller(
        self, spec: ControllerSpec, beta: Array, independent: tuple[int, ...]
    ) -> BaseModelComputedTorque:
        """spec's controller (its gains, supervisor, integral, anti-windup, the plant's torque
        limit) on the model of base parameters beta standing for the standard parameters at
        independent (delta_sim.control.base_model)."""
        gains = spec.gains.gains()
        params = self.model_params()
        return BaseModelComputedTorque(
            beta, independent, params.geometry, gains.kp, gains.kd, gains.ki, params.masses.g,
            kind=spec.kind, integral=spec.kind in ("pid", "fuzzy_pid"),
            torque_limit=self.plant.torque_limit, supervisor=self._supervisor(spec),
            anti_windup=spec.anti_windup,
        )  # fmt: skip

    def _supervisor(self, spec: ControllerSpec) -> FuzzySupervisor | None:
        if spec.fuzzy is None:
            return None
        return FuzzySupervisor(
            bounds=GainBounds(low=spec.gains.gains(), high=spec.fuzzy.high.gains()),
            scaling=spec.fuzzy.scaling,
            system=FuzzySystem(n_points=spec.fuzzy.n_points),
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
            noise=self.sensing.noise if self.sensing.noise.active else self.noise,
            sensing=self.sensing.sensing(),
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


def _memoized(
    memo: dict[Hashable, str | None] | None,
    key: Hashable,
    check: Callable[[Scenario], str | None],
    scenario: Scenario,
) -> str | None:
    """check(scenario), or its verdict kept in memo under key."""
    if memo is None:
        return check(scenario)
    if key not in memo:
        memo[key] = check(scenario)
    return memo[key]


def parse_scenario(
    data: Any, source: str = "<scenario>", context: dict[str, Any] | None = None
) -> Scenario:
    """Validate already-parsed YAML data; raises ScenarioError naming source and fields.
    context: see Scenario._runnable (memo: verdicts kept across calls; trusted: data this
    process validated already)."""
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{source}: a scenario must be a mapping of keys to values, got {type(data).__name__}"
        )
    problem = depth_problem(data)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem}")
    try:
        return Scenario.model_validate(data, context=context)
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
    model = data.get("model") if isinstance(data, dict) else None
    if isinstance(model, dict) and isinstance(model.get("identified"), str):
        target = Path(model["identified"])
        if not target.is_absolute():  # relative to the scenario file, as a user reads it
            data["model"] = {**model, "identified": str(path.parent / target)}
    return parse_scenario(data, str(path))


def cycle_spec_of(document: Mapping[str, Any]) -> CycleSpec | None:
    """Scenario.cycle_spec of a scenario document (as a recording stores it) without
    validating the whole scenario again: None unless its trajectory is a pick_place."""
    trajectory = document.get("trajectory")
    if not isinstance(trajectory, Mapping) or trajectory.get("kind") != "pick_place":
        return None
    section = PickPlaceTrajectory.model_validate(trajectory)
    limit = document.get("plant", {}).get("torque_limit", PlantOptions.torque_limit)
    return CycleSpec(section.motion().schedule, section.settle_tolerance, float(limit))


def check_reference(scenario: Scenario, source: str) -> None:
    """Raise ScenarioError, naming source, the time and the point, if reference_problem
    (delta_sim.experiment.checks) finds one (Scenario's own validator already runs it; this is
    for callers that build a scenario with model_construct)."""
    problem = reference_problem(scenario)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem}")
