"""Running a study: every row equals its variant scenario run alone, the Parquet holds what it
should, runs are reproducible, failures are retried then recorded, interrupted studies resume,
and recordings of chosen runs reproduce their rows."""

from __future__ import annotations

import json
import time
from importlib import metadata
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from delta_sim.experiment.scenario import parse_scenario
from delta_sim.plant.plant import Plant
from delta_sim.recording import read_recording
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.metrics import metrics_of
from delta_sim.study.executors import SerialExecutor
from delta_sim.study.report import format_summary
from delta_sim.study.runner import record_runs, run_study
from delta_sim.study.schema import StudyError
from delta_sim.study.spec import parse_study
from delta_sim.study.tasks import (
    AUTO_RUN_STEPS_PER_TASK,
    AUTO_RUNS_PER_TASK,
    Interrupted,
    RunTask,
    auto_runs_per_task,
    run_task,
    runs_per_task_for,
)

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")
METRIC_KEYS = [
    "iae_rad", "iae_total_rad", "max_abs_error_rad", "rms_error_rad", "cartesian_rms_m",
    "cartesian_max_m", "peak_torque_nm", "max_loop_closure_m", "disturbed", "duration_s",
    "complete", "status", "message",
]  # fmt: skip


def grid_study(name: str = "g", **extra):
    data = {
        "name": name,
        "scenario": BASE,
        "set": {"duration": 0.2, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd", "fuzzy_pid"],
        "grid": {"disturbances[0].magnitude[*]": [0.5, 2.0], "controllers[pd].gains.kp": [40.0]},
        "runs_per_task": 2,
        **extra,
    }
    return parse_study(data, f"<{name}>")


def noisy_study():
    return parse_study(
        {
            "name": "mc",
            "scenario": BASE,
            "set": {"duration": 0.2, "noise.q_std": 1e-3},
            "controllers": ["pd", "pid"],
            "random": {
                "samples": 3,
                "seed": 9,
                "parameters": {"plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.2}},
            },
            "runs_per_task": 3,
        },
        "<mc>",
    )


def test_each_row_equals_its_variant_run_alone(tmp_path) -> None:
    s = grid_study()
    outcome = run_study(s, tmp_path, SerialExecutor(), show_progress=False)
    rows = {r["run_id"]: r for r in outcome.rows}
    assert len(rows) == 4
    for variant in s.variants():
        scenario = parse_scenario(variant.data)
        for spec in scenario.controllers:
            alone = simulate(
                Plant(scenario.plant_spec()),
                scenario.controller(spec),
                scenario.reference(),
                scenario.run_config(spec),
                spec.name,
            )
            expected = metrics_of(alone).to_dict()
            row = rows[f"{variant.key}/{spec.name}"]
            assert {k: row[k] for k in METRIC_KEYS} == {k: expected[k] for k in METRIC_KEYS}
            assert (
                row["disturbances[0].magnitude[*]"]
                == variant.values["disturbances[0].magnitude[*]"]
            )


def test_parquet_has_one_row_per_run_with_every_column(tmp_path) -> None:
    outcome = run_study(grid_study(), tmp_path, SerialExecutor(), show_progress=False)
    table = pq.read_table(outcome.parquet_path)
    assert table.num_rows == 4
    wanted = {"study", "run_id", "controller", "status", "seed", "time_saturated_s",
              "disturbances[0].magnitude[*]", "controllers[pd].gains.kp", *METRIC_KEYS}  # fmt: skip
    assert wanted <= set(table.column_names)
    assert table.column("run_id").to_pylist() == [r["run_id"] for r in outcome.rows]
    summary = json.loads(outcome.summary_path.read_text())
    assert summary["runs"] == 4 and set(summary["per_controller"]) == {"pd", "fuzzy_pid"}
    # The file carries what a reader needs without the study: units, study, versions, base.
    schema = table.schema
    assert schema.field("iae_total_rad").metadata == {b"unit": b"rad s"}
    assert schema.field("peak_torque_nm").metadata == {b"unit": b"N.m"}
    assert schema.field("run_id").metadata is None
    meta = json.loads(schema.metadata[b"delta_sim"])
    assert meta["study"] == outcome.study.name
    assert meta["fingerprint"] == outcome.study.fingerprint()
    assert meta["base_scenario"] == json.loads(json.dumps(outcome.study.base.resolved()))
    assert meta["versions"]["mujoco"] == metadata.version("mujoco")


def test_time_saturated_counts_clipped_commands(tmp_path) -> None:
    s = grid_study(set={"duration": 0.2, "plant.torque_limit": 0.5})
    rows = run_study(s, tmp_path, SerialExecutor(), show_progress=False).rows
    variant = next(s.variants())
    scenario = parse_scenario(variant.data)
    spec = scenario.controllers[0]
    alone = simulate(Plant(scenario.plant_spec()), scenario.controller(spec),
                     scenario.reference(), scenario.run_config(spec))  # fmt: skip
    clipped = sum(any(abs(x) > 0.5 for x in step) for step in alone.tau_command[: alone.n])
    row = next(r for r in rows if r["run_id"] == f"{variant.key}/{spec.name}")
    assert clipped > 0 and row["time_saturated_s"] == pytest.approx(clipped * 1e-3, abs=1e-12)


def test_monte_carlo_is_reproducible_and_noise_differs_per_sample(tmp_path) -> None:
    a = run_study(noisy_study(), tmp_path / "a", SerialExecutor(), show_progress=False)
    b = run_study(noisy_study(), tmp_path / "b", SerialExecutor(), show_progress=False)
    assert pq.read_table(a.parquet_path).equals(pq.read_table(b.parquet_path))
    assert len({r["seed"] for r in a.rows}) == 3
    # Same plant, other seed: the noise alone changes the result.
    row = a.rows[0]
    variant = noisy_study().variant("x", 0, json.loads(row["values_json"]), row["seed"] + 1)
    scenario = parse_scenario(variant.data)
    spec = scenario.controllers[0]
    other = simulate(Plant(scenario.plant_spec()), scenario.controller(spec),
                     scenario.reference(), scenario.run_config(spec))  # fmt: skip
    assert metrics_of(other).iae_total_rad != row["iae_total_rad"]


_FLAKY_MARK: dict[str, int] = {}


def always_fails_for_g00001(task: RunTask) -> list[dict]:
    if any(v.key == "g00001" for v in task.variants):
        raise RuntimeError("injected failure")
    return run_task(task)


def fails_once(task: RunTask) -> list[dict]:
    key = task.variants[0].key
    _FLAKY_MARK[key] = _FLAKY_MARK.get(key, 0) + 1
    if _FLAKY_MARK[key] == 1:
        raise RuntimeError("first attempt fails")
    return run_task(task)


def test_a_failing_task_is_retried_once_then_recorded_failed(tmp_path) -> None:
    s = grid_study(runs_per_task=2)
    outcome = run_study(s, tmp_path, SerialExecutor(), False, task_fn=always_fails_for_g00001)
    status = {r["run_id"]: (r["status"], r["error"]) for r in outcome.rows}
    assert status["g00000/pd"][0] == "complete" and status["g00000/fuzzy_pid"][0] == "complete"
    assert status["g00001/pd"] == ("failed", "RuntimeError: injected failure")
    assert outcome.summary["status"]["failed"] == 2
    table = pq.read_table(outcome.parquet_path)
    assert table.column("status").to_pylist().count("failed") == 2
    # rerun: only the failed runs are tried again, and now they succeed
    again = run_study(s, tmp_path, SerialExecutor(), False)
    assert again.simulated == 2 and again.summary["status"]["complete"] == 4


def test_a_task_that_fails_once_succeeds_on_retry(tmp_path) -> None:
    _FLAKY_MARK.clear()
    outcome = run_study(grid_study(), tmp_path, SerialExecutor(), False, task_fn=fails_once)
    assert outcome.summary["status"] == {"complete": 4, "diverged": 0, "failed": 0}
    assert set(_FLAKY_MARK.values()) == {2}


def interrupt_after_first(task: RunTask) -> list[dict]:
    if task.variants[0].key != "g00000":
        raise KeyboardInterrupt
    return run_task(task)


def test_an_interrupted_study_resumes_and_equals_an_uninterrupted_one(tmp_path) -> None:
    s = grid_study(runs_per_task=2)
    with pytest.raises(Interrupted, match="rerun the same command"):
        run_study(s, tmp_path / "cut", SerialExecutor(), False, task_fn=interrupt_after_first)
    journal = tmp_path / "cut" / "g.rows.jsonl"
    assert len(journal.read_text().splitlines()) == 1 + 2
    assert not (tmp_path / "cut" / "g.parquet").exists()
    resumed = run_study(s, tmp_path / "cut", SerialExecutor(), False)
    assert resumed.simulated == 2
    whole = run_study(s, tmp_path / "whole", SerialExecutor(), False)
    assert pq.read_table(resumed.parquet_path).equals(pq.read_table(whole.parquet_path))


def test_a_journal_of_another_study_is_refused(tmp_path) -> None:
    run_study(grid_study(), tmp_path, SerialExecutor(), False)
    edited = grid_study(set={"duration": 0.3})
    with pytest.raises(StudyError, match="another version of study"):
        run_study(edited, tmp_path, SerialExecutor(), False)


def test_recordings_of_chosen_runs_reproduce_their_rows(tmp_path) -> None:
    s = grid_study()
    outcome = run_study(s, tmp_path, SerialExecutor(), False)
    paths = record_runs(s, outcome.rows, ["best", "worst"], tmp_path)
    assert len(paths) == 4  # best and worst of each controller
    pd_rows = sorted((r for r in outcome.rows if r["controller"] == "pd"),
                     key=lambda r: r["iae_total_rad"])  # fmt: skip
    best = next(p for p in paths if "best" in p.name and "pd" in p.name.split("-")[-1])
    (run,) = read_recording(best).metrics["runs"]
    assert run["iae_total_rad"] == pd_rows[0]["iae_total_rad"]
    assert run["iae_rad"] == pd_rows[0]["iae_rad"]


def test_table4_figures_stay_only_on_rows_of_runs_as_long_as_the_tables(tmp_path) -> None:
    """reference_iae_rad holds the paper's figures of 4 s runs: the Parquet row of a 0.1 s run
    leaves it empty, the row of a 4 s run carries the scenario file's figures."""
    s = grid_study(name="ref", controllers=["pd"], grid={"duration": [0.1, 4.0]})
    outcome = run_study(s, tmp_path, SerialExecutor(), show_progress=False)
    rows = {r["duration"]: r for r in pq.read_table(outcome.parquet_path).to_pylist()}
    paper = yaml.safe_load(Path(BASE).read_text())["controllers"][0]
    assert paper["name"] == "pd"
    assert rows[4.0]["reference_iae_rad"] == paper["reference_iae_rad"]
    assert rows[0.1]["reference_iae_rad"] is None


def test_the_summary_says_how_long_the_study_took_and_at_what_rate(tmp_path) -> None:
    before = time.perf_counter()
    outcome = run_study(grid_study(), tmp_path, SerialExecutor(), show_progress=False)
    elapsed = time.perf_counter() - before
    timing = json.loads(outcome.summary_path.read_text())["timing"]
    assert timing["runs_simulated"] == timing["runs"] == 4
    assert 0 < timing["wall_s"] <= elapsed
    assert timing["runs_per_s"] * timing["wall_s"] == pytest.approx(4, rel=1e-9)
    assert format_summary(outcome.summary).splitlines()[-1] == (
        f"simulated 4 runs in {timing['wall_s']:.1f} s ({timing['runs_per_s']:.2f} runs/s)"
    )
    # Resumed with every run finished: nothing simulated, and the footer says so.
    again = run_study(grid_study(), tmp_path, SerialExecutor(), show_progress=False)
    assert again.summary["timing"]["runs_simulated"] == 0
    assert format_summary(again.summary).splitlines()[-1].startswith("simulated no run in ")


def test_the_summary_names_the_integrator_each_run_ran_on(tmp_path) -> None:
    """A study that sweeps the physics integrator (or sets the fast one) says in its summary
    and its printed footer how many runs each integrator ran; the rows differ between them."""
    s = grid_study("integ", grid={"plant.integrator": ["RK4", "implicitfast"]})
    outcome = run_study(s, tmp_path, SerialExecutor(), show_progress=False)
    assert outcome.summary["integrators"] == {"RK4": 2, "implicitfast": 2}
    assert "physics integrator: RK4 (2 runs), implicitfast (2 runs)" in format_summary(
        outcome.summary
    )
    iae = {r["run_id"]: r["iae_total_rad"] for r in outcome.rows}
    assert len(set(iae.values())) == 4
    fast_set = parse_study(
        {**{"name": "fast", "scenario": BASE, "controllers": ["pd"], "grid": {"seed": [1]}},
         "set": {"duration": 0.1, "plant.integrator": "Euler"}},
        "<fast>",
    )  # fmt: skip
    done = run_study(fast_set, tmp_path / "f", SerialExecutor(), show_progress=False)
    assert done.summary["integrators"] == {"Euler": 1}


def test_auto_task_size_amortises_the_step_bounds_memory_and_feeds_every_worker() -> None:
    # 10,000 runs of 4 s at 1 kHz on 2 workers: the full size (64 x 4001 run-steps fit in 2**18).
    assert auto_runs_per_task(10_000, 4001, 2) == AUTO_RUNS_PER_TASK == 64
    # Long runs: at most AUTO_RUN_STEPS_PER_TASK run-steps a task (20 s runs: 13 x 20001).
    assert auto_runs_per_task(10_000, 20_001, 2) == AUTO_RUN_STEPS_PER_TASK // 20_001 == 13
    assert auto_runs_per_task(10_000, 600_001, 2) == 1  # one 10-minute run is a task alone
    # Small studies: at least two tasks per worker (9 runs on 2 workers: tasks of 3).
    assert auto_runs_per_task(9, 4001, 2) == 3
    assert auto_runs_per_task(1, 4001, 8) == 1


def test_a_study_without_runs_per_task_sizes_its_tasks_itself_and_a_bad_size_is_named() -> None:
    data = {
        "name": "auto", "scenario": BASE, "set": {"duration": 4.0},
        "controllers": ["pd"],
        "random": {"samples": 1000, "seed": 1,
                   "parameters": {"plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.2}}},
    }  # fmt: skip
    auto = parse_study(data, "<auto>")
    assert auto.spec.runs_per_task == "auto"
    assert runs_per_task_for(auto, SerialExecutor(), None) == 64
    assert runs_per_task_for(auto, SerialExecutor(), 5) == 5  # the command line's wins
    fixed = parse_study({**data, "runs_per_task": 16}, "<fixed>")
    assert runs_per_task_for(fixed, SerialExecutor(), None) == 16
    with pytest.raises(StudyError, match=r"runs_per_task: must be .auto. or a whole number"):
        parse_study({**data, "runs_per_task": "fast"}, "<bad>")
