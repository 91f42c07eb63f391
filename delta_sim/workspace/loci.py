"""The singularity loci the workspace grid crosses, and distances (m) to them.

- inverse singularity (det B = 0): the boundary of the reachable set (delta_sim.workspace.grid),
  found on every grid edge where reachability changes (the z = 0 cut of "below the base plane"
  is not one and is left out).
- direct singularity (det A = 0, Eq. 13): where the assembly mode changes
  (delta_sim.workspace.measures), found on every grid edge between two reachable points where
  det A changes sign.

Both are refined by bisection along the edge to below 1e-9 of its length (_BISECTIONS
halvings); the distance of a point to a locus is to its nearest locus point (a k-d tree).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.workspace.grid import Grid, Mask, reachable
from delta_sim.workspace.measures import Maps, home_sign
from delta_sim.workspace.spec import WorkspaceSpec

__all__ = ["SingularityLoci", "distance_to", "singularity_loci"]

_BISECTIONS = 30


@dataclass(frozen=True)
class SingularityLoci:
    """Points on the inverse (det B = 0) and direct (det A = 0) loci (m), shape (n, 3) each.

    Found on every grid edge that crosses them and refined by bisection along the edge to
    below 1e-9 of its length: inverse where reachability changes, direct where det A changes
    sign between two reachable points (chosen branch).
    """

    inverse: Array
    direct: Array

    def distance(self, p: ArrayLike) -> tuple[Array, Array]:
        """Distance (m) of each point p (..., 3) to the nearest inverse and direct locus point
        (inf when a locus is empty)."""
        return distance_to(p, self.inverse), distance_to(p, self.direct)


def distance_to(p: ArrayLike, locus: Array) -> Array:
    """Euclidean distance (m) from each point (..., 3) to the nearest of the locus points."""
    p = np.asarray(p, float)
    if len(locus) == 0:
        return np.full(p.shape[:-1], np.inf)
    return cKDTree(locus).query(p.reshape(-1, 3), workers=-1)[0].reshape(p.shape[:-1])


def _edges(
    grid: Grid,
    fields: Sequence[NDArray[Any]],
    crossing: Callable[[list[NDArray[Any]], list[NDArray[Any]]], Mask],
) -> tuple[Array, Array]:
    """Endpoints (n, 3) of the grid edges for which crossing(fields at one end, at the other)."""
    pts = grid.points()
    starts, ends = [], []
    for axis in range(3):
        first, second = np.arange(grid.shape[axis] - 1), np.arange(1, grid.shape[axis])
        hit = crossing(
            [np.take(f, first, axis=axis) for f in fields],
            [np.take(f, second, axis=axis) for f in fields],
        )
        starts.append(np.take(pts, first, axis=axis)[hit])
        ends.append(np.take(pts, second, axis=axis)[hit])
    return np.concatenate(starts), np.concatenate(ends)


def _bisect(inside: Array, outside: Array, test: Callable[[Array], Mask]) -> Array:
    """Move each (inside, outside) pair towards the point where test changes (test(inside)
    true, test(outside) false); returns the midpoints after _BISECTIONS halvings."""
    lo, hi = inside.copy(), outside.copy()
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        t = test(mid)
        lo = np.where(t[:, None], mid, lo)
        hi = np.where(t[:, None], hi, mid)
    return 0.5 * (lo + hi)


def singularity_loci(grid: Grid, maps: Maps, spec: WorkspaceSpec) -> SingularityLoci:
    """The inverse and direct loci crossed by the grid's edges (SingularityLoci)."""
    g = spec.params.geometry
    reach, sign = maps.reachable, np.sign(np.nan_to_num(maps.det_a))
    a, b = _edges(grid, [reach], lambda u, v: np.asarray(u[0] != v[0]))
    a_in = reachable(a, g)
    inside, outside = np.where(a_in[:, None], a, b), np.where(a_in[:, None], b, a)
    # The z = 0 cut of "below the base plane" is not a singularity: keep crossings of the IK.
    inv = _bisect(inside, outside, lambda p: reachable(p, g))
    inv = inv[inv[:, 2] < -1e-9]

    a, b = _edges(grid, [reach, sign], lambda u, v: u[0] & v[0] & (u[1] * v[1] < 0))
    home = home_sign(spec)

    def home_side(p: Array) -> Mask:
        ok = reachable(p, g)
        out = np.zeros(len(p), bool)
        if ok.any():
            q = kinematics.actuated_angles(p[ok], g, spec.branch)
            det = np.linalg.det(kinematics.jacobian_factors(q, p[ok], g)[0])
            out[ok] = np.sign(det) == home
        return out

    a_home = home_side(a)
    direct = (
        _bisect(np.where(a_home[:, None], a, b), np.where(a_home[:, None], b, a), home_side)
        if len(a)
        else np.zeros((0, 3))
    )
    direct = direct[reachable(direct, g)] if len(direct) else direct
    return SingularityLoci(inverse=inv, direct=direct)
