"""delta_sim.experiment.identified: `model: {identified: PATH}` in a scenario file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import delta_sim
from delta_sim.experiment.scenario import ScenarioError, load_scenario
from delta_sim.identification import base
from delta_sim.model import regressor

ROOT = Path(__file__).resolve().parent.parent


def _write_model(path: Path, beta: np.ndarray, independent: tuple[int, ...]) -> None:
    rows = [{"name": f"b{k}", "iv": float(v)} for k, v in enumerate(beta)]
    doc = {"method": "iv", "base_parameters": rows, "base_map": {"independent": list(independent)}}
    path.write_text(yaml.safe_dump(doc))


def _scenario_file(
    tmp_path: Path, model_path: str, kinds: tuple[str, ...] = ("pd", "pid"), **changes: object
) -> Path:
    data = yaml.safe_load((ROOT / "scenarios" / "nominal.yaml").read_text())
    data["controllers"] = [c for c in data["controllers"] if c["kind"] in kinds]
    data["duration"] = 0.5
    data["hold_compensation"] = False
    data.update(changes)
    data["model"] = {"identified": model_path}
    path = tmp_path / "sub" / "scenario.yaml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(yaml.safe_dump(data))
    return path


def _paper_model(tmp_path: Path, plain: delta_sim.Scenario) -> None:
    b = base.structural_base(plain.plant_spec().params.geometry)
    _write_model(tmp_path / "model.yaml", b.of(regressor.paper_parameters(plain.model_params())),
                 b.independent)  # fmt: skip


def test_the_papers_parameters_as_an_identification_give_the_papers_runs(tmp_path: Path) -> None:
    plain = load_scenario("scenarios/nominal.yaml").replace(hold_compensation=False, duration=0.5)
    _paper_model(tmp_path, plain)
    scenario = load_scenario(_scenario_file(tmp_path, "../model.yaml"))  # relative to the file
    plain = plain.replace(controllers=[c.model_dump() for c in scenario.controllers])
    ours, theirs = delta_sim.run(scenario), delta_sim.run(plain)
    for name in ("pd", "pid"):
        assert np.max(np.abs(ours[name].tau - theirs[name].tau)) < 1e-9
        assert ours[name].q.shape == theirs[name].q.shape


def test_every_kind_on_the_identified_model_is_the_scenarios_law_saturated_and_held(
    tmp_path: Path,
) -> None:
    """PD, PID, Fuzzy-PD and Fuzzy-PID on the paper's parameters given as an identification run
    as on the paper's model (fastmodel and the fuzzy engine against the regressor and the
    supervisor's own call): with the hold correction on and a torque limit low enough that the
    commands saturate, so the anti-windup and the clipping are compared too."""
    kinds = ("pd", "pid", "fuzzy_pd", "fuzzy_pid")
    plant = {"fidelity": "ideal", "torque_limit": 1.5}
    _paper_model(tmp_path, load_scenario("scenarios/nominal.yaml"))
    path = _scenario_file(tmp_path, "../model.yaml", kinds, hold_compensation=True, plant=plant)
    scenario = load_scenario(path)
    plain = scenario.replace(model={})
    ours, theirs = delta_sim.run(scenario), delta_sim.run(plain)
    for name in ("pd", "pid", "fuzzy_pd", "fuzzy_pid"):
        a, b = ours[name], theirs[name]
        assert a.n == b.n and b.complete
        saturated = np.mean(np.abs(b.tau_command) > 1.5 + 1e-12)
        assert saturated > 0.01, (name, saturated)
        assert np.max(np.abs(a.tau - b.tau)) < 1e-8, name
        assert np.max(np.abs(a.tau_command - b.tau_command)) < 1e-8, name
        assert np.nanmax(np.abs(a.gains - b.gains)) < 1e-8, name


def test_missing_or_bad_model_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"model\.identified: no such file .*nowhere\.yaml"):
        load_scenario(_scenario_file(tmp_path, "nowhere.yaml"))
    (tmp_path / "sub" / "bad.yaml").write_text("method: iv\n")
    with pytest.raises(ScenarioError, match=r"is not an identified\.yaml"):
        load_scenario(_scenario_file(tmp_path, "bad.yaml"))
