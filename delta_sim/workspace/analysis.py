"""Workspace, singularity and dexterity analysis of the 3-RRPaR robot on a 3D grid.

Definitions (every number in workspace.json follows them):

- reachable: a platform position p below the base plane (z < 0) for which the IK of every limb
  has a real solution (Eqs. 4 and 7: |c_iy| < b and |k_i| <= 1). It does not depend on the
  branch. Its boundary is exactly the inverse-singularity locus (det B = 0): there a limb is
  stretched or folded (q2i = 0 or pi) or its rod lies along y_i; both make u_i . (a_i x b_i) = 0.
- assembly mode: det A (Eq. 13, rows b_i = P - S_i with S_i = B_i - h x_i) equals
  (P - S_1) . ((S_2 - S_1) x (S_3 - S_1)): it changes sign where the platform crosses the plane
  of the S_i (there the two forward-kinematics solutions meet) and where the S_i become
  collinear or two of them coincide (r - h < a lets them meet on the z axis; the rods then
  pivot about one point). Both are direct singularities. Points with the sign of the home
  pose are the ones the mechanism reaches without passing a direct singularity
  (forward_kinematics' "below" is a different, height-based choice that disagrees with it
  where the plane of the sphere centres is steep).
- usable: reachable, in the home assembly mode, both singularity measures of
  kinematics.singularity at least `margin` (the measure check_reference uses), actuated angles
  inside the optional joint limits, and connected to the home pose on the grid.
- largest box / cylinder: centred on the z axis; "inside" means that every grid point of the
  closed box (or of the closed upright cylinder) is usable and that the region reaches no
  farther from the axis than the grid's nearest outermost points (plus _EDGE_ROUNDING). Its
  faces (rim) pass through grid points: the half-widths are grid |x| and |y| values, the
  radius a grid sqrt(x^2 + y^2); on the symmetric grids of grid_for the box's faces are grid
  planes. Between grid points a measure can dip below the margin by as much as it varies over
  one grid step (a finer grid tightens that).
- condition number kappa = sigma_max(J) / sigma_min(J) of J = B^-1 A (Eq. 14, every entry in
  rad/m, so kappa is unit-free); global conditioning index GCI = mean of 1/kappa over the usable
  volume (Gosselin and Angeles, 1991).
- force capability: the radius (N) of the largest ball of platform forces F, centred on zero,
  that the actuators can exert on the environment while also holding the robot and payload
  against gravity: at zero velocity tau = J^-T F + G(q) with |tau_i| <= tau_max. That is the
  minimum over directions of the largest force in that direction; per joint face it is
  (tau_max - |G_i|) / |(J^-T)_i|, 0 where gravity alone saturates a joint.
- acceleration capability: the same for platform accelerations a (m/s^2) from rest, with
  tau = M(q) J a + G(q) (Eq. 26 at zero velocity, qddot = J a).

Grids are cell-centred; volumes are (number of points) x (cell volume), with the grid-convergence
error estimated as the difference between the grid and one with half the points per axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.spatial import cKDTree

from delta_sim._types import Array
from delta_sim.model import dynamics, kinematics
from delta_sim.model.trajectory import Trajectory
from delta_sim.plant.mjcf import HOME_POSITION
from delta_sim.workspace.grid import Grid, Mask, grid_for, reachable
from delta_sim.workspace.measures import (
    Maps,
    capability,
    evaluate,
    evaluate_grid,
    home_sign,
)
from delta_sim.workspace.spec import SYMMETRIC_PHI, WorkspaceSpec, symmetric

__all__ = [
    "SYMMETRIC_PHI",
    "BoxRegion",
    "CylinderRegion",
    "Grid",
    "Maps",
    "Mask",
    "SingularityLoci",
    "TrajectoryReport",
    "WorkspaceAnalysis",
    "WorkspaceSpec",
    "analyse",
    "capability",
    "distance_to",
    "evaluate",
    "evaluate_grid",
    "grid_for",
    "largest_box",
    "largest_cylinder",
    "point_report",
    "reachable",
    "singularity_loci",
    "symmetric",
    "trajectory_report",
    "usable_region",
    "volume",
]

_BISECTIONS = 30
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


@dataclass(frozen=True)
class TrajectoryReport:
    """Worst values along a platform reference sampled at t (s), and where they occur.

    Each worst_* entry is (value, time s, point m). torque_ratio: max_i |tau_i| / tau_max with
    tau from the analytic inverse dynamics (Eq. 27) with the payload.
    """

    inverse: tuple[float, float, tuple[float, ...]]
    direct: tuple[float, float, tuple[float, ...]]
    singularity: tuple[float, float, tuple[float, ...]]
    condition: tuple[float, float, tuple[float, ...]]
    torque_ratio: tuple[float, float, tuple[float, ...]]
    distance_inverse: tuple[float, float, tuple[float, ...]]
    distance_direct: tuple[float, float, tuple[float, ...]]
    inside_usable: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            name: {"value": v[0], "time_s": v[1], "point_m": list(v[2])}
            for name, v in self.__dict__.items()
            if isinstance(v, tuple)
        } | {"inside_usable": self.inside_usable}


def trajectory_report(
    reference: Trajectory, t: ArrayLike, spec: WorkspaceSpec, loci: SingularityLoci
) -> TrajectoryReport:
    """Minimum singularity measures and inverse condition, largest condition number and peak
    torque ratio along the reference, with the distances to the loci; raises
    kinematics.UnreachableError if the reference leaves the workspace."""
    t = np.asarray(t, float)
    p = reference(t).p
    maps = evaluate(p, spec)
    if not maps.reachable.all():
        k = int(np.argmin(maps.reachable))
        raise kinematics.UnreachableError(
            f"the reference leaves the workspace at t = {t[k]:.3f} s, p = {p[k]} m"
        )
    torque = dynamics.trajectory_torques(reference, t, spec.loaded, spec.branch)
    ratio = np.max(np.abs(torque), axis=-1) / spec.torque_limit
    d_inv, d_dir = loci.distance(p)

    def at(values: Array, worst: Callable[[Array], int]) -> tuple[float, float, tuple[float, ...]]:
        k = worst(values)
        return float(values[k]), float(t[k]), tuple(float(v) for v in p[k])

    usable = maps.usable_pointwise(spec.margin)
    return TrajectoryReport(
        inverse=at(maps.inverse, np.argmin),
        direct=at(maps.direct, np.argmin),
        singularity=at(np.fmin(maps.inverse, maps.direct), np.argmin),
        condition=at(maps.condition, np.argmax),
        torque_ratio=at(ratio, np.argmax),
        distance_inverse=at(d_inv, np.argmin),
        distance_direct=at(d_dir, np.argmin),
        inside_usable=bool(usable.all()),
    )


@dataclass(frozen=True)
class WorkspaceAnalysis:
    """Everything the workspace command reports for one robot (see to_dict for the JSON)."""

    spec: WorkspaceSpec
    grid: Grid
    maps: Maps
    usable: Mask
    loci: SingularityLoci
    volume_reachable: tuple[float, float]
    volume_usable: tuple[float, float]
    gci: tuple[float, float]
    box: BoxRegion | None
    cylinder: CylinderRegion | None
    trajectory: TrajectoryReport | None = None

    def half_volumes(self) -> dict[str, dict[str, float]]:
        """Reachable and usable volume (m^3) on each side of the planes x = 0 and y = 0: how
        lopsided the workspace is."""
        pts = self.grid.points()
        sides = {
            "x<0": pts[..., 0] < 0,
            "x>0": pts[..., 0] > 0,
            "y<0": pts[..., 1] < 0,
            "y>0": pts[..., 1] > 0,
        }
        return {
            name: {
                "reachable": volume(self.grid, self.maps.reachable & side),
                "usable": volume(self.grid, self.usable & side),
            }
            for name, side in sides.items()
        }

    def summary(self) -> dict[str, Any]:
        """The headline numbers (SI), as in the README table."""
        m = self.maps
        u = self.usable

        def stats(values: Array) -> dict[str, float]:
            v = values[u]
            if not v.size:
                return {"min": math.nan, "median": math.nan, "max": math.nan}
            return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max())}

        low, high = self.grid.bounds()
        reach_pts = self.grid.points()[m.reachable]
        bbox = (
            {"low_m": reach_pts.min(0).tolist(), "high_m": reach_pts.max(0).tolist()}
            if reach_pts.size
            else None
        )
        return {
            "volume_reachable_m3": self.volume_reachable[0],
            "volume_reachable_error_m3": abs(self.volume_reachable[0] - self.volume_reachable[1]),
            "volume_reachable_coarse_m3": self.volume_reachable[1],
            "volume_usable_m3": self.volume_usable[0],
            "volume_usable_error_m3": abs(self.volume_usable[0] - self.volume_usable[1]),
            "volume_usable_coarse_m3": self.volume_usable[1],
            "volume_home_mode_m3": volume(self.grid, m.reachable & m.home_mode),
            "volume_by_half_m3": self.half_volumes(),
            "gci": self.gci[0],
            "gci_error": abs(self.gci[0] - self.gci[1]),
            "gci_coarse": self.gci[1],
            "bounding_box_reachable": bbox,
            "bounding_box_usable": (
                {
                    "low_m": self.grid.points()[u].min(0).tolist(),
                    "high_m": self.grid.points()[u].max(0).tolist(),
                }
                if u.any()
                else None
            ),
            "largest_box": None
            if self.box is None
            else self.box.__dict__ | {"volume_m3": self.box.volume},
            "largest_cylinder": None
            if self.cylinder is None
            else self.cylinder.__dict__ | {"volume_m3": self.cylinder.volume},
            "condition_number_usable": stats(m.condition),
            "force_capability_N_usable": stats(m.force),
            "acceleration_capability_m_s2_usable": stats(m.acceleration),
            "inverse_measure_usable": stats(m.inverse),
            "direct_measure_usable": stats(m.direct),
            "loci_points": {"inverse": len(self.loci.inverse), "direct": len(self.loci.direct)},
            "grid": {
                "shape": list(self.grid.shape),
                "spacing_m": self.grid.spacing.tolist(),
                "low_m": low.tolist(),
                "high_m": high.tolist(),
            },
        }

    def to_dict(self, points: Sequence[Sequence[float]] = ()) -> dict[str, Any]:
        """Everything as JSON-able data; `points` (m) adds point_report for each of them."""
        g, s = self.spec.params.geometry, self.spec
        home = s.home
        d_inv, d_dir = self.loci.distance(home)
        return {
            "name": s.name,
            "robot": {
                "geometry": {"r": g.r, "a": g.a, "b": g.b, "h": g.h, "phi_rad": list(g.phi)},
                "masses": s.params.masses.__dict__,
            },
            "conditions": {
                "branch": s.branch if isinstance(s.branch, str) else list(s.branch),
                "torque_limit_Nm": s.torque_limit,
                "payload_kg": s.payload,
                "singularity_margin": s.margin,
                "joint_limits_rad": None if s.joint_limits is None else list(s.joint_limits),
            },
            "summary": self.summary(),
            "home": {
                "point_m": home.tolist(),
                "distance_to_inverse_locus_m": float(d_inv),
                "distance_to_direct_locus_m": float(d_dir),
            },
            "trajectory": None if self.trajectory is None else self.trajectory.to_dict(),
            "points": [point_report(self, p) for p in points],
        }


def point_report(analysis: WorkspaceAnalysis, p: Sequence[float]) -> dict[str, Any]:
    """Every measure at one platform position p (m) and its distances (m) to the loci."""
    point = np.asarray(p, dtype=float)
    m = evaluate(point, analysis.spec)
    d_inv, d_dir = analysis.loci.distance(point)
    return {
        "point_m": point.tolist(),
        "reachable": bool(m.reachable),
        "usable_pointwise": bool(m.usable_pointwise(analysis.spec.margin)),
        "home_mode": bool(m.home_mode),
        "inverse_measure": float(m.inverse),
        "direct_measure": float(m.direct),
        "condition_number": float(m.condition),
        "force_capability_N": float(m.force),
        "acceleration_capability_m_s2": float(m.acceleration),
        "distance_to_inverse_locus_m": float(d_inv),
        "distance_to_direct_locus_m": float(d_dir),
    }


def _gci(maps: Maps, usable: Mask) -> float:
    return float(np.mean(1.0 / maps.condition[usable])) if usable.any() else math.nan


def analyse(
    spec: WorkspaceSpec,
    shape: Sequence[int] = (100, 100, 50),
    reference: tuple[Trajectory, Array] | None = None,
    progress: Callable[[Any], Any] | None = None,
) -> WorkspaceAnalysis:
    """The whole analysis on a grid of `shape` points, with the grid-convergence figures from
    a grid of half as many points per axis over the same box; reference = (trajectory, times)
    adds the trajectory report."""
    g = spec.params.geometry
    grid = grid_for(g, shape)
    maps = evaluate_grid(grid, spec, progress)
    usable = usable_region(grid, maps, spec.margin, spec.home)
    low, high = grid.bounds()
    coarse = Grid.over(low, high, [max(2, n // 2) for n in shape])
    coarse_maps = evaluate_grid(coarse, spec)
    coarse_usable = usable_region(coarse, coarse_maps, spec.margin, spec.home)
    loci = singularity_loci(grid, maps, spec)
    report = None
    if reference is not None:
        report = trajectory_report(reference[0], reference[1], spec, loci)
    return WorkspaceAnalysis(
        spec=spec,
        grid=grid,
        maps=maps,
        usable=usable,
        loci=loci,
        volume_reachable=(volume(grid, maps.reachable), volume(coarse, coarse_maps.reachable)),
        volume_usable=(volume(grid, usable), volume(coarse, coarse_usable)),
        gci=(_gci(maps, usable), _gci(coarse_maps, coarse_usable)),
        box=largest_box(grid, usable),
        cylinder=largest_cylinder(grid, usable),
        trajectory=report,
    )
