"""The reachable set of the 3-RRPaR robot and the grids its workspace is analysed on.

- reachable: a platform position p below the base plane (z < 0) for which the IK of every limb
  has a real solution (Eqs. 4 and 7: |c_iy| < b and |k_i| <= 1). It does not depend on the
  branch. Its boundary is exactly the inverse-singularity locus (det B = 0): there a limb is
  stretched or folded (q2i = 0 or pi) or its rod lies along y_i; both make u_i . (a_i x b_i) = 0.
- Grid: cell-centred, point coordinates in m; grid_for fits one to the reachable set's bounding
  box, symmetric about the z axis in x and y.

Mask is the boolean array every per-point test of delta_sim.workspace returns. These come first
because everything else is built on them: the spec's home pose (delta_sim.workspace.spec), the
measures, the regions and the loci are all evaluated at reachable points of such grids.

Memory: an analysis holds every map over its grid at once, so its memory is bounded like a
run's signals (delta_sim.sim.limits): grid_bytes() estimates it from the grid's shape and
check_grid_size() refuses, before anything is allocated, a grid beyond GRID_MEMORY_BUDGET.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.model.params import Geometry

__all__ = [
    "BYTES_PER_GRID_POINT",
    "GRID_MEMORY_BUDGET",
    "Grid",
    "Mask",
    "check_grid_size",
    "grid_bytes",
    "grid_for",
    "reachable",
]

GRID_MEMORY_BUDGET = 1.5e9  # bytes, the same budget as a scenario's signals
# Peak bytes per grid point of one robot's analysis: the maps (3 booleans, 6 floats and q:
# 75 B) held twice while the x-slabs are stacked, the points (24 B), the convergence grid's
# eighth of that, labels and masks of the regions. Measured peak: 174 B per point (tracemalloc,
# 0.5 to 1.7 million points); tests/test_workspace_faults.py checks the bound.
BYTES_PER_GRID_POINT = 200
# What an analysis holds whatever its grid: the 60^3 scan of grid_for, the reference's samples.
GRID_FIXED_BYTES = 50e6

Mask = NDArray[np.bool_]
"""A boolean numpy array over points or grid points."""


@dataclass(frozen=True)
class Grid:
    """A cell-centred grid: x, y, z are the point coordinates along each axis (m)."""

    x: Array
    y: Array
    z: Array

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.x.size, self.y.size, self.z.size)

    @property
    def spacing(self) -> Array:
        """Cell sizes along x, y, z (m)."""
        return np.array([self.x[1] - self.x[0], self.y[1] - self.y[0], self.z[1] - self.z[0]])

    @property
    def cell_volume(self) -> float:
        """m^3."""
        return float(np.prod(self.spacing))

    def points(self) -> Array:
        """All points, shape (nx, ny, nz, 3), m."""
        return np.stack(np.meshgrid(self.x, self.y, self.z, indexing="ij"), axis=-1)

    @staticmethod
    def over(low: ArrayLike, high: ArrayLike, shape: Sequence[int]) -> Grid:
        """The cell-centred grid of shape cells over the box [low, high] (m)."""
        low, high = np.asarray(low, float), np.asarray(high, float)
        # Offsets from the centre: a box symmetric about 0 gives exactly opposite coordinates.
        axes = [
            0.5 * (lo + hi) + (np.arange(n) - 0.5 * (n - 1)) * ((hi - lo) / n)
            for lo, hi, n in zip(low, high, shape, strict=True)
        ]
        return Grid(*axes)

    def bounds(self) -> tuple[Array, Array]:
        """The box the cells cover (m)."""
        half = 0.5 * self.spacing
        low = np.array([self.x[0], self.y[0], self.z[0]]) - half
        high = np.array([self.x[-1], self.y[-1], self.z[-1]]) + half
        return low, high


def reachable(p: ArrayLike, geometry: Geometry) -> Mask:
    """True where every limb's IK has a real solution and p is below the base plane (Eqs. 3-7).

    The same conditions under which kinematics.inverse_kinematics raises UnreachableError,
    evaluated without raising so that a grid can be masked; shape p.shape[:-1].
    """
    p = np.asarray(p, dtype=float)
    rot = kinematics.limb_rotations(geometry)
    c = np.einsum("lji,...j->...li", rot, p)
    c[..., 0] += geometry.h - geometry.r
    a, b = geometry.a, geometry.b
    ratio = c[..., 1] / b
    inside = np.abs(ratio) < 1.0
    b_eff = b * np.sqrt(np.clip(1.0 - ratio**2, 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = (np.sum(c * c, axis=-1) - a**2 - b**2) / (2.0 * a * b_eff)
    inside &= np.abs(k) <= 1.0
    return np.all(inside, axis=-1) & (p[..., 2] < 0.0)


def grid_for(geometry: Geometry, shape: Sequence[int], coarse: int = 60) -> Grid:
    """A grid of `shape` points over the reachable set's bounding box, symmetric about the z
    axis in x and y (so that boxes and cylinders centred on it have grid points on their faces).

    The box comes from a coarse scan of the a-priori bound |C_i - A_i| <= a + b below z = 0,
    padded by two coarse cells and clipped to that bound.
    """
    reach = geometry.a + geometry.b
    side = reach + abs(geometry.r - geometry.h)
    scan = Grid.over((-side, -side, -reach), (side, side, 0.0), (coarse, coarse, coarse))
    mask = reachable(scan.points(), geometry)
    if not mask.any():
        raise ValueError("the robot reaches no point below its base plane")
    pts = scan.points()[mask]
    pad = 2.0 * scan.spacing
    half = np.minimum(np.abs(pts[:, :2]).max(axis=0) + pad[:2], side)
    low = (-half[0], -half[1], max(pts[:, 2].min() - pad[2], -reach))
    high = (half[0], half[1], min(pts[:, 2].max() + pad[2], 0.0))
    return Grid.over(low, high, shape)


def grid_bytes(shape: Sequence[int], robots: int = 1) -> float:
    """Estimated peak bytes of analysing `robots` robots on grids of `shape` points."""
    points = math.prod(int(n) for n in shape)
    return robots * (points * BYTES_PER_GRID_POINT + GRID_FIXED_BYTES)


def check_grid_size(shape: Sequence[int], robots: int = 1) -> None:
    """Raise ValueError (the points, the estimate and the budget, and the largest cube that
    fits) unless analysing `robots` robots on grids of `shape` points fits the memory budget."""
    need = grid_bytes(shape, robots)
    if need <= GRID_MEMORY_BUDGET:
        return
    points = math.prod(int(n) for n in shape)
    fits = (GRID_MEMORY_BUDGET / robots - GRID_FIXED_BYTES) / BYTES_PER_GRID_POINT
    side = max(int(fits ** (1 / 3)), 1)
    who = "1 robot" if robots == 1 else f"{robots} robots"
    raise ValueError(
        f"{points:.3g} grid points for {who} need about {need / 1e9:.3g} GB of memory "
        f"({BYTES_PER_GRID_POINT} B per point and robot); the memory budget is "
        f"{GRID_MEMORY_BUDGET / 1e9:.1f} GB, at most {fits:.3g} points per robot "
        f"(e.g. {side} {side} {side})"
    )
