"""delta_sim.identification.base: the identifiable combinations of the standard parameters."""

from __future__ import annotations

import numpy as np

from delta_sim.identification import base
from delta_sim.model import regressor
from delta_sim.model.params import RobotParams

PAPER = RobotParams()


def test_sixteen_base_parameters_rod_masses_fold_into_links_and_platform() -> None:
    b = base.structural_base(PAPER.geometry)
    assert b.count == 16
    kept = {regressor.PARAMETER_NAMES[k] for k in b.independent}
    assert kept == {f"{n}{i}" for i in (1, 2, 3) for n in ("ZZ", "MX", "FC", "FV", "OFF")} | {"MP"}
    a = PAPER.geometry.a
    # closed form: ZZ_iR = ZZ_i + a^2 MB_i, MX_iR = MX_i + a MB_i, MPR = MP + sum MC_i
    names = dict(zip(b.short_names, b.names, strict=True))
    assert names["ZZ1R"] == f"ZZ1 + {a**2:.6g} MB1"
    assert names["MX2R"] == f"MX2 + {a:.6g} MB2"
    assert names["MPR"] == "MP + MC1 + MC2 + MC3"


def test_the_map_reproduces_every_torque_at_states_it_was_not_built_from() -> None:
    b = base.structural_base(PAPER.geometry, seed=0)
    q, qd, qdd = base.random_states(100, PAPER.geometry, seed=7)
    y = regressor.regressor(q, qd, qdd, PAPER.geometry)
    pi = np.random.default_rng(3).uniform(0.01, 1.0, regressor.N_PARAMETERS)
    assert np.allclose(b.columns(y) @ b.of(pi), y @ pi, rtol=0, atol=1e-11)


def test_paper_base_parameters_in_closed_form() -> None:
    b = base.structural_base(PAPER.geometry)
    beta = dict(zip(b.short_names, b.of(regressor.paper_parameters(PAPER)), strict=True))
    m, a = PAPER.masses, PAPER.geometry.a
    assert np.isclose(beta["ZZ1R"], (m.m_a / 3 + m.m_b) * a**2, rtol=1e-12)  # Eq. 18
    assert np.isclose(beta["MX3R"], (m.m_a / 2 + m.m_b) * a, rtol=1e-12)  # Eq. 16
    assert np.isclose(beta["MPR"], m.m_p + 3 * m.m_b, rtol=1e-12)  # Eq. 19


def test_an_unexcited_column_is_dependent_with_nothing_folded_into_it() -> None:
    q, qd, qdd = base.random_states(50, PAPER.geometry, seed=1)
    qd[:] = np.abs(qd)  # never reverses: Coulomb friction and the offset are the same columns
    w = regressor.regressor(q, qd, qdd, PAPER.geometry).reshape(-1, regressor.N_PARAMETERS)
    b = base.base_parameters(w)
    assert b.count == 13
    assert {regressor.PARAMETER_NAMES[k] for k in b.dependent} >= {"OFF1", "OFF2", "OFF3"}
