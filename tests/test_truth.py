"""delta_sim.identification.truth: the plant's parameters read from its MuJoCo model."""

from __future__ import annotations

import numpy as np

from delta_sim.identification import truth
from delta_sim.model import regressor
from delta_sim.model.params import RobotParams
from delta_sim.plant.actuation import Actuation, DCMotor, Friction
from delta_sim.plant.plant import PlantSpec


def test_ideal_plant_is_the_papers_model() -> None:
    spec = PlantSpec()
    assert np.allclose(
        truth.true_parameters(spec), regressor.paper_parameters(spec.params), atol=1e-12
    )
    assert abs(truth.rod_inertia_deficit(spec)) < 1e-15


def test_realistic_plant_adds_armature_rotor_friction_and_payload() -> None:
    motor = DCMotor()
    spec = PlantSpec(
        fidelity="realistic", damping=0.02, friction_loss=0.01, armature=2e-4, payload=0.1,
        actuation=Actuation(motor=motor, friction=Friction(coulomb=0.2, viscous=0.05)),
    )  # fmt: skip
    pi = dict(zip(regressor.PARAMETER_NAMES, truth.true_parameters(spec), strict=True))
    m, a = RobotParams().masses, RobotParams().geometry.a
    assert np.isclose(
        pi["ZZ2"], m.m_a * a**2 / 3 + 2e-4 + motor.rotor_inertia * motor.gear_ratio**2
    )
    assert np.isclose(pi["MX1"], m.m_a * a / 2) and np.isclose(pi["MP"], m.m_p + 0.1)
    assert np.isclose(pi["FC3"], 0.21) and np.isclose(pi["FV3"], 0.07)
    b = RobotParams().geometry.b
    assert np.isclose(truth.rod_inertia_deficit(spec), -m.m_b * b**2 / 6)


def test_lumped_truth_is_the_ideal_plant_and_misses_the_realistic_rods_inertia() -> None:
    """The ideal plant's rods are two end masses: the lumped model is exact there. Uniform rods
    carry a third of the inertia across them that end masses would: M_eff is smaller."""
    mean, worst = truth.mass_matrix_mismatch(PlantSpec(), n=5)
    assert worst < 1e-8
    mean, worst = truth.mass_matrix_mismatch(PlantSpec(fidelity="realistic"), n=5)
    assert 0.03 < mean <= worst < 0.2
