"""delta_sim.identification.comparison: the three models through the same law, paired."""

from __future__ import annotations

import numpy as np

from delta_sim.experiment.scenario import load_scenario
from delta_sim.identification import base, comparison, truth
from delta_sim.model import regressor


def test_on_the_ideal_plant_paper_true_and_a_perfect_identification_agree() -> None:
    scenario = load_scenario("scenarios/nominal.yaml").replace(duration=0.3)
    b = base.structural_base(scenario.plant_spec().params.geometry)
    perfect = b.of(truth.true_parameters(scenario.plant_spec()))
    result = comparison.compare_models(scenario, b, perfect)
    assert set(result.iae) == {c.name for c in scenario.controllers} and result.complete
    assert {"fuzzy_pd", "fuzzy_pid"} <= set(result.iae)  # every kind, not only pd and pid
    for row in result.iae.values():
        assert row["identified"] == row["true"] == row["paper"]


def test_a_wrong_model_costs_iae() -> None:
    scenario = load_scenario("scenarios/nominal.yaml").replace(duration=0.5)
    b = base.structural_base(scenario.plant_spec().params.geometry)
    wrong = b.of(regressor.paper_parameters(scenario.model_params())) * 1.5
    row = comparison.compare_models(scenario, b, wrong).iae["pd"]
    assert row["identified"] > row["true"]
    assert np.isclose(row["paper"], row["true"])
