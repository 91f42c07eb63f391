"""Shared fixtures: the paper's robot and a seeded sample of its reachable workspace."""

from __future__ import annotations

import platform
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from delta_sim.model import kinematics
from delta_sim.model.params import PAPER_PARAMS, RobotParams

REPORTED = (
    "mujoco", "numpy", "scipy", "numba", "rerun-sdk", "pyarrow", "pydantic", "optuna",
    "scikit-fuzzy", "dask", "matplotlib",
)  # fmt: skip


def pytest_report_header() -> list[str]:
    """The versions the suite runs on, first thing in its output: a fresh install resolves the
    newest versions the bounds allow, so a failure must say which ones it met."""
    versions = []
    for name in REPORTED:
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{name} not installed")
    return [f"delta_sim on {_cpu()}: " + ", ".join(versions)]


def _cpu() -> str:
    """The CPU's model name (numpy's maths library picks its code path by it)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@pytest.fixture(scope="session", autouse=True)
def _no_mujoco_log_left_behind() -> Iterator[None]:
    """MuJoCo appends its warnings to MUJOCO_LOG.TXT in the working directory; the suite provokes
    warnings on purpose (divergence tests), so it removes the file it created."""
    log = Path.cwd() / "MUJOCO_LOG.TXT"
    existed = log.exists()
    yield
    if not existed:
        log.unlink(missing_ok=True)


@pytest.fixture(scope="session")
def params() -> RobotParams:
    return PAPER_PARAMS


def sample_workspace(params: RobotParams, n: int, seed: int, margin: float = 0.05) -> np.ndarray:
    """n platform positions (m) reachable by both branches and away from both singularities."""
    return kinematics.sample_workspace(params.geometry, n, seed, margin)


@pytest.fixture(scope="session")
def workspace(params: RobotParams) -> np.ndarray:
    return sample_workspace(params, 1200, seed=20261213)
