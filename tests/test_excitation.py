"""delta_sim.identification.excitation: Fourier excitations, their limits and the first bad time."""

from __future__ import annotations

import numpy as np

from delta_sim.identification import excitation
from delta_sim.model.params import RobotParams

PAPER = RobotParams()
CENTRE = (0.0, 0.0, -0.29)


def _random(scale: float, seed: int = 0, harmonics: int = 4) -> excitation.FourierExcitation:
    free = np.random.default_rng(seed).normal(0, scale, 6 * (harmonics - 1))
    a, b = excitation.free_to_coefficients(free, harmonics)
    return excitation.FourierExcitation(CENTRE, 2.0, a, b)


def test_starts_and_ends_at_rest_at_its_centre() -> None:
    e = _random(0.05)
    for t in (0.0, 2.0, 4.0):
        m = e(np.array([t]))
        assert np.allclose(m.p, CENTRE, atol=1e-12)
        assert np.allclose(m.pdot, 0, atol=1e-12) and np.allclose(m.pddot, 0, atol=1e-12)


def test_velocity_and_acceleration_are_the_derivatives_of_the_position() -> None:
    e = _random(0.05, seed=1)
    t = np.linspace(0.1, 1.9, 50)
    h = 1e-5
    assert np.allclose(e(t).pdot, (e(t + h).p - e(t - h).p) / (2 * h), atol=1e-7)
    assert np.allclose(e(t).pddot, (e(t + h).pdot - e(t - h).pdot) / (2 * h), atol=1e-5)


def test_limits_report_the_first_bad_time() -> None:
    t = np.arange(0, 2.0, 0.001)
    small = _random(0.005, seed=2)
    assert excitation.excitation_problem(small, t, PAPER, excitation.ExcitationLimits()) is None
    fast = excitation.excitation_problem(small, t, PAPER, excitation.ExcitationLimits(speed=0.05))
    assert fast is not None and "speed limit 0.05 rad/s at t = " in fast
    # the first time is the first instant any joint is faster than the limit (independent check)
    from delta_sim.model import kinematics

    m = small(t)
    qd = kinematics.joint_motion(m.p, m.pdot, m.pddot, PAPER.geometry).qdot
    first = t[np.argmax(np.any(np.abs(qd) > 0.05, axis=1))]
    assert f"t = {first:.3f} s" in fast
    huge = excitation.excitation_problem(
        _random(2.0, seed=3), t, PAPER, excitation.ExcitationLimits()
    )
    assert huge is not None and ("leaves the workspace" in huge or "singularity" in huge)
    heavy = excitation.excitation_problem(small, t, PAPER, excitation.ExcitationLimits(torque=0.5))
    assert heavy is not None and "torque limit 0.5 N.m" in heavy


def test_optimised_excitation_is_within_its_limits_and_seeded() -> None:
    from delta_sim.identification import base

    b = base.structural_base(PAPER.geometry)
    limits = excitation.ExcitationLimits()
    kwargs = {
        "period": 2.0,
        "harmonics": 3,
        "seed": 3,
        "starts": 1,
        "iterations": 30,
        "samples": 60,
    }
    one, cond = excitation.optimise_excitation(PAPER, b, limits, **kwargs)
    two, _ = excitation.optimise_excitation(PAPER, b, limits, **kwargs)
    assert np.array_equal(one.a, two.a) and np.array_equal(one.b, two.b)
    t = np.arange(0, 2.0, 0.001)  # every control instant, not only the optimiser's samples
    assert excitation.excitation_problem(one, t, PAPER, limits) is None
    assert np.isclose(
        cond, excitation.condition_number(one, np.linspace(0, 2.0, 60, endpoint=False), PAPER, b)
    )
