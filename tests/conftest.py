"""Shared fixtures: the paper's robot and a seeded sample of its reachable workspace."""

from __future__ import annotations

import platform
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from delta_sim.compiled import kernels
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


COMPILED_AVAILABLE = kernels.ENABLED
"""Whether this interpreter runs the compiled kernels at all (numba imports and
DELTA_SIM_KERNELS does not force numpy); read once, before any test switches them."""


@pytest.fixture(params=["compiled", "numpy"])
def kernel_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Run the test once with the compiled kernels and once on the pure numpy path (what runs
    without numba, with DELTA_SIM_KERNELS=numpy, and for a batch of several fuzzy systems).
    kernels.ENABLED is read at call time, so switching it switches every path at once. The
    compiled run is skipped where the kernels are not available."""
    if request.param == "compiled" and not COMPILED_AVAILABLE:
        pytest.skip("compiled kernels disabled")
    monkeypatch.setattr(kernels, "ENABLED", request.param == "compiled")
    return str(request.param)


@pytest.fixture(scope="session")
def params() -> RobotParams:
    return PAPER_PARAMS


def sample_workspace(params: RobotParams, n: int, seed: int, margin: float = 0.05) -> np.ndarray:
    """n platform positions (m) reachable by both branches and away from both singularities."""
    return kinematics.sample_workspace(params.geometry, n, seed, margin)


@pytest.fixture(scope="session")
def workspace(params: RobotParams) -> np.ndarray:
    return sample_workspace(params, 1200, seed=20261213)
