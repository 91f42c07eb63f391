"""delta_sim.model.regressor: tau = Y @ pi against the virtual-work model, column by column."""

from __future__ import annotations

import numpy as np
import pytest

from delta_sim.model import dynamics, kinematics, regressor
from delta_sim.model.params import Masses, RobotParams

PAPER = RobotParams()


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = np.array([0.0, 0.0, -0.29]) + rng.uniform(-0.06, 0.06, (n, 3))
    q = kinematics.actuated_angles(p, PAPER.geometry)
    return q, rng.normal(0.0, 2.0, (n, 3)), rng.normal(0.0, 20.0, (n, 3))


def test_paper_parameters_reproduce_inverse_dynamics_at_random_states() -> None:
    q, qd, qdd = _states(200, 1)
    tau = regressor.predicted_torque(regressor.paper_parameters(PAPER), q, qd, qdd, PAPER.geometry)
    reference = dynamics.inverse_dynamics(q, qd, qdd, PAPER)
    assert np.max(np.abs(tau - reference)) < 1e-10


@pytest.mark.parametrize(
    "masses", [Masses(m_p=1.3, m_a=0.7, m_b=0.05), Masses(m_p=0.0, m_a=0.2, m_b=0.3, g=9.81)]
)
def test_other_masses_are_the_same_linear_map(masses: Masses) -> None:
    params = RobotParams(masses=masses)
    q, qd, qdd = _states(50, 2)
    tau = regressor.predicted_torque(
        regressor.paper_parameters(params), q, qd, qdd, params.geometry, masses.g
    )
    assert np.max(np.abs(tau - dynamics.inverse_dynamics(q, qd, qdd, params))) < 1e-10


def test_mass_columns_are_the_models_unit_mass_responses() -> None:
    """The platform column is inverse dynamics with only the platform's mass (1 kg); the link
    columns those of a link alone: MX g cos q from the potential's derivative by differences."""
    q, qd, qdd = _states(30, 3)
    y = regressor.regressor(q, qd, qdd, PAPER.geometry)
    unit_platform = RobotParams(masses=Masses(m_p=1.0, m_a=0.0, m_b=0.0))
    expected = dynamics.inverse_dynamics(q, qd, qdd, unit_platform)
    assert np.allclose(y[..., regressor.parameter_index("MP")], expected, atol=1e-12)
    # gravity of the links: V = g MX sum(sin q); dV/dq by central differences
    step = 1e-6
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = step
        dv = 9.8 * (np.sin(q + dq) - np.sin(q - dq)).sum(axis=-1) / (2 * step)
        assert np.allclose(y[:, j, regressor.parameter_index(f"MX{j + 1}")], dv, atol=1e-8)


def test_friction_columns() -> None:
    q, qd, qdd = _states(10, 4)
    qd[0, 1] = 0.0
    y = regressor.regressor(q, qd, qdd, PAPER.geometry)
    fc, fv, off = (regressor.parameter_index(f"{n}2") for n in ("FC", "FV", "OFF"))
    assert np.array_equal(y[:, 1, fc], np.sign(qd[:, 1])) and y[0, 1, fc] == 0.0
    assert np.array_equal(y[:, 1, fv], qd[:, 1])
    assert np.array_equal(y[:, 1, off], np.ones(10))
    assert not y[:, [0, 2]][..., [fc, fv, off]].any()  # joint 2's friction acts on joint 2 only


def test_bad_parameter_vector_is_named() -> None:
    q, qd, qdd = _states(2, 5)
    with pytest.raises(ValueError, match="22 values"):
        regressor.predicted_torque(np.ones(5), q, qd, qdd, PAPER.geometry)
    with pytest.raises(KeyError, match="ZZ1"):
        regressor.parameter_index("ZZ4")
