"""Whole scenarios through run_scenario: determinism of files, divergence kept and marked,
and a 60 s run with bounded loop closure and flat memory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from delta_sim.cli.main import main
from delta_sim.experiment import runner as experiment
from delta_sim.experiment.runner import run_scenario
from delta_sim.experiment.scenario import load_scenario, parse_scenario
from delta_sim.recording import read_recording

ROOT = Path(__file__).parent.parent
FAULTS = yaml.safe_load((ROOT / "scenarios" / "faults.yaml").read_text())


def _short(data: dict, **changes) -> dict:
    return {**data, "duration": 0.4, **changes}


def test_same_scenario_and_seed_give_bit_identical_metrics_and_signals(tmp_path) -> None:
    outcomes = []
    for folder, seed in (("a", 42), ("b", 42), ("c", 43)):
        scenario = parse_scenario(_short(FAULTS, seed=seed), "faults")
        outcomes.append(run_scenario(scenario, tmp_path / folder, show_progress=False))
    runs = [json.loads(o.metrics_path.read_text())["runs"] for o in outcomes]
    assert runs[0] == runs[1] and runs[0] != runs[2]
    recorded = [read_recording(o.rrd_path).runs for o in outcomes]
    for name in recorded[0]:
        for field in ("q", "qdot", "tau", "gains", "p", "loop_closure"):
            a, b = getattr(recorded[0][name], field), getattr(recorded[1][name], field)
            np.testing.assert_array_equal(a, b)
        assert not np.array_equal(recorded[0][name].q, recorded[2][name].q)


def test_divergence_is_written_marked_incomplete_and_exits_1(tmp_path, capsys) -> None:
    data = _short(FAULTS, duration=3.0)
    data["faults"] = {"actuator_losses": [{"time": 0.3, "joint": 1}]}
    path = tmp_path / "lost.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "run incomplete: pd: stopped at t = " in err and "joint error" in err
    document = json.loads((tmp_path / "out" / "faults.metrics.json").read_text())
    assert document["complete"] is False
    assert all(not r["complete"] and r["status"] == "diverged" for r in document["runs"])
    contents = read_recording(tmp_path / "out" / "faults.rrd")
    for run in document["runs"]:
        signals = contents.runs[run["controller"]]
        assert signals.status == "diverged" and 0.3 < signals.t[-1] < 3.0
        assert np.all(signals.tau[signals.t >= 0.3, 0] == 0.0)


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def test_a_60_s_scenario_completes_with_bounded_loop_closure_and_flat_memory(
    tmp_path, monkeypatch
) -> None:
    scenario = load_scenario(ROOT / "scenarios" / "faults.yaml")
    data = scenario.model_dump(mode="json")
    data.update(duration=60.0, controllers=[data["controllers"][0]])
    scenario = parse_scenario(data, "faults 60 s")
    samples: list[int] = []

    original = experiment.simulate_batch

    def sampling(*args, **kwargs):
        progress = kwargs.pop("progress", None)

        def hook(k: int) -> None:
            if k in (10_000, 59_900):
                samples.append(_rss_bytes())
            if progress is not None:
                progress(k)

        return original(*args, progress=hook, **kwargs)

    monkeypatch.setattr(experiment, "simulate_batch", sampling)
    outcome = experiment.run_scenario(scenario, tmp_path, show_progress=False)
    (metrics,) = outcome.metrics
    assert metrics.complete and metrics.duration_s == 60.0
    assert metrics.max_loop_closure_m < 1e-5
    # Every signal is preallocated: from 10 s to 60 s the process must not grow.
    assert len(samples) == 2 and samples[1] - samples[0] < 8 * 2**20


def test_run_computes_without_writing_and_run_scenario_writes_the_same_numbers(
    tmp_path, monkeypatch
) -> None:
    scenario = parse_scenario(_short(FAULTS), "faults")
    monkeypatch.chdir(tmp_path)
    results = experiment.run(scenario)
    assert list(tmp_path.iterdir()) == []
    assert [r.controller for r in results.results] == ["pd", "pid"]
    assert results["pid"] is results.results[1] and results.complete
    outcome = run_scenario(scenario, tmp_path / "out", show_progress=False)
    assert [m.to_dict() for m in outcome.metrics] == [m.to_dict() for m in results.metrics]
    written = json.loads(outcome.metrics_path.read_text())["runs"]
    assert written == [m.to_dict() for m in results.metrics]
    rrd, metrics = experiment.write_results(results, tmp_path / "again", "faults.yaml")
    assert json.loads(metrics.read_text())["runs"] == written and rrd.stat().st_size > 0
