"""Initial conditions: a joint-space start assembles the plant at q_d(0) + c with the
reference's joint rates (or at rest), checked on the MuJoCo plant itself; bad starts are
refused with a message naming the field."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from delta_sim.experiment.scenario import ScenarioError, parse_scenario
from delta_sim.model.trajectory import joint_reference, paper_eq37
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.initial import InitialCondition, initial_state

BASE = yaml.safe_load(
    (Path(__file__).parent.parent / "scenarios" / "table4" / "weight_joint_offset.yaml").read_text()
)


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(PlantSpec())


@pytest.mark.parametrize("branch", ["out", "in"])
@pytest.mark.parametrize("kind", ["on_trajectory", "rest"])
def test_joint_offset_assembles_the_plant_at_the_offset_joint_angles(plant, params, branch, kind):
    offset = (0.12, -0.07, 0.2)
    start = InitialCondition(kind=kind, joint_offset=offset)
    p0, pdot0 = initial_state(start, paper_eq37(), params.geometry, branch)
    plant.reset(p0, pdot0, branch=branch)
    ref = joint_reference(paper_eq37(), 0.0, params.geometry, branch)
    np.testing.assert_allclose(plant.q, ref.q + np.array(offset), rtol=0, atol=1e-9)
    rates = ref.qdot if kind == "on_trajectory" else np.zeros(3)
    np.testing.assert_allclose(plant.qdot, rates, rtol=0, atol=1e-9)
    assert plant.loop_closure_error() < 1e-9


def test_a_cartesian_start_is_unchanged(params) -> None:
    p0, pdot0 = initial_state(
        InitialCondition(kind="rest", offset=(0.01, 0.0, 0.0)), paper_eq37(), params.geometry, "out"
    )
    np.testing.assert_allclose(p0, paper_eq37()(0.0).p + np.array([0.01, 0.0, 0.0]))
    np.testing.assert_array_equal(pdot0, np.zeros(3))


def test_both_offsets_at_once_are_refused() -> None:
    with pytest.raises(ValueError, match="not both"):
        InitialCondition(offset=(0.01, 0, 0), joint_offset=(0.1, 0.1, 0.1))
    data = copy.deepcopy(BASE)
    data["initial"]["offset"] = [0.01, 0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"initial: .*joint_offset .*exclude each other"):
        parse_scenario(data, "scenarios/bad.yaml")


def test_an_unreachable_joint_offset_is_a_scenario_error_naming_the_field() -> None:
    data = copy.deepcopy(BASE)
    data["initial"]["joint_offset"] = [2.0, 2.0, 2.0]
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "scenarios/bad.yaml")
    message = str(info.value)
    assert message.startswith("scenarios/bad.yaml: initial.joint_offset [2.0, 2.0, 2.0] rad")
    assert "no assembly" in message


def test_the_scenario_passes_the_joint_offset_to_the_run() -> None:
    scenario = parse_scenario(copy.deepcopy(BASE), "weight_joint_offset.yaml")
    config = scenario.run_config(scenario.controllers[0])
    assert config.initial == InitialCondition("on_trajectory", joint_offset=(0.2245,) * 3)
