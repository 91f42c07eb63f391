"""A platform reference checked against the workspace (TrajectoryReport).

Along the reference sampled at times t (s): the smallest singularity measures
(kinematics.singularity), the largest condition number, the peak torque ratio
max_i |tau_i| / tau_max (analytic inverse dynamics, Eq. 27, with the payload) and the closest
approach (m) to either singularity locus (delta_sim.workspace.loci), each with the time (s) and
point (m) where it occurs, and whether every sample is usable pointwise
(delta_sim.workspace.measures). A reference that leaves the workspace raises
kinematics.UnreachableError.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import dynamics, kinematics
from delta_sim.model.trajectory import Trajectory
from delta_sim.workspace.loci import SingularityLoci
from delta_sim.workspace.measures import evaluate
from delta_sim.workspace.spec import WorkspaceSpec

__all__ = ["TrajectoryReport", "trajectory_report"]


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
