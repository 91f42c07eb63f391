"""Tuning: groups and conditions, the objective registry, and a study killed mid-way (a real
subprocess, SIGKILL) that resumes to the same trials as an uninterrupted run."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
import yaml

from delta_sim.study.executors import SerialExecutor
from delta_sim.study.objectives import LABELS, OBJECTIVES, register
from delta_sim.study.runner import run_study
from delta_sim.study.schema import ObjectiveSection, StudyError
from delta_sim.study.spec import load_study, parse_study
from delta_sim.study.tasks import runs_per_task_for
from delta_sim.study.tuning import DIVERGED, INTERRUPTED, condition_set

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")


def tune_data(**tune) -> dict:
    section = {
        "controllers": ["pd"],
        "trials": 4,
        "batch": 2,
        "n_startup_trials": 2,
        "seed": 5,
        "parameters": {
            "controllers[*].gains.kp": {"low": 20.0, "high": 400.0, "log": True},
            "controllers[*].gains.kd": {"low": 4.0, "high": 60.0, "log": True},
        },
        **tune,
    }
    return {
        "name": "tn",
        "scenario": BASE,
        "set": {"duration": 0.2, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd", "pid"],
        "tune": section,
    }


def test_groups_of_the_shipped_tuning_study() -> None:
    s = load_study(ROOT / "studies" / "tune_paper.yaml")
    got = {g.name: set(g.parameters) for g in s.tuning_groups()}
    assert got == {
        "pd": {"controllers[*].gains.kp", "controllers[*].gains.kd"},
        "pid": {"controllers[*].gains.kp", "controllers[*].gains.kd", "controllers[pid].gains.ki"},
    }
    assert [p.key for p in condition_set(s)] == ["undisturbed", "disturbed"]


def test_iae_sum_adds_runs_weights_and_penalties() -> None:
    rows = [
        {"iae_total_rad": 0.5, "peak_torque_nm": [1.0, 3.0, 2.0], "time_saturated_s": 0.1,
         "status": "complete"},
        {"iae_total_rad": 0.25, "peak_torque_nm": [4.0, 1.0, 0.0], "time_saturated_s": 0.0,
         "status": "diverged"},
    ]  # fmt: skip
    spec = ObjectiveSection(weights={"peak_torque_nm": 0.1, "time_saturated_s": 2.0},
                            diverged_penalty=7.0)  # fmt: skip
    expected = (0.5 + 0.1 * 3.0 + 2.0 * 0.1) + (0.25 + 0.1 * 4.0 + 0.0 + 7.0)
    assert OBJECTIVES["iae_sum"](rows, spec) == pytest.approx(expected, rel=1e-15)


def test_unknown_objective_or_weight_names_the_closest() -> None:
    with pytest.raises(StudyError, match="'iae_sum'"):
        parse_study(tune_data(objective={"name": "iae_summ"}))
    with pytest.raises(StudyError, match="'peak_torque_nm'"):
        parse_study(tune_data(objective={"weights": {"peak_torque": 1.0}}))


def test_a_registered_objective_is_what_optuna_minimises(tmp_path) -> None:
    @register("test_peak_torque")
    def peak(rows, spec) -> float:
        return sum(max(r["peak_torque_nm"]) for r in rows)

    try:
        s = parse_study(tune_data(objective={"name": "test_peak_torque"}))
        outcome = run_study(s, tmp_path, SerialExecutor(), False)
    finally:
        del OBJECTIVES["test_peak_torque"]
    trials = [r for r in outcome.rows if r.get("group") == "pd"]
    assert len(trials) == 4
    group = outcome.summary["tuning"]["groups"]["pd"]
    assert group["best_value"] == min(max(r["peak_torque_nm"]) for r in trials)
    for r in trials:
        assert 20.0 <= r["controllers[*].gains.kp"] <= 400.0


def test_optunas_dashboard_sees_names_attributes_and_diverged_trials_as_infeasible(
    tmp_path,
) -> None:
    """The journal a dashboard reads: the objective's name and unit, the study's scenario and
    controllers, and per trial the constraint `diverged_runs` equal to the number of its runs
    that did not complete (from the rows, not from Optuna), so diverged trials are infeasible
    rather than merely large; the reported best trial is the best feasible one."""
    data = tune_data(
        trials=6,
        batch=3,
        n_startup_trials=3,
        parameters={
            "controllers[*].gains.kp": {"low": 1.0, "high": 3000.0, "log": True},
            "controllers[*].gains.kd": {"low": 2.0, "high": 150.0, "log": True},
        },
    )
    data["set"] = {
        "duration": 0.6,
        "disturbances[0].profile.start": 0.05,
        "limits.joint_error": 0.25,  # soft gains exceed it, stiff ones do not
    }
    outcome = run_study(parse_study(data), tmp_path, SerialExecutor(), False)
    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "tn.optuna.journal"))
    )
    ostudy = optuna.load_study(study_name="tn.pd", storage=storage)
    assert ostudy.metric_names == ["IAE sum over the condition set (rad s)"] == [LABELS["iae_sum"]]
    assert ostudy.user_attrs["scenario"] == "disturbance"
    assert ostudy.user_attrs["controllers"] == ["pd"]
    assert ostudy.user_attrs["objective"] == "iae_sum"
    not_complete = {t: 0 for t in range(6)}
    for row in outcome.rows:
        if row.get("group") == "pd" and row["status"] != "complete":
            not_complete[row["trial"]] += 1
    trials = ostudy.get_trials()
    assert [t.constraints[DIVERGED] for t in trials] == [not_complete[t.number] for t in trials]
    feasible = [t for t in trials if not_complete[t.number] == 0]
    assert 0 < len(feasible) < len(trials)
    best = outcome.summary["tuning"]["groups"]["pd"]
    assert best["best_trial"] == min(feasible, key=lambda t: t.value).number


def test_cmaes_and_a_condition_set(tmp_path) -> None:
    s = parse_study(
        tune_data(
            sampler="cmaes",
            conditions=[
                {"name": "calm", "set": {"controllers[*].disturbed": False}},
                {"name": "pushed"},
            ],
        )
    )
    outcome = run_study(s, tmp_path, SerialExecutor(), False)
    trial_rows = [r for r in outcome.rows if r.get("group") == "pd"]
    assert len(trial_rows) == 4 * 2
    by_trial: dict[int, list[dict]] = {}
    for r in trial_rows:
        by_trial.setdefault(r["trial"], []).append(r)
    best = outcome.summary["tuning"]["groups"]["pd"]
    values = {t: sum(r["iae_total_rad"] for r in rs) for t, rs in by_trial.items()}
    assert best["best_value"] == pytest.approx(min(values.values()), rel=1e-12)
    calm = [r for r in trial_rows if r["condition"] == "calm"]
    assert all(not r["disturbed"] for r in calm)
    again = run_study(s, tmp_path, SerialExecutor(), False)
    assert again.simulated == 0 and again.summary["timing"]["runs_simulated"] == 0
    # Everything but this invocation's timing is the same.
    assert {k: v for k, v in again.summary.items() if k != "timing"} == {
        k: v for k, v in outcome.summary.items() if k != "timing"
    }


def _trials(out: Path) -> list[tuple[str, dict, float | None]]:
    """State, parameters and value of each trial, leaving out those a kill cut while they
    were being asked (they are asked again, see tuning._discard)."""
    trials = _trials_of(out / "tk.optuna.journal", "tk.pd")
    return [(t.state.name, t.params, t.value) for t in trials if INTERRUPTED not in t.user_attrs]


def _cli(study: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "delta_sim", "study", str(study), "--out", str(out),
            "--workers", "1", "--no-progress"]  # fmt: skip


def test_a_killed_tuning_study_resumes_to_the_uninterrupted_trials(tmp_path) -> None:
    data = tune_data(trials=12, batch=2, n_startup_trials=4)
    data["name"] = "tk"
    data["set"]["duration"] = 0.5
    study = tmp_path / "tk.yaml"
    study.write_text(yaml.safe_dump(data))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    whole = subprocess.run(_cli(study, tmp_path / "whole"), env=env, capture_output=True, text=True)
    assert whole.returncode == 0, whole.stderr

    cut = tmp_path / "cut"
    proc = subprocess.Popen(
        _cli(study, cut), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    rows = cut / "tk.rows.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if rows.exists() and len(rows.read_text().splitlines()) >= 1 + 2 + 5:
            break  # header, 2 baseline runs, 5 trial runs: mid-way through the third batch or later
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL, "the study finished before it could be killed"
    before = _trials(cut)
    before_ids = {json.loads(line)["run_id"] for line in rows.read_text().splitlines()[1:]}
    done_before = [t for t in before if t[0] == "COMPLETE"]
    assert 2 <= len(done_before) < 12

    resumed = subprocess.run(_cli(study, cut), env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    after, reference = _trials(cut), _trials(tmp_path / "whole")
    assert len(after) == 12 and all(t[0] == "COMPLETE" for t in after)
    assert after[: len(done_before)] == done_before  # finished trials kept, never re-run
    assert after == reference  # same parameters and values as the uninterrupted run
    ids = [json.loads(line)["run_id"] for line in rows.read_text().splitlines()[1:]]
    assert len(ids) == len(set(ids)) == 14  # every run simulated once: 2 baseline + 12 trials
    # the same summary, but for the best trial's number (a discarded trial shifts the numbers)
    # and its last line, this invocation's timing: the resumed one ran only what was left
    printed = [re.sub(r"best trial \d+", "", p.stdout.split("wrote")[0]) for p in (resumed, whole)]
    assert printed[0].rstrip().rsplit("\n", 1)[0] == printed[1].rstrip().rsplit("\n", 1)[0]
    left = 14 - len(before_ids)
    assert printed[0].rstrip().endswith(f"the other {14 - left} were finished before")
    assert printed[1].rstrip().rsplit("\n", 1)[1].startswith("simulated 14 runs in ")


def test_a_trial_whose_values_no_scenario_accepts_fails_and_the_study_goes_on(tmp_path) -> None:
    data = tune_data(
        controllers=["fuzzy_pd"],
        parameters={
            "controllers[*].gains.kp": {"low": 50.0, "high": 300.0},
            "controllers[*].fuzzy.high.kp": {"low": 100.0, "high": 400.0},
        },
    )
    data["controllers"] = ["fuzzy_pd"]
    outcome = run_study(parse_study(data), tmp_path, SerialExecutor(), False)
    trials = _trials_of(tmp_path / "tn.optuna.journal", "tn.fuzzy_pd")
    assert len(trials) == 4
    for t in trials:
        low, high = t.params["controllers[*].gains.kp"], t.params["controllers[*].fuzzy.high.kp"]
        assert (t.state.name == "FAIL") == (high < low)
        if high < low:
            assert "must be at least gains.kp" in t.user_attrs["invalid"]
    assert len([r for r in outcome.rows if r.get("group") == "fuzzy_pd"]) == sum(
        t.state.name == "COMPLETE" for t in trials
    )


def _trials_of(path: Path, name: str) -> list:
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(path)))
    return optuna.load_study(study_name=name, storage=storage).get_trials()


def test_a_batch_cut_while_being_asked_is_asked_again_identically(tmp_path) -> None:
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    s = parse_study(tune_data())
    run_study(s, tmp_path / "whole", SerialExecutor(), False)
    cut = tmp_path / "cut"
    cut.mkdir()
    storage = JournalStorage(JournalFileBackend(str(cut / "tn.optuna.journal")))
    partial = optuna.create_study(study_name="tn.pd", storage=storage).ask()
    partial.suggest_float("controllers[*].gains.kd", 4.0, 60.0, log=True)  # killed here
    run_study(s, cut, SerialExecutor(), False)
    whole = _trials_of(tmp_path / "whole" / "tn.optuna.journal", "tn.pd")
    resumed = _trials_of(cut / "tn.optuna.journal", "tn.pd")
    assert resumed[0].state.name == "FAIL" and resumed[0].user_attrs
    kept = [(t.params, t.value) for t in resumed[1:]]
    assert kept == [(t.params, t.value) for t in whole]


def test_baseline_rows_carry_the_hand_gains_they_ran(tmp_path) -> None:
    """The Parquet's tuned-parameter columns of the baseline rows hold the scenario file's own
    gains (they were empty), and stay empty where the parameter is not the run's."""
    data = tune_data(
        controllers=["pd", "pid"],
        mode="joint",
        trials=2,
        batch=2,
        parameters={
            "controllers[*].gains.kp": {"low": 20.0, "high": 400.0, "log": True},
            "controllers[pid].gains.ki": {"low": 1.0, "high": 40.0},
        },
    )
    data["set"]["duration"] = 0.05
    outcome = run_study(parse_study(data), tmp_path, SerialExecutor(), False)
    import pyarrow.parquet as pq

    rows = pq.read_table(outcome.parquet_path).to_pylist()
    hand = {c["name"]: c["gains"] for c in yaml.safe_load(Path(BASE).read_text())["controllers"]}
    baseline = {r["controller"]: r for r in rows if r["group"] == "baseline"}
    assert set(baseline) == {"pd", "pid"}
    assert baseline["pd"]["controllers[*].gains.kp"] == hand["pd"]["kp"]
    assert baseline["pid"]["controllers[*].gains.kp"] == hand["pid"]["kp"]
    assert baseline["pid"]["controllers[pid].gains.ki"] == hand["pid"]["ki"]
    assert baseline["pd"]["controllers[pid].gains.ki"] is None  # PD runs no K_I
    trials = [r for r in rows if r["group"] == "joint"]
    assert len(trials) == 4 and all(r["controllers[*].gains.kp"] is not None for r in trials)


def test_a_batch_cut_between_two_asks_is_asked_again_whole(tmp_path, monkeypatch) -> None:
    """A kill after the first trial of a batch was asked (all its parameters set) and before
    the second: the resumed study must not evaluate the lone trial and ask the other with
    another history and seed, but ask the batch again, so its trials are the uninterrupted
    study's (TPE with a constant liar reads the running trials)."""
    from delta_sim.study.tasks import Interrupted

    study = parse_study(tune_data(trials=6, batch=2, n_startup_trials=2))
    whole = run_study(study, tmp_path / "whole", SerialExecutor(), False)
    assert whole.summary["tuning"]["groups"]["pd"]["trials"] == 6
    original = optuna.Study.ask
    calls = {"n": 0}

    def ask_then_die(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:  # trials 0, 1 (batch 1) and 2 asked; killed before asking trial 3
            raise KeyboardInterrupt
        return original(self, *args, **kwargs)

    monkeypatch.setattr(optuna.Study, "ask", ask_then_die)
    with pytest.raises(Interrupted):
        run_study(study, tmp_path / "cut", SerialExecutor(), False)
    monkeypatch.setattr(optuna.Study, "ask", original)
    run_study(study, tmp_path / "cut", SerialExecutor(), False)

    def kept(out: Path) -> list[tuple[str, dict, float | None]]:
        trials = _trials_of(out / "tn.optuna.journal", "tn.pd")
        return [
            (t.state.name, t.params, t.value) for t in trials if INTERRUPTED not in t.user_attrs
        ]

    assert kept(tmp_path / "cut") == kept(tmp_path / "whole")


def test_an_automatic_task_of_a_tuning_study_is_sized_from_one_ask_batch() -> None:
    """A tuning study evaluates one ask batch at a time: batch x conditions x the largest
    group's controllers runs (here 8 x 3 x 1 = 24), which the auto size splits into two tasks
    per worker (24 / 4 = 6 on two workers), not into tasks of the whole study's runs."""
    data = tune_data(
        batch=8, trials=80,
        conditions=[{"name": "a"}, {"name": "b"}, {"name": "c"}],
    )  # fmt: skip
    s = parse_study(data)
    assert s.spec.tune is not None and s.spec.tune.condition_count == 3
    assert s.runs() == 3 * (2 + 80)

    class TwoWorkers(SerialExecutor):
        workers = 2

    assert runs_per_task_for(s, TwoWorkers(), None) == 6
    mc = parse_study(
        {**data, "tune": {**data["tune"], "conditions_random": {
            "samples": 5, "seed": 1,
            "parameters": {"plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.1}},
        }}}
    )  # fmt: skip
    assert mc.spec.tune is not None and mc.spec.tune.condition_count == 15
    assert runs_per_task_for(mc, TwoWorkers(), None) == 30  # 8 x 15 / 4
