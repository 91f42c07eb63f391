"""delta_sim.control.base_model: computed torque on a base-parameter model."""

from __future__ import annotations

import numpy as np
import pytest

import delta_sim
from delta_sim.control import base_model as controller
from delta_sim.experiment.scenario import load_scenario
from delta_sim.identification import base
from delta_sim.model import regressor


def test_on_the_papers_parameters_it_is_the_scenarios_computed_torque() -> None:
    """Same law, another implementation: the regressor instead of M-hat, H-hat (fastmodel)."""
    scenario = load_scenario("scenarios/nominal.yaml").replace(
        hold_compensation=False, duration=0.5
    )
    spec = scenario.controllers[0]  # pd
    b = base.structural_base(scenario.plant_spec().params.geometry)
    beta = b.of(regressor.paper_parameters(scenario.model_params()))
    mine = controller.BaseModelComputedTorque(
        beta, b.independent, scenario.model_params().geometry, spec.gains.kp, spec.gains.kd
    )
    results = delta_sim.run(scenario.replace(controllers=[spec.model_dump()]), {"mine": mine})
    assert np.max(np.abs(results["pd"].tau - results["mine"].tau)) < 1e-9


def test_coulomb_feedforward_follows_the_references_direction() -> None:
    scenario = load_scenario("scenarios/nominal.yaml")
    b = base.structural_base(scenario.plant_spec().params.geometry)
    beta = np.zeros(b.count)
    beta[b.short_names.index("FC2")] = 0.3
    c = controller.BaseModelComputedTorque(
        beta, b.independent, scenario.model_params().geometry, 0.0, 0.0
    )
    q = delta_sim.model.kinematics.actuated_angles(
        [0.0, 0.0, -0.29], scenario.model_params().geometry
    )
    ref = delta_sim.model.kinematics.JointMotion(
        q=q, qdot=np.array([0.0, -1.0, 0.0]), qddot=np.zeros(3)
    )
    out = c(q, np.array([0.0, 2.0, 0.0]), ref, 0.001)  # measured rate the other way
    assert np.allclose(out.tau, [0.0, -0.3, 0.0])


def test_wrong_parameter_count_is_named() -> None:
    scenario = load_scenario("scenarios/nominal.yaml")
    b = base.structural_base(scenario.plant_spec().params.geometry)
    with pytest.raises(ValueError, match="16 base parameters"):
        controller.BaseModelComputedTorque(
            np.zeros(3), b.independent, scenario.model_params().geometry, 1, 1
        )
