"""delta_sim.identification.experiment on the ideal plant: physics-consistency test of the
method (closed-loop excitation on MuJoCo, exact sensing, no noise, against the MJCF's truth)."""

from __future__ import annotations

import numpy as np
import pytest

from delta_sim.experiment.scenario import load_scenario
from delta_sim.identification import experiment
from delta_sim.model import regressor


@pytest.fixture(scope="module")
def ideal() -> experiment.Identification:
    # Ideal plant, ideal sensing, at a 0.25 ms step under a 4 kHz command. The loop closures are
    # soft constraints that lag a step of the held torque by a few ms (MuJoCo's solref time
    # constant, 2 ms): each command step leaves a transient in the acceleration, of about 1 % of
    # the step's share of it on limbs 1 and 3. At 1 kHz and 1 ms that shows in ZZ1R and ZZ3R at
    # 8.4e-4 and 1.3e-3; at 1 kHz and 0.25 ms 1.1e-4 and 1.6e-4; with the 4 kHz command's
    # four times smaller steps, below 1e-4 (docs/identification.md).
    scenario = load_scenario("scenarios/nominal.yaml").replace(
        timestep=0.00025, control_rate=4000.0
    )
    # no command delay here: a stiffer PD (kd/M ~ 1000 rad/s) tracks the excitation closer
    pd = experiment.IdentificationPD(kp=400.0, kd=40.0)
    # frictionless: no stiction, so no row near rest is left out (min_speed 0)
    return experiment.identify(scenario, friction=False, exact=True, pd=pd, min_speed=0.0)


def test_physics_consistency_ideal_plant_recovers_its_base_parameters(
    ideal: experiment.Identification,
) -> None:
    errors = np.abs(ideal.estimates["ols"].beta / ideal.true_beta - 1)
    rel = dict(zip(ideal.base.short_names, errors, strict=True))
    # Every base parameter to 1e-4 relative (measured: at most 7.1e-5, ZZ3R).
    assert max(rel.values()) < 1e-4, rel


def test_physics_consistency_fit_is_as_good_as_the_truth(ideal: experiment.Identification) -> None:
    """On the validation run the identified model predicts the plant's torques as closely as the
    plant's true parameters do: both to 1e-5 of the torque's RMS (measured 7.6e-7 and 4.7e-7;
    what is left is the loop closures' lag, not the fit)."""
    assert np.allclose(ideal.true_beta, ideal.paper_beta, rtol=1e-12)  # paper == truth here
    assert ideal.validation_rms["paper"] < 1e-5 * ideal.validation_torque_rms
    assert ideal.validation_rms["ols"] < 1e-5 * ideal.validation_torque_rms


def test_yaml_document_names_every_base_parameter(ideal: experiment.Identification) -> None:
    doc = experiment.document(ideal, "scenarios/nominal.yaml")
    assert [r["name"] for r in doc["base_parameters"]] == list(ideal.base.short_names)
    assert len(doc["base_map"]["T"][0]) == regressor.N_PARAMETERS
