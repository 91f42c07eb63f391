"""The schema of a study file (pydantic, strict): the distributions of a Monte Carlo, the
sections `random` and `tune` (parameters, objective, conditions), a study and a suite of studies.

A study file is checked against these models before anything runs; what they cannot express
(a path that must exist in the base scenario, values the scenario schema must accept) is
checked by delta_sim.study.spec.
"""

from __future__ import annotations

import copy
import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from delta_sim.experiment.scenario import ScenarioError

__all__ = [
    "Choice",
    "Condition",
    "Distribution",
    "LogUniform",
    "Normal",
    "ObjectiveSection",
    "RandomSection",
    "StudyError",
    "StudyFile",
    "StudySuite",
    "TuneParameter",
    "TuneSection",
    "Uniform",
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

    @property
    def condition_count(self) -> int:
        """Conditions every trial runs on: the fixed ones times the Monte Carlo samples."""
        mc = self.conditions_random
        return len(self.conditions) * (1 if mc is None else mc.samples)

    @model_validator(mode="after")
    def _unique_conditions(self) -> TuneSection:
        names = [c.name for c in self.conditions]
        if len(set(names)) != len(names):
            raise ValueError(f"condition names must be unique, got {names}")
        return self


class StudyFile(_Strict):
    """A study file (top-level keys). scenario: path of the base scenario, relative to the
    study file, or the scenario inline. runs_per_task: runs simulated together in one task
    (one simulate_batch call); bounds memory and is the unit of retry; "auto" (the default)
    lets delta_sim.study.tasks.runs_per_task_for size tasks from the study's runs."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$")]
    description: str = ""
    scenario: str | dict[str, Any]
    set: dict[str, Any] = {}
    controllers: list[str] | None = None
    grid: dict[str, Annotated[list[Any], Field(min_length=1)]] | None = None
    random: RandomSection | None = None
    tune: TuneSection | None = None
    runs_per_task: int | Literal["auto"] = "auto"

    @field_validator("runs_per_task", mode="before")
    @classmethod
    def _task_size(cls, value: Any) -> Any:
        """One message for the two forms (pydantic would give one per member of the union)."""
        whole = isinstance(value, int) and not isinstance(value, bool)
        if value == "auto" or (whole and 1 <= value <= 100_000):
            return value
        raise ValueError("must be 'auto' or a whole number from 1 to 100000")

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
    reference figures (delta_sim.study.reading_fit); every study must then be a tune study.
    `cycle_time` checks each study's fastest cycle per controller (feasible when run again,
    tight: 5 % faster fails) and tabulates them by payload (delta_sim.study.cycle_time)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$")]
    description: str = ""
    studies: Annotated[list[str], Field(min_length=1)]
    report: Literal["table4", "cycle_time"] | None = None

    @model_validator(mode="after")
    def _unique(self) -> StudySuite:
        if len(set(self.studies)) != len(self.studies):
            raise ValueError(f"studies must be listed once each, got {self.studies}")
        return self
