"""Trajectories: closed-form derivatives against finite differences, and the joint references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.model import trajectory


def _fd(f, t: np.ndarray, step: float = 1e-6) -> np.ndarray:
    return (f(t + step) - f(t - step)) / (2 * step)


TRAJECTORIES = [
    trajectory.paper_eq37(),
    trajectory.QuinticMove(
        start=(0.0, 0.0, -0.3), goal=(0.05, 0.08, -0.25), duration=1.5, t_start=0.2
    ),
    trajectory.Hold(point=(0.01, 0.02, -0.3)),
]


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=["eq37", "quintic", "hold"])
def test_derivatives_match_finite_differences(traj) -> None:
    t = np.linspace(0.01, 2.0, 157)
    np.testing.assert_allclose(traj(t).pdot, _fd(lambda s: traj(s).p, t), atol=1e-8)
    np.testing.assert_allclose(traj(t).pddot, _fd(lambda s: traj(s).pdot, t), atol=1e-6)


def test_eq37_written_out() -> None:
    t = np.linspace(0.0, 4.0, 81)
    p = trajectory.paper_eq37()(t).p
    np.testing.assert_allclose(p[:, 0], -0.1 * np.sin(math.pi * t), atol=1e-15)
    np.testing.assert_allclose(p[:, 1], 0.1 * np.cos(math.pi * t), atol=1e-15)
    np.testing.assert_allclose(p[:, 2], -0.29 + 0.05 * np.cos(math.pi / 2 * t), atol=1e-15)


def test_eq37_starts_moving() -> None:
    np.testing.assert_allclose(
        trajectory.paper_eq37()(0.0).pdot, [-0.1 * math.pi, 0.0, 0.0], atol=1e-15
    )


def test_quintic_starts_and_ends_at_rest() -> None:
    move = trajectory.QuinticMove(
        start=(0.0, 0.0, -0.3), goal=(0.1, 0.0, -0.25), duration=2.0, t_start=1.0
    )
    for t, point in ((0.0, move.start), (1.0, move.start), (3.0, move.goal), (5.0, move.goal)):
        m = move(t)
        np.testing.assert_allclose(m.p, point, atol=1e-15)
        np.testing.assert_allclose(m.pdot, 0.0, atol=1e-15)
        np.testing.assert_allclose(m.pddot, 0.0, atol=1e-15)
    np.testing.assert_allclose(move(2.0).p, [0.05, 0.0, -0.275], atol=1e-15)


def test_joint_reference_derivatives_match_finite_differences(params) -> None:
    t = np.linspace(0.0, 4.0, 101)
    traj = trajectory.paper_eq37()

    def q_of(s):
        return trajectory.joint_reference(traj, s, params.geometry).q

    ref = trajectory.joint_reference(traj, t, params.geometry)
    np.testing.assert_allclose(ref.qdot, _fd(q_of, t), atol=1e-7)
    np.testing.assert_allclose(
        ref.qddot,
        _fd(lambda s: trajectory.joint_reference(traj, s, params.geometry).qdot, t),
        atol=1e-5,
    )


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="duration"):
        trajectory.QuinticMove(start=(0, 0, -0.3), goal=(0, 0, -0.2), duration=0.0)
    with pytest.raises(ValueError, match="centre"):
        trajectory.Sinusoid(centre=(0.0, 0.0), amplitude=(0, 0, 0), omega=(0, 0, 0))
