"""delta_sim.identification.plants: random plants and the paired summary."""

from __future__ import annotations

import numpy as np

from delta_sim.experiment.scenario import load_scenario
from delta_sim.identification import plants


def test_random_plants_are_seeded_and_within_the_ranges() -> None:
    scenario = load_scenario("scenarios/identification.yaml")
    a = plants.random_plant(scenario, np.random.default_rng(5))
    b = plants.random_plant(scenario, np.random.default_rng(5))
    assert a.model_dump() == b.model_dump()
    assert 0.0 <= a.plant.payload <= 0.2 and 0.0 <= a.plant.friction_loss <= 0.02
    m = a.plant.robot.masses
    assert 0.36 <= m.m_p <= 0.44 and 0.27 <= m.m_a <= 0.33 and 0.09 <= m.m_b <= 0.11
    assert a.model_dump()["controllers"] == scenario.model_dump()["controllers"]


def test_summary_pairs_the_plants() -> None:
    rows = [
        {"iae": {"pd": {"paper": p, "identified": i, "true": 0.01}}}
        for p, i in ((1.0, 0.2), (0.8, 0.3), (0.9, 1.0))
    ]
    s = plants.PlantsComparison(rows, seed=0).summary()["pd"]
    assert np.isclose(s["change"], np.mean([0.2 - 1.0, 0.3 - 0.8, 1.0 - 0.9]))
    assert np.isclose(s["identified_better"], 2 / 3)
    assert s["change_low"] <= s["change"] <= s["change_high"]
