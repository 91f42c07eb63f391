"""Gain tuning with Optuna: trials asked in batches, each batch run as study variants.

For every tuning group (one per controller in mode `each`, one for all in mode `joint`):
ask `batch` trials (ask/tell), build one variant per trial and condition (the condition's values,
then the trial's parameters, set on the base scenario), run them all on the executor like any
study's variants, score each trial with its objective (delta_sim.study.objectives) over all its
runs, and tell Optuna. The Optuna study lives in a journal file (JournalStorage with
JournalFileBackend: no server), so rerunning the same command resumes: finished trials are
never repeated, trials that were asked but not told when the process stopped are evaluated
with their recorded parameters, and the count continues.

Determinism: before each batch the sampler is made afresh with seed `tune.seed + number of
trials so far`, so the trials proposed depend only on the study's history, not on whether the
process was restarted in between. The hand-calibrated gains (the base scenario) run once under
the same condition set as the baseline that tuned gains are compared with.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.trial import TrialState

from delta_sim.experiment.scenario import ScenarioError
from delta_sim.study.executors import Executor
from delta_sim.study.groups import Group
from delta_sim.study.objectives import LABELS, OBJECTIVES
from delta_sim.study.spec import Study, Variant, sample_values, variant_seed
from delta_sim.study.tasks import Row, RowJournal, RunTask, evaluate, run_task

__all__ = [
    "ASKED",
    "DIVERGED",
    "ConditionPoint",
    "TuneResult",
    "baseline_variants",
    "condition_set",
    "diverged_constraint",
    "make_sampler",
    "total_runs",
    "trial_variants",
    "tune",
]


@dataclass(frozen=True)
class ConditionPoint:
    """One member of the condition set: key, values set on the scenario, noise seed."""

    key: str
    condition: str
    values: dict[str, Any]
    seed: int | None


@dataclass
class TuneResult:
    """Per group: best trial number, its value and parameters, rows of its runs."""

    group: Group
    trials: int
    best_trial: int | None
    best_value: float | None
    best_params: dict[str, float]
    best_rows: list[Row]


def condition_set(study: Study) -> list[ConditionPoint]:
    """Fixed conditions x Monte Carlo samples (if conditions_random is given)."""
    tune = study.spec.tune
    assert tune is not None
    points = []
    for c in tune.conditions:
        mc = tune.conditions_random
        if mc is None:
            points.append(ConditionPoint(c.name, c.name, dict(c.set), None))
            continue
        for j in range(mc.samples):
            values = {**c.set, **sample_values(mc, j)}
            points.append(
                ConditionPoint(f"{c.name}-m{j:03d}", c.name, values, variant_seed(mc.seed, j))
            )
    return points


DIVERGED = "diverged_runs"
"""Trial user attribute: how many of the trial's runs did not complete (diverged or failed)."""


def diverged_constraint(trial: optuna.trial.FrozenTrial) -> float:
    """How many of the trial's runs did not complete: its constraint value with TPE (feasible
    when <= 0, Optuna's convention), its user attribute with every sampler."""
    return float(trial.user_attrs.get(DIVERGED, 0))


def make_sampler(kind: str, seed: int, n_startup_trials: int) -> optuna.samplers.BaseSampler:
    """TPE (default; multivariate, constant liar for batches; it reads the trials' constraint
    values, so a diverged trial counts as infeasible), CMA-ES or random."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if kind == "tpe":
            return optuna.samplers.TPESampler(
                seed=seed,
                n_startup_trials=n_startup_trials,
                multivariate=True,
                constant_liar=True,
            )
        if kind == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=n_startup_trials)
    return optuna.samplers.RandomSampler(seed=seed)


def baseline_variants(study: Study) -> list[Variant]:
    """The base scenario's (hand-calibrated) gains, every controller, each condition."""
    return [
        study.variant(
            f"baseline-{p.key}", i, p.values, p.seed, {"group": "baseline", "condition": p.key}
        )
        for i, p in enumerate(condition_set(study))
    ]


def trial_variants(
    study: Study, group: Group, number: int, params: dict[str, float]
) -> list[Variant]:
    """The variants of one trial: the condition set with the trial's parameters set."""
    columns = {"group": group.name, "trial": number}
    return [
        study.variant(
            f"{group.name}-t{number:05d}-{p.key}",
            number,
            {**p.values, **params},
            p.seed,
            {**columns, "condition": p.key},
            controllers=group.controllers,
        )
        for p in condition_set(study)
    ]


INTERRUPTED = "interrupted_while_asked"
ASKED = "batch_asked"
"""Trial user attribute, set on every trial of a batch once the whole batch is asked (its
size): a running trial without it was asked by a process killed before the batch was whole,
even if each trial it had asked has all its parameters."""


def _trial_id(storage: Any, study_name: str, number: int) -> int:
    """The storage's id of trial `number` of the Optuna study `study_name`."""
    study_id = storage.get_study_id_from_name(study_name)
    return int(storage.get_trial_id_from_study_id_trial_number(study_id, number))


def _mark(storage: Any, study_name: str, number: int, key: str, value: Any) -> None:
    storage.set_trial_user_attr(_trial_id(storage, study_name, number), key, value)


def _constrain(
    ostudy: optuna.Study, storage: Any, study_name: str, number: int, diverged: int
) -> None:
    """Set trial `number`'s constraint to its count of runs that did not complete, unless a run
    killed between this and its tell already did (Optuna warns on a second set)."""
    trial_id = _trial_id(storage, study_name, number)
    if DIVERGED not in storage.get_trial(trial_id).constraints:
        optuna.Trial(ostudy, trial_id).set_constraint(DIVERGED, diverged)


def _discard(storage: Any, study_name: str, numbers: list[int]) -> None:
    """Fail the trials of a batch whose asking was cut by a kill (some have only part of their
    parameters, or the batch lacks trials: ASKED) and mark them, so they neither count nor
    shift the sampler's seed: the batch is asked again from the same history and seed, which
    proposes the same trials (evaluating the part that was asked, then asking the rest with
    another seed and history, would not)."""
    for number in numbers:
        trial_id = _trial_id(storage, study_name, number)
        storage.set_trial_user_attr(trial_id, INTERRUPTED, True)
        storage.set_trial_state_values(trial_id, TrialState.FAIL)


def _rows(journal: RowJournal, variants: list[Variant]) -> list[Row]:
    return [journal.rows[r] for v in variants for r in v.run_ids]


def tune(
    study: Study,
    storage_path: Path,
    executor: Executor,
    journal: RowJournal,
    runs_per_task: int,
    on_rows: Callable[[list[Row]], None] | None = None,
    task_fn: Callable[[RunTask], list[Row]] = run_task,
) -> list[TuneResult]:
    """Run (or resume) every tuning group to tune.trials finished trials."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    spec = study.spec.tune
    assert spec is not None and journal.keep_rows
    objective = OBJECTIVES[spec.objective.name]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = JournalStorage(JournalFileBackend(str(storage_path)))
    evaluate(study, baseline_variants(study), executor, journal, runs_per_task, on_rows, task_fn)
    results = []
    for group in study.tuning_groups():
        name = f"{study.name}.{group.name}"
        distributions: dict[str, BaseDistribution] = {
            p: FloatDistribution(q.low, q.high, log=q.log)
            for p, q in ((p, spec.parameters[p]) for p in group.parameters)
        }
        ostudy = optuna.create_study(
            study_name=name,
            storage=storage,
            direction="minimize",
            load_if_exists=True,
            sampler=make_sampler(spec.sampler, spec.seed, spec.n_startup_trials),
        )
        _describe_study(ostudy, study, group)
        while True:
            trials = [
                t for t in ostudy.get_trials(deepcopy=False) if INTERRUPTED not in t.user_attrs
            ]
            finished = sum(t.state.is_finished() for t in trials)
            open_trials = [t for t in trials if t.state == TrialState.RUNNING]
            if any(
                len(t.params) < len(distributions) or ASKED not in t.user_attrs for t in open_trials
            ):
                _discard(storage, name, [t.number for t in open_trials])  # killed while asking
                continue
            running = [(t.number, t.params) for t in open_trials]
            if not running and finished >= spec.trials:
                break
            if not running:
                sampler = make_sampler(spec.sampler, spec.seed + len(trials), spec.n_startup_trials)
                ostudy = optuna.load_study(study_name=name, storage=storage, sampler=sampler)
                asked = [
                    ostudy.ask(distributions)
                    for _ in range(min(spec.batch, spec.trials - finished))
                ]
                for t in asked:  # the batch is whole
                    _mark(storage, name, t.number, ASKED, len(asked))
                running = [(t.number, dict(t.params)) for t in asked]
            batch = {}
            for number, params in running:
                try:
                    batch[number] = trial_variants(study, group, number, params)
                except ScenarioError as exc:  # e.g. a fuzzy upper bound below its lower one
                    _mark(storage, name, number, "invalid", str(exc)[-500:])
                    ostudy.tell(number, state=TrialState.FAIL)
            every = [v for vs in batch.values() for v in vs]
            evaluate(study, every, executor, journal, runs_per_task, on_rows, task_fn)
            for number, variants in batch.items():
                rows = _rows(journal, variants)
                diverged = sum(r["status"] != "complete" for r in rows)
                _mark(storage, name, number, "runs", len(rows))
                _mark(storage, name, number, DIVERGED, diverged)
                if spec.sampler == "tpe":  # the sampler that reads constraints (CMA-ES warns)
                    # infeasible for the sampler and the dashboard, not merely a large value
                    _constrain(ostudy, storage, name, number, diverged)
                if any(r["status"] == "failed" for r in rows):
                    ostudy.tell(number, state=TrialState.FAIL)
                else:
                    ostudy.tell(number, objective(rows, spec.objective))
        kept = [t for t in ostudy.get_trials(deepcopy=False) if INTERRUPTED not in t.user_attrs]
        complete = [t for t in kept if t.state == TrialState.COMPLETE]
        # feasible trials (every run complete) first, then the lowest value
        best = (
            min(complete, key=lambda t: (diverged_constraint(t) > 0, t.value, t.number))
            if complete
            else None
        )
        results.append(
            TuneResult(
                group=group,
                trials=len(kept),
                best_trial=None if best is None else best.number,
                best_value=None if best is None or best.value is None else float(best.value),
                best_params={} if best is None else dict(best.params),
                best_rows=[]
                if best is None
                else _rows(journal, trial_variants(study, group, best.number, best.params)),
            )
        )
    return results


def _describe_study(ostudy: optuna.Study, study: Study, group: Group) -> None:
    """What Optuna's dashboard shows of a tuning group: the objective's name and unit, and the
    study's scenario, controllers, tuned parameters and conditions as user attributes."""
    spec = study.spec.tune
    assert spec is not None
    with warnings.catch_warnings():  # experimental since Optuna 3.2, stable in use
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        ostudy.set_metric_names([LABELS.get(spec.objective.name, spec.objective.name)])
    for key, value in {
        "delta_sim_study": study.name,
        "study_file": study.source,
        "scenario": study.base.name,
        "controllers": list(group.controllers),
        "parameters": list(group.parameters),
        "conditions": [p.key for p in condition_set(study)],
        "objective": spec.objective.name,
        "diverged_trials": f"infeasible (constraint {DIVERGED} > 0); their value includes "
        f"diverged_penalty {spec.objective.diverged_penalty:g} per run that did not complete",
    }.items():
        ostudy.set_user_attr(key, value)


def total_runs(study: Study) -> int:
    """Runs of a whole tune study: baseline plus every trial of every group (Study.runs)."""
    assert study.spec.tune is not None
    return study.runs()
