"""Shared fixtures: the paper's robot and a seeded sample of its reachable workspace."""

from __future__ import annotations

import numpy as np
import pytest

from delta_sim import kinematics
from delta_sim.params import PAPER_PARAMS, RobotParams


@pytest.fixture(scope="session")
def params() -> RobotParams:
    return PAPER_PARAMS


def sample_workspace(params: RobotParams, n: int, seed: int, margin: float = 0.05) -> np.ndarray:
    """n platform positions (m) reachable by both branches and away from both singularities."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-0.18, -0.15, -0.36]), np.array([0.18, 0.22, -0.16])
    points: list[np.ndarray] = []
    while len(points) < n:
        p = rng.uniform(lo, hi)
        try:
            for branch in ("out", "in"):
                q = kinematics.actuated_angles(p, params.geometry, branch)
                s = kinematics.singularity(q, p, params.geometry)
                if s.inverse < margin or s.direct < margin:
                    raise kinematics.UnreachableError("near a singularity")
        except kinematics.UnreachableError:
            continue
        points.append(p)
    return np.array(points)


@pytest.fixture(scope="session")
def workspace(params: RobotParams) -> np.ndarray:
    return sample_workspace(params, 1200, seed=20261213)
