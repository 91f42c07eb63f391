"""Regions of the workspace grid: the usable region, volumes (m^3), and the largest box and
cylinder centred on the z axis inside the usable region.

- usable: reachable, in the home assembly mode, both singularity measures of
  kinematics.singularity at least `margin` (the measure check_reference uses), actuated angles
  inside the optional joint limits (the pointwise part: delta_sim.workspace.measures), and
  connected to the home pose on the grid (faces shared; the largest part if the home pose
  itself is not usable).
- largest box / cylinder: centred on the z axis; "inside" means that every grid point of the
  closed box (or of the closed upright cylinder) is usable and that the region reaches no
  farther from the axis than the grid's nearest outermost points (plus _EDGE_ROUNDING). Its
  faces (rim) pass through grid points: the half-widths are grid |x| and |y| values, the
  radius a grid sqrt(x^2 + y^2); on the symmetric grids of grid_for the box's faces are grid
  planes. Between grid points a measure can dip below the margin by as much as it varies over
  one grid step (a finer grid tightens that).
- volume: (number of points) x (cell volume) of the cell-centred grid.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from delta_sim._types import Array
from delta_sim.plant.mjcf import HOME_POSITION
from delta_sim.workspace.grid import Grid, Mask
from delta_sim.workspace.measures import Maps

__all__ = [
    "BoxRegion",
    "CylinderRegion",
    "largest_box",
    "largest_cylinder",
    "usable_region",
    "volume",
]

_EDGE_ROUNDING = 1e-12
"""How far (m) a box or cylinder may reach past the grid's outermost points: an absolute
rounding allowance, the same on every grid (a relative one scales with the grid's size)."""


def usable_region(grid: Grid, maps: Maps, margin: float, home: ArrayLike = HOME_POSITION) -> Mask:
    """The usable mask: pointwise conditions, then the face-connected part holding the home
    pose `home` (m; the largest part if the home pose itself is not usable)."""
    mask = maps.usable_pointwise(margin)
    labels, n = ndimage.label(mask)
    if n <= 1:
        return mask
    index = tuple(
        int(np.argmin(np.abs(axis - c)))
        for axis, c in zip((grid.x, grid.y, grid.z), np.asarray(home, float), strict=True)
    )
    keep = labels[index]
    if keep == 0:
        keep = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    return labels == keep


def volume(grid: Grid, mask: Mask) -> float:
    """Volume of a grid mask (m^3): points times cell volume."""
    return float(np.count_nonzero(mask)) * grid.cell_volume


@dataclass(frozen=True)
class BoxRegion:
    """Axis-aligned box centred on the z axis: |x| <= half_x, |y| <= half_y, z_low..z_high (m)."""

    half_x: float
    half_y: float
    z_low: float
    z_high: float

    @property
    def volume(self) -> float:
        return 4.0 * self.half_x * self.half_y * (self.z_high - self.z_low)

    def contains(self, p: ArrayLike) -> Mask:
        p = np.asarray(p, float)
        return (
            (np.abs(p[..., 0]) <= self.half_x)
            & (np.abs(p[..., 1]) <= self.half_y)
            & (p[..., 2] >= self.z_low)
            & (p[..., 2] <= self.z_high)
        )


@dataclass(frozen=True)
class CylinderRegion:
    """Upright cylinder on the z axis: x^2 + y^2 <= radius^2, z_low..z_high (m)."""

    radius: float
    z_low: float
    z_high: float

    @property
    def volume(self) -> float:
        return math.pi * self.radius**2 * (self.z_high - self.z_low)

    def contains(self, p: ArrayLike) -> Mask:
        p = np.asarray(p, float)
        rho2 = p[..., 0] ** 2 + p[..., 1] ** 2
        return (rho2 <= self.radius**2) & (p[..., 2] >= self.z_low) & (p[..., 2] <= self.z_high)


def _largest_below(candidates: Array, room: float, limits: Array) -> Array:
    """For each limit, the largest candidate that is at most room and strictly below the
    limit (-1 where none)."""
    values = np.unique(candidates[candidates <= room])
    if not values.size:
        return np.full(np.shape(limits), -1.0)
    index = np.searchsorted(values, limits, side="left") - 1
    return np.where(index >= 0, values[np.clip(index, 0, None)], -1.0)


def _room(*ends: float) -> float:
    """How far (m) a region centred on the z axis may reach: the nearest of the grid's
    outermost coordinates (signed: lows negated), plus _EDGE_ROUNDING. Negative when the grid
    does not straddle the axis."""
    return min(ends) + _EDGE_ROUNDING


def _slabs(grid: Grid, mask: Mask) -> Iterator[tuple[int, int, Mask]]:
    """(k0, k1, ok): ok is True where mask holds on every layer k0..k1 (non-empty only)."""
    for k0 in range(grid.shape[2]):
        ok = np.ones(grid.shape[:2], bool)
        for k1 in range(k0, grid.shape[2]):
            ok &= mask[:, :, k1]
            if not ok.any():
                break
            yield k0, k1, ok


def largest_box(grid: Grid, mask: Mask) -> BoxRegion | None:
    """The largest-volume box centred on the z axis whose grid points are all in mask.

    For a slab of layers z_low..z_high, a row y is blocked beyond the smallest |x| of its bad
    points; the box of half-width wy is then limited to the grid |x| below the smallest blocking
    value over the rows |y| <= wy. Every slab and every wy is tried. The box stays inside the
    grid (a point outside it is not known to be in mask); the grid need not be symmetric about
    the axis. None if no box fits.
    """
    ax, ay = np.abs(grid.x), np.abs(grid.y)
    x_room = _room(-grid.x[0], grid.x[-1])
    y_values = np.unique(ay[ay <= _room(-grid.y[0], grid.y[-1])])
    if not y_values.size:
        return None
    order = np.argsort(ay, kind="stable")
    last_row = np.searchsorted(ay[order], y_values, side="right") - 1
    best: tuple[float, BoxRegion] | None = None
    for k0, k1, ok in _slabs(grid, mask):
        bad_x = np.where(~ok, ax[:, None], np.inf).min(axis=0)
        wx = _largest_below(ax, x_room, np.minimum.accumulate(bad_x[order])[last_row])
        height = grid.z[k1] - grid.z[k0]
        vol = np.where(wx >= 0, 4.0 * wx * y_values * height, -1.0)
        j = int(np.argmax(vol))
        if wx[j] >= 0 and (best is None or vol[j] > best[0]):
            box = BoxRegion(float(wx[j]), float(y_values[j]), float(grid.z[k0]), float(grid.z[k1]))
            best = (float(vol[j]), box)
    return None if best is None else best[1]


def largest_cylinder(grid: Grid, mask: Mask) -> CylinderRegion | None:
    """The largest-volume upright cylinder on the z axis whose grid points are all in mask
    (and which stays inside the grid; the grid need not be symmetric about the axis). Its
    radius is the largest grid sqrt(x^2 + y^2) within the grid's room and below every bad
    point's; None if none fits."""
    rho = np.hypot(grid.x[:, None], grid.y[None, :]).ravel()
    room = _room(-grid.x[0], grid.x[-1], -grid.y[0], grid.y[-1])
    best: tuple[float, CylinderRegion] | None = None
    for k0, k1, ok in _slabs(grid, mask):
        limit = np.array([np.where(~ok.ravel(), rho, np.inf).min()])
        radius = float(_largest_below(rho, room, limit)[0])
        if radius < 0:
            continue
        cyl = CylinderRegion(radius, float(grid.z[k0]), float(grid.z[k1]))
        if best is None or cyl.volume > best[0]:
            best = (cyl.volume, cyl)
    return None if best is None else best[1]
