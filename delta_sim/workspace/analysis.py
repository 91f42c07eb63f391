"""The whole workspace analysis of one robot: analyse -> WorkspaceAnalysis, everything the
`workspace` command reports, as JSON (to_dict, the contents of workspace.json) and at single
points (point_report).

Definitions (every number in workspace.json follows them), each in the module computing it:

- reachable, and the cell-centred grids: delta_sim.workspace.grid;
- assembly mode, pointwise usability, condition number kappa, force and acceleration
  capability: delta_sim.workspace.measures;
- usable region, largest box and cylinder, volumes: delta_sim.workspace.regions;
- inverse and direct singularity loci: delta_sim.workspace.loci;
- the reference's worst values: delta_sim.workspace.trajectory;
- global conditioning index GCI = mean of 1/kappa over the usable volume (Gosselin and Angeles,
  1991): here.

Grids are cell-centred; volumes are (number of points) x (cell volume), with the grid-convergence
error estimated as the difference between the grid and one with half the points per axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from delta_sim._types import Array
from delta_sim.model.trajectory import Trajectory
from delta_sim.workspace.grid import Grid, Mask, check_grid_size, grid_for
from delta_sim.workspace.loci import SingularityLoci, singularity_loci
from delta_sim.workspace.measures import Maps, evaluate, evaluate_grid
from delta_sim.workspace.regions import (
    BoxRegion,
    CylinderRegion,
    largest_box,
    largest_cylinder,
    usable_region,
    volume,
)
from delta_sim.workspace.spec import WorkspaceSpec
from delta_sim.workspace.trajectory import TrajectoryReport, trajectory_report

__all__ = ["WorkspaceAnalysis", "analyse", "point_report"]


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
    adds the trajectory report. Raises ValueError for a grid beyond the memory budget
    (grid.check_grid_size), before anything is allocated."""
    check_grid_size(shape)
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
