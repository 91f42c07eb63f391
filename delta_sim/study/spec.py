"""Study files: one YAML file describes many runs of one base scenario, and what varies.

A study names a base scenario (a path relative to the study file, or the scenario inline), fixed
overrides for every run (`set`), and exactly one of:

- `grid`: a list of values per field path; every combination is one variant;
- `random`: a distribution per field path, a sample count and a seed (Monte Carlo);
- `tune`: parameters with bounds, an objective and an Optuna sampler (see delta_sim.study.tuning).

Field paths are in the scenario's own vocabulary: keys joined by dots, list entries by index
(`disturbances[0].magnitude`), controllers by name (`controllers[pd].gains.kp`), and `[*]` for
every entry of a list or every element of a vector (`controllers[*].disturbed`,
`disturbances[0].magnitude[*]`). A per-joint value given as one number (`gains.kp: 85`) is
broadcast to three when one element is set (`gains.kp[0]`). A path that does not exist is an
error naming it and the closest valid path.

Every variant is the base scenario's data with its values set, re-validated by the scenario schema
(delta_sim.experiment.scenario.parse_scenario), so a study cannot run anything a scenario file could
not describe. A variant has a key (its run ids are `<key>/<controller>`), the varied values (one
Parquet column each) and the seed of its sensor noise.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from delta_sim.experiment.messages import describe
from delta_sim.experiment.scenario import Scenario, ScenarioError, parse_scenario

__all__ = [
    "Choice",
    "Condition",
    "Distribution",
    "LogUniform",
    "Normal",
    "ObjectiveSection",
    "RandomSection",
    "Study",
    "StudyError",
    "StudyFile",
    "StudySuite",
    "Suite",
    "TuneParameter",
    "TuneSection",
    "Uniform",
    "Variant",
    "apply_values",
    "get_path",
    "is_study",
    "is_suite",
    "load_study",
    "load_suite",
    "parse_path",
    "parse_study",
    "read_yaml",
    "sample_values",
    "set_path",
    "valid_paths",
    "variant_seed",
]

Finite = Annotated[float, Field(allow_inf_nan=False)]


class StudyError(ScenarioError):
    """A study file that cannot be run, with a message meant for the user."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- distributions ------------------------------------------------------------------------


class Uniform(_Strict):
    """Uniform on [low, high]."""

    dist: Literal["uniform"]
    low: Finite
    high: Finite

    @model_validator(mode="after")
    def _ordered(self) -> Uniform:
        if not self.high > self.low:
            raise ValueError(f"high {self.high} must be greater than low {self.low}")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def extremes(self) -> list[Any]:
        return [self.low, self.high]


class LogUniform(Uniform):
    """log(value) uniform on [log low, log high]; low > 0 (gains, masses, rates)."""

    dist: Literal["log_uniform"]  # type: ignore[assignment]

    @model_validator(mode="after")
    def _positive(self) -> LogUniform:
        if self.low <= 0:
            raise ValueError(f"log_uniform needs low > 0, got {self.low}")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        return float(np.exp(rng.uniform(math.log(self.low), math.log(self.high))))


class Normal(_Strict):
    """Normal(mean, std) truncated to [low, high] by redrawing (bounds required: a physical
    quantity never has unbounded support here)."""

    dist: Literal["normal"]
    mean: Finite
    std: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    low: Finite
    high: Finite

    @model_validator(mode="after")
    def _ordered(self) -> Normal:
        if not self.low <= self.mean <= self.high or not self.high > self.low:
            raise ValueError(
                f"need low < high and the mean inside [low, high]: got low {self.low}, "
                f"mean {self.mean}, high {self.high}"
            )
        return self

    def draw(self, rng: np.random.Generator) -> float:
        for _ in range(10_000):
            value = float(rng.normal(self.mean, self.std))
            if self.low <= value <= self.high:
                return value
        raise StudyError(f"normal({self.mean}, {self.std}) almost never falls in the bounds")

    def extremes(self) -> list[Any]:
        return [self.low, self.high]


class Choice(_Strict):
    """One of values (any YAML value the field accepts), with optional weights."""

    dist: Literal["choice"]
    values: Annotated[list[Any], Field(min_length=1)]
    weights: list[Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None

    @model_validator(mode="after")
    def _weights(self) -> Choice:
        if self.weights is not None and (
            len(self.weights) != len(self.values) or sum(self.weights) <= 0
        ):
            raise ValueError("weights must be one non-negative number per value, not all zero")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        p = None if self.weights is None else np.asarray(self.weights) / sum(self.weights)
        return copy.deepcopy(self.values[int(rng.choice(len(self.values), p=p))])

    def extremes(self) -> list[Any]:
        return list(self.values)


Distribution = Annotated[Uniform | LogUniform | Normal | Choice, Field(discriminator="dist")]


class RandomSection(_Strict):
    """Monte Carlo: samples variants, each value drawn from its distribution. Sample i depends
    only on (seed, i): adding samples never changes the earlier ones."""

    samples: Annotated[int, Field(ge=1, le=1_000_000)]
    seed: Annotated[int, Field(ge=0)] = 0
    parameters: Annotated[dict[str, Distribution], Field(min_length=1)]


# --- tuning --------------------------------------------------------------------------------


class TuneParameter(_Strict):
    """A tuned value in [low, high]; log: sample log(value) uniformly (gains)."""

    low: Finite
    high: Finite
    log: bool = False

    @model_validator(mode="after")
    def _ordered(self) -> TuneParameter:
        if not self.high > self.low:
            raise ValueError(f"high {self.high} must be greater than low {self.low}")
        if self.log and self.low <= 0:
            raise ValueError(f"log scale needs low > 0, got {self.low}")
        return self


class ObjectiveSection(_Strict):
    """What a trial minimises, from the metrics of its runs (delta_sim.study.objectives.OBJECTIVES).

    weights: extra terms per run metric (e.g. peak_torque_nm, time_saturated_s); a run that
    did not complete adds diverged_penalty (its IAE covers only the time before it stopped).
    fitted_runs: for `reference_match`, the controllers whose reference figures are fitted (the
    others are reported as predictions); None: every run with reference_iae_rad."""

    name: str = "iae_sum"
    weights: dict[str, Annotated[float, Field(ge=0, allow_inf_nan=False)]] = {}
    diverged_penalty: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 100.0
    fitted_runs: Annotated[list[str], Field(min_length=1)] | None = None


class Condition(_Strict):
    """One condition of the set a trial is scored over: values set on the scenario."""

    name: Annotated[str, Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_\-]+$")]
    set: dict[str, Any] = {}


class TuneSection(_Strict):
    """Gain tuning with Optuna.

    controllers: the runs scored in each trial (default: every controller of the base).
    mode: `each` tunes every controller in its own Optuna study, with the parameters whose path
    names it (`controllers[pd].gains.kp`) or every controller (`controllers[*]...`, and
    scenario-level paths); `joint` tunes all parameters in one study scored over all runs.
    conditions x conditions_random: the condition set every trial runs on (default: the base).
    batch: trials asked at once (ask/tell), run together on the executor.
    """

    controllers: list[str] | None = None
    mode: Literal["each", "joint"] = "each"
    parameters: Annotated[dict[str, TuneParameter], Field(min_length=1)]
    objective: ObjectiveSection = ObjectiveSection()
    trials: Annotated[int, Field(ge=1, le=100_000)]
    batch: Annotated[int, Field(ge=1, le=1024)] = 8
    sampler: Literal["tpe", "cmaes", "random"] = "tpe"
    n_startup_trials: Annotated[int, Field(ge=0)] = 10
    seed: Annotated[int, Field(ge=0)] = 0
    conditions: Annotated[list[Condition], Field(min_length=1)] = [Condition(name="base")]
    conditions_random: RandomSection | None = None

    @model_validator(mode="after")
    def _unique_conditions(self) -> TuneSection:
        names = [c.name for c in self.conditions]
        if len(set(names)) != len(names):
            raise ValueError(f"condition names must be unique, got {names}")
        return self


class StudyFile(_Strict):
    """A study file (top-level keys). scenario: path of the base scenario, relative to the
    study file, or the scenario inline. runs_per_task: runs simulated together in one task
    (one simulate_batch call); bounds memory and is the unit of retry."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$")]
    description: str = ""
    scenario: str | dict[str, Any]
    set: dict[str, Any] = {}
    controllers: list[str] | None = None
    grid: dict[str, Annotated[list[Any], Field(min_length=1)]] | None = None
    random: RandomSection | None = None
    tune: TuneSection | None = None
    runs_per_task: Annotated[int, Field(ge=1, le=100_000)] = 8

    @model_validator(mode="after")
    def _one_kind(self) -> StudyFile:
        given = [k for k in ("grid", "random", "tune") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "a study has exactly one of grid, random, tune; got "
                + (", ".join(given) if given else "none")
            )
        if self.grid is not None and not self.grid:
            raise ValueError("grid needs at least one field path")
        return self

    @property
    def kind(self) -> Literal["grid", "random", "tune"]:
        return "grid" if self.grid is not None else "random" if self.random is not None else "tune"


class StudySuite(_Strict):
    """A suite file: study files (paths relative to the suite file) run one after another into
    the same output folder, each with its own base scenario, and one combined report.
    report: `table4` adds, per study, its best trial run on all its runs and compared with the
    reference figures (delta_sim.study.reading_fit); every study must then be a tune study."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$")]
    description: str = ""
    studies: Annotated[list[str], Field(min_length=1)]
    report: Literal["table4"] | None = None

    @model_validator(mode="after")
    def _unique(self) -> StudySuite:
        if len(set(self.studies)) != len(self.studies):
            raise ValueError(f"studies must be listed once each, got {self.studies}")
        return self


# --- field paths ---------------------------------------------------------------------------

_STEP = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[([^\]]+)\]|\.(\d+)")


def parse_path(path: str) -> tuple[str | int, ...]:
    """Steps of a field path: keys (str), list indices (int), `[name]` as "=name", `[*]` as
    "*". `controllers.0.gains.kp` is accepted as `controllers[0].gains.kp`."""
    steps: list[str | int] = []
    pos = 0
    while pos < len(path):
        m = _STEP.match(path, pos)
        if m is None or m.end() == pos or (pos == 0 and path.startswith(".")):
            raise KeyError(f"malformed field path {path!r} at character {pos + 1}")
        key, bracket, dotted_index = m.groups()
        if key is not None:
            steps.append(key)
        elif dotted_index is not None:
            steps.append(int(dotted_index))
        elif bracket.strip() == "*":
            steps.append("*")
        elif bracket.strip().lstrip("-").isdigit():
            steps.append(int(bracket))
        else:
            steps.append("=" + bracket.strip())
        pos = m.end()
    if not steps:
        raise KeyError("empty field path")
    return tuple(steps)


def _format_steps(steps: Sequence[str | int]) -> str:
    out = ""
    for step in steps:
        if isinstance(step, int):
            out += f"[{step}]"
        elif step == "*":
            out += "[*]"
        elif step.startswith("="):
            out += f"[{step[1:]}]"
        else:
            out += f".{step}" if out else step
    return out


def valid_paths(data: Any, prefix: tuple[str | int, ...] = ()) -> list[str]:
    """Every field path of resolved scenario data (controllers by name), for suggestions."""
    paths = [_format_steps(prefix)] if prefix else []
    if isinstance(data, dict):
        for key, value in data.items():
            paths += valid_paths(value, (*prefix, key))
    elif isinstance(data, list):
        named = prefix == ("controllers",)
        for i, value in enumerate(data):
            step: str | int = f"={value['name']}" if named and isinstance(value, dict) else i
            paths += valid_paths(value, (*prefix, step))
    return paths


def _unknown(path: str, data: Mapping[str, Any]) -> KeyError:
    close = difflib.get_close_matches(path, valid_paths(data), n=1, cutoff=0.4)
    hint = f"; the closest valid path is {close[0]!r}" if close else ""
    return KeyError(f"unknown field path {path!r}{hint}")


def _children(node: Any, step: str | int, path: str, root: Mapping[str, Any]) -> list[Any]:
    """The keys/indices of node that step selects."""
    if isinstance(node, dict):
        if isinstance(step, str) and not step.startswith("=") and step != "*" and step in node:
            return [step]
        raise _unknown(path, root)
    if isinstance(node, list):
        if step == "*":
            return list(range(len(node)))
        if isinstance(step, int) and -len(node) <= step < len(node):
            return [step % len(node)]
        if isinstance(step, str) and step.startswith("="):
            hits = [
                i for i, x in enumerate(node) if isinstance(x, dict) and x.get("name") == step[1:]
            ]
            if hits:
                return hits
        raise _unknown(path, root)
    raise _unknown(path, root)


def get_path(data: Mapping[str, Any], path: str) -> Any:
    """The value at a path without wildcards (KeyError naming the closest valid path)."""
    node: Any = data
    for step in parse_path(path):
        if isinstance(node, (int, float)) and isinstance(step, int) and 0 <= step < 3:
            return node
        (child,) = _children(node, step, path, data)
        node = node[child]
    return node


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the value at path in data (in place); `[*]` sets every selected entry."""
    steps = parse_path(path)

    def visit(node: Any, i: int) -> None:
        step = steps[i]
        unset = isinstance(node, dict) and isinstance(step, str) and node.get(step, 0) is None
        if unset and i + 1 < len(steps):
            raise KeyError(
                f"field path {path!r}: {_format_steps(steps[: i + 1])} is not set in the "
                "base scenario (set it first, e.g. in the study's `set:`)"
            )
        for child in _children(node, step, path, data):
            if i + 1 == len(steps):
                node[child] = copy.deepcopy(value)
                continue
            nxt = node[child]
            scalar = isinstance(nxt, (int, float)) and not isinstance(nxt, bool)
            if scalar and (isinstance(steps[i + 1], int) or steps[i + 1] == "*"):
                node[child] = nxt = [nxt, nxt, nxt]  # per-joint scalar broadcast to three
            visit(nxt, i + 1)

    visit(data, 0)


def apply_values(data: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of data with each path set to its value, in order."""
    out = copy.deepcopy(dict(data))
    for path, value in values.items():
        set_path(out, path, value)
    return out


# --- variants ------------------------------------------------------------------------------


def variant_seed(study_seed: int, index: int) -> int:
    """Sensor-noise seed of sample `index`: different per sample, reproducible (SeedSequence)."""
    return int(np.random.SeedSequence([study_seed, index]).generate_state(1, np.uint32)[0])


def sample_values(section: RandomSection, index: int) -> dict[str, Any]:
    """The values of Monte Carlo sample `index`, drawn in the file's order from a generator
    seeded by (seed, index, 1)."""
    rng = np.random.default_rng([section.seed, index, 1])
    return {path: dist.draw(rng) for path, dist in section.parameters.items()}


@dataclass(frozen=True)
class Variant:
    """One scenario of a study: key (run ids are key/controller), its varied values, the
    validated scenario data (JSON-able, so it travels to any worker) and extra columns."""

    key: str
    index: int
    values: dict[str, Any]
    data: dict[str, Any]
    columns: dict[str, Any]

    @property
    def controllers(self) -> list[str]:
        return [c["name"] for c in self.data["controllers"]]

    @property
    def run_ids(self) -> list[str]:
        return [f"{self.key}/{name}" for name in self.controllers]


@dataclass(frozen=True)
class Study:
    """A loaded study: the file's contents, the resolved base scenario (set applied,
    controllers selected) and where it came from."""

    spec: StudyFile
    base: Scenario
    source: str

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def base_data(self) -> dict[str, Any]:
        return self.base.resolved()

    def fingerprint(self) -> str:
        """Hash of everything that determines the results (to refuse resuming another study)."""
        text = json.dumps(
            {"spec": self.spec.model_dump(mode="json"), "base": self.base_data},
            sort_keys=True,
            default=str,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def variant(
        self,
        key: str,
        index: int,
        values: Mapping[str, Any],
        seed: int | None = None,
        columns: Mapping[str, Any] | None = None,
        controllers: Sequence[str] | None = None,
        base: Mapping[str, Any] | None = None,
    ) -> Variant:
        """The base (or given) data, restricted to controllers (so `controllers[*]` means
        those), with values set and the seed, validated as a scenario."""
        data = copy.deepcopy(dict(self.base_data if base is None else base))
        if controllers is not None:
            data["controllers"] = [c for c in data["controllers"] if c["name"] in controllers]
        data = apply_values(data, values)
        if seed is not None:
            data["seed"] = seed
        data["name"] = f"{self.name}-{key}".replace("/", "-")
        where = f"{self.source}: variant {key} ({_show(values)})"
        scenario = parse_scenario(data, where)
        return Variant(key, index, dict(values), scenario.resolved(), dict(columns or {}))

    def count(self) -> int:
        """Variants of a grid or Monte Carlo study."""
        if self.spec.grid is not None:
            return math.prod(len(v) for v in self.spec.grid.values())
        if self.spec.random is not None:
            return self.spec.random.samples
        raise StudyError(f"{self.source}: a tune study has no fixed set of variants")

    def variants(self) -> Iterator[Variant]:
        """Grid or Monte Carlo variants, lazily, in a fixed order. Grid variants keep the base
        scenario's seed (a sweep differs only in the swept values); Monte Carlo sample i gets
        variant_seed(seed, i)."""
        spec = self.spec
        if spec.grid is not None:
            paths = list(spec.grid)
            for i, combo in enumerate(itertools.product(*spec.grid.values())):
                yield self.variant(f"g{i:05d}", i, dict(zip(paths, combo, strict=True)))
        elif spec.random is not None:
            for i in range(spec.random.samples):
                seed = variant_seed(spec.random.seed, i)
                yield self.variant(f"s{i:05d}", i, sample_values(spec.random, i), seed)
        else:
            raise StudyError(f"{self.source}: a tune study has no fixed set of variants")


def _show(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items()) or "base"


# --- loading -------------------------------------------------------------------------------


def _check_values(
    study: Study, where: str, values: Mapping[str, Any], controllers: Sequence[str] | None = None
) -> None:
    """Apply values to the base and validate, so a bad path or value fails at load time."""
    try:
        study.variant("check", 0, values, controllers=controllers)
    except KeyError as exc:
        raise StudyError(f"{study.source}: {where}: {exc.args[0]}") from None
    except StudyError:
        raise
    except ScenarioError as exc:
        raise StudyError(str(exc).replace(": variant check", f": {where}", 1)) from None


def _check(study: Study) -> None:
    spec = study.spec
    names = [c.name for c in study.base.controllers]
    if spec.grid is not None:
        for path, values in spec.grid.items():
            for value in values:
                _check_values(study, f"grid.{path}", {path: value})
    if spec.random is not None:
        for path, dist in spec.random.parameters.items():
            for value in dist.extremes():
                _check_values(study, f"random.{path}", {path: value})
    tune = spec.tune
    if tune is not None:
        from delta_sim.study.objectives import check_objective

        try:
            check_objective(tune.objective)
        except KeyError as exc:
            raise StudyError(f"{study.source}: tune.objective: {exc.args[0]}") from None
        for name in tune.controllers or []:
            if name not in names:
                close = difflib.get_close_matches(name, names, n=1)
                hint = f" (closest: {close[0]!r})" if close else ""
                raise StudyError(
                    f"{study.source}: tune.controllers: no controller {name!r} in the base "
                    f"scenario{hint}; it has {', '.join(names)}"
                )
        from delta_sim.study.tuning import groups

        for group in groups(study):  # all at their lower, then upper bounds (they may be coupled)
            for end in ("low", "high"):
                at_bounds = {p: getattr(tune.parameters[p], end) for p in group.parameters}
                where = f"tune.parameters at their {end} bounds (tuning {group.name})"
                _check_values(study, where, at_bounds, group.controllers)
        for c in tune.conditions:
            _check_values(study, f"tune.conditions[{c.name}]", c.set)
        if tune.conditions_random is not None:
            for path, dist in tune.conditions_random.parameters.items():
                for value in dist.extremes():
                    _check_values(study, f"tune.conditions_random.{path}", {path: value})


def _base_scenario(spec: StudyFile, source: str, folder: Path) -> Scenario:
    from delta_sim.experiment.scenario import load_scenario

    if isinstance(spec.scenario, str):
        path = Path(spec.scenario)
        scenario = load_scenario(path if path.is_absolute() else folder / path)
    else:
        scenario = parse_scenario(spec.scenario, f"{source}: scenario")
    data = scenario.resolved()
    try:
        data = apply_values(data, spec.set)
    except KeyError as exc:
        raise StudyError(f"{source}: set: {exc.args[0]}") from None
    if spec.controllers is not None:
        names = [c["name"] for c in data["controllers"]]
        missing = [n for n in spec.controllers if n not in names]
        if missing:
            raise StudyError(
                f"{source}: controllers: not in the base scenario: {', '.join(missing)} "
                f"(it has {', '.join(names)})"
            )
        data["controllers"] = [c for c in data["controllers"] if c["name"] in spec.controllers]
    return parse_scenario(data, f"{source}: base scenario with set")


def parse_study(data: Any, source: str = "<study>", folder: Path | None = None) -> Study:
    """Validate already-parsed YAML data; raises StudyError naming the file and field."""
    if not isinstance(data, dict):
        raise StudyError(f"{source}: a study must be a mapping of keys to values")
    try:
        spec = StudyFile.model_validate(data)
    except ValidationError as exc:
        lines = [describe(e) for e in exc.errors()]
        raise StudyError(f"{source}: invalid study:\n  " + "\n  ".join(lines)) from None
    base = _base_scenario(spec, source, folder or Path.cwd())
    study = Study(spec, base, source)
    _check(study)
    return study


def is_study(data: Any) -> bool:
    """Whether parsed YAML is a study file rather than a scenario (it has a grid, random or
    tune section, or a `scenario` key)."""
    return isinstance(data, dict) and bool({"grid", "random", "tune", "scenario"} & set(data))


def is_suite(data: Any) -> bool:
    """Whether parsed YAML is a suite file (a `studies` list, none of a study's sections)."""
    return isinstance(data, dict) and "studies" in data and not is_study(data)


@dataclass(frozen=True)
class Suite:
    """A loaded suite: the file's contents and its studies, each loaded and validated."""

    spec: StudySuite
    studies: tuple[Study, ...]
    source: str

    @property
    def name(self) -> str:
        return self.spec.name


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite file and every study it lists (StudyError naming the file)."""
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise StudyError(f"{path}: a suite must be a mapping of keys to values")
    try:
        spec = StudySuite.model_validate(data)
    except ValidationError as exc:
        lines = [describe(dict(e)) for e in exc.errors()]
        raise StudyError(f"{path}: invalid suite:\n  " + "\n  ".join(lines)) from None
    studies = []
    for entry in spec.studies:
        file = Path(entry) if Path(entry).is_absolute() else path.parent / entry
        study = load_study(file)
        tune = study.spec.tune
        if spec.report == "table4" and (tune is None or tune.mode != "joint"):
            kind = f"a {study.spec.kind} study" if tune is None else f"tuned in mode {tune.mode}"
            raise StudyError(
                f"{path}: studies: {entry} is {kind}; report table4 needs tune studies in mode "
                "joint (it reports each one's best trial on all its runs)"
            )
        studies.append(study)
    names = [s.name for s in studies]
    if len(set(names)) != len(names):
        raise StudyError(
            f"{path}: studies: two studies share a name ({names}); their output files would collide"
        )
    return Suite(spec, tuple(studies), str(path))


def read_yaml(path: str | Path) -> Any:
    """Parsed YAML of a file, or StudyError with the line and column of a syntax error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: cannot read: {exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise StudyError(f"{path}: not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None


def load_study(path: str | Path) -> Study:
    """Read and validate a study file (its base scenario path is relative to it)."""
    path = Path(path)
    return parse_study(read_yaml(path), str(path), path.parent)
