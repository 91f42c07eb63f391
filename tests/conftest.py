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
    return kinematics.sample_workspace(params.geometry, n, seed, margin)


@pytest.fixture(scope="session")
def workspace(params: RobotParams) -> np.ndarray:
    return sample_workspace(params, 1200, seed=20261213)
