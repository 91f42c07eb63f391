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
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
from collections.abc import Hashable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from delta_sim.experiment.messages import describe
from delta_sim.experiment.scenario import Scenario, ScenarioError, parse_scenario
from delta_sim.experiment.schema import fill_preset
from delta_sim.study.groups import Group, tuning_groups
from delta_sim.study.paths import apply_values
from delta_sim.study.schema import (
    RandomSection,
    StudyError,
    StudyFile,
    StudySuite,
)

__all__ = [
    "Study",
    "Suite",
    "Variant",
    "is_study",
    "is_suite",
    "load_study",
    "load_suite",
    "parse_study",
    "read_yaml",
    "sample_values",
    "variant_seed",
]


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
    warnings: tuple[str, ...] = ()
    """What the study's checks found suspect but runnable (a swept disturbance that starts at
    or after the end of the runs), one message each, for the command line to print."""
    checked: dict[Hashable, str | None] = field(default_factory=dict, compare=False, repr=False)
    """The reference and plant checks' verdicts by what decides them, so that variants which
    share a reference or a plant are checked once (Scenario._runnable's memo)."""

    @property
    def name(self) -> str:
        return self.spec.name

    @cached_property
    def _resolved(self) -> dict[str, Any]:
        return self.base.resolved()

    @property
    def base_data(self) -> dict[str, Any]:
        """The base scenario with every default filled in (a copy: change it freely)."""
        return copy.deepcopy(self._resolved)

    def tuning_groups(self) -> list[Group]:
        """The tuning groups of a tune study (delta_sim.study.groups)."""
        assert self.spec.tune is not None
        return tuning_groups(self.spec.tune, [c.name for c in self.base.controllers])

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
        fill_preset(data, values)
        if seed is not None:
            data["seed"] = seed
        data["name"] = f"{self.name}-{key}".replace("/", "-")
        where = f"{self.source}: variant {key} ({_show(values)})"
        scenario = parse_scenario(data, where, {"memo": self.checked})
        return Variant(key, index, dict(values), scenario.resolved(), dict(columns or {}))

    def runs(self) -> int:
        """Runs of the whole study: variants x controllers; for a tune study the baseline
        (every controller on the condition set) plus every trial of every group on it."""
        tune = self.spec.tune
        if tune is None:
            return self.count() * len(self.base.controllers)
        conditions = tune.condition_count
        trials = sum(tune.trials * len(g.controllers) for g in self.tuning_groups())
        return conditions * (len(self.base.controllers) + trials)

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
) -> Variant:
    """Apply values to the base and validate, so a bad path or value fails at load time."""
    try:
        return study.variant("check", 0, values, controllers=controllers)
    except KeyError as exc:
        raise StudyError(f"{study.source}: {where}: {exc.args[0]}") from None
    except StudyError:
        raise
    except ScenarioError as exc:
        raise StudyError(str(exc).replace(": variant check", f": {where}", 1)) from None


def _late_disturbances(data: Mapping[str, Any]) -> list[tuple[int, float]]:
    """(index, start in s) of each disturbance of scenario data that starts at or after the
    end of its runs (duration, s): the runs never see it."""
    duration = float(data["duration"])
    return [
        (i, float(d["profile"]["start"]))
        for i, d in enumerate(data.get("disturbances") or [])
        if float(d["profile"]["start"]) >= duration
    ]


def _varies_disturbances(path: str) -> bool:
    """Whether a varied field path can move a disturbance relative to the runs' end."""
    return path == "duration" or path.startswith("disturbances")


class _LateDisturbances:
    """Per varied field, the values with which a disturbance starts at or after the end of
    the runs, collected while the study's values are checked, then one warning per field."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.found: dict[str, list[tuple[Any, list[tuple[int, float]], float]]] = {}

    def check(self, where: str, path: str, value: Any, variant: Variant) -> None:
        late = _late_disturbances(variant.data)
        if _varies_disturbances(path) and late:
            self.found.setdefault(where, []).append((value, late, float(variant.data["duration"])))

    def warnings(self, what: str) -> list[str]:
        out = []
        for where, hits in self.found.items():
            values = ", ".join(f"{v!r}" for v, _, _ in hits)
            _, late, duration = hits[0]
            starts = "; ".join(f"disturbances[{i}] starts at {t:g} s" for i, t in late)
            out.append(
                f"{self.source}: {where} = {values}: {starts}, at or after the end of the "
                f"runs (duration {duration:g} s), so those {what} run without it and give "
                "the same results as if it were absent"
            )
        return out


# Every row of a study is in memory when its Parquet and summary are written (and, for a tune
# study, all along): about 6 kB per run measured (3.7 kB a row as read back from the journal),
# so a study is bounded like a scenario's signals, before anything runs.
STUDY_MEMORY_BUDGET = 1.5e9  # bytes
BYTES_PER_ROW = 8000
MAX_STUDY_RUNS = int(STUDY_MEMORY_BUDGET // BYTES_PER_ROW)


def _check_size(study: Study) -> None:
    """StudyError (the runs, the memory they need and the budget) for a study too large to
    summarise; checked before each value is, which costs a scenario check per value."""
    runs = study.runs()
    if runs <= MAX_STUDY_RUNS:
        return
    raise StudyError(
        f"{study.source}: {runs} runs need about {runs * BYTES_PER_ROW / 1e9:.3g} GB to "
        f"summarise ({BYTES_PER_ROW} B per run); the memory budget is "
        f"{STUDY_MEMORY_BUDGET / 1e9:.1f} GB, at most {MAX_STUDY_RUNS} runs per study: split it "
        "into several studies (a suite runs them one after another)"
    )


def _check(study: Study) -> list[str]:
    """StudyError for a path or value that cannot run; the warnings of what can but is
    suspect (a disturbance the varied values move past the end of the runs)."""
    spec = study.spec
    names = [c.name for c in study.base.controllers]
    warnings: list[str] = []
    if spec.grid is not None:
        late = _LateDisturbances(study.source)
        for path, values in spec.grid.items():
            for value in values:
                variant = _check_values(study, f"grid.{path}", {path: value})
                late.check(f"grid.{path}", path, value, variant)
        warnings += late.warnings("grid points")
    if spec.random is not None:
        late = _LateDisturbances(study.source)
        for path, dist in spec.random.parameters.items():
            for value in dist.extremes():
                variant = _check_values(study, f"random.{path}", {path: value})
                late.check(f"random.{path}", path, value, variant)
        warnings += late.warnings("samples")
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
        for (
            group
        ) in study.tuning_groups():  # all at their lower, then upper bounds (they may be coupled)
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
    return warnings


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
    fill_preset(data, spec.set)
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
    _check_size(study)
    return dataclasses.replace(study, warnings=tuple(_check(study)))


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
        if spec.report == "cycle_time":
            problem = _cycle_time_problem(study)
            if problem is not None:
                raise StudyError(f"{path}: studies: {entry} {problem}")
        studies.append(study)
    names = [s.name for s in studies]
    if len(set(names)) != len(names):
        raise StudyError(
            f"{path}: studies: two studies share a name ({names}); their output files would collide"
        )
    return Suite(spec, tuple(studies), str(path))


def _cycle_time_problem(study: Study) -> str | None:
    """Why a study cannot answer `report: cycle_time` (delta_sim.study.cycle_time), or None:
    it must tune trajectory.scale alone, per controller, by min_cycle_time, on a pick_place
    scenario."""
    tune = study.spec.tune
    if tune is None or tune.mode != "each":
        kind = f"a {study.spec.kind} study" if tune is None else f"tuned in mode {tune.mode}"
        return f"is {kind}; report cycle_time needs tune studies in mode each"
    if list(tune.parameters) != ["trajectory.scale"] or tune.objective.name != "min_cycle_time":
        return (
            "must tune trajectory.scale alone with objective min_cycle_time for report "
            f"cycle_time (it tunes {list(tune.parameters)} by {tune.objective.name})"
        )
    if study.base_data.get("trajectory", {}).get("kind") != "pick_place":
        return "has no pick_place trajectory; report cycle_time needs one"
    return None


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
