"""What the `workspace` command reads and writes: the robot source and the output folder.

Source: a scenario file (its `plant.robot` overrides, torque limit, payload, branch,
singularity margin and reference trajectory), a robot file (a mapping with `geometry` and/or
`masses`, the same keys as a scenario's `plant.robot`), or nothing (the paper's robot); without
a scenario the reference is Eq. 37 over 4 s.

Output folder: workspace.json (every number, with the definitions), slices_<robot>_<measure>.png,
comparison_<measure>.png (robots side by side, xy at the home height, z = -0.29 m for the
paper's robot) when there are several robots, and workspace.rrd: all staged beside their final
names and verified before any is renamed into place (delta_sim.runtime.atomic), so a failure
leaves the earlier set whole.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from delta_sim._types import Array
from delta_sim.experiment.scenario import ScenarioError, load_scenario
from delta_sim.experiment.schema import RobotOverrides
from delta_sim.model.kinematics import Branch, UnreachableError
from delta_sim.model.params import RobotParams
from delta_sim.model.trajectory import Trajectory, paper_eq37
from delta_sim.runtime import atomic
from delta_sim.workspace.analysis import WorkspaceAnalysis, point_report
from delta_sim.workspace.trajectory import trajectory_report

__all__ = [
    "DEFINITIONS",
    "WorkspaceSource",
    "load_source",
    "reference_times",
    "summary_text",
    "with_reference",
    "write_json",
    "write_outputs",
]

EQ37_DURATION = 4.0  # s, one period of z in Eq. 37 (the duration of the paper's runs here)
REFERENCE_PERIOD = 0.001  # s, sampling of the reference for the trajectory report

DEFINITIONS = {
    "reachable": "platform positions below the base plane (z < 0) where every limb's IK has a "
    "real solution (Eqs. 4, 7); branch-independent; its boundary is the inverse singularity",
    "home_mode": "reachable points with the sign of det A at the home pose: the assembly mode "
    "reached without crossing a direct singularity",
    "usable": "reachable, home mode, both kinematics.singularity measures >= singularity_margin, "
    "inside joint_limits, and face-connected on the grid to the home pose",
    "volume": "grid points x cell volume (cell-centred grid), m^3; *_error_m3 = |fine - coarse| "
    "with the coarse grid having half the points per axis over the same box",
    "largest_box": "largest-volume axis-aligned box centred on the z axis whose every grid point "
    "is usable; half_x, half_y, z_low, z_high in m (grid-conservative: the true box is at most "
    "one grid step larger)",
    "largest_cylinder": "largest-volume upright cylinder on the z axis whose every grid point is "
    "usable; radius, z_low, z_high in m (grid-conservative)",
    "condition_number": "sigma_max / sigma_min of J = B^-1 A (Eq. 14)",
    "gci": "global conditioning index: mean of 1 / condition number over the usable grid points",
    "force_capability_N": "radius of the largest ball of platform forces F (N) the actuators can "
    "exert in every direction at rest while holding gravity and payload: tau = J^-T F + G, "
    "|tau_i| <= torque_limit; = min_i (torque_limit - |G_i|) / |row i of J^-T|",
    "acceleration_capability_m_s2": "the same for platform accelerations a from rest: "
    "tau = M J a + G (Eq. 26)",
    "inverse_measure / direct_measure": "kinematics.singularity: min_i |B_ii| / (a b) and "
    "sigma_min(A) / b, both 0 at the singularity (the measure check_reference uses)",
    "volume_by_half_m3": "reachable and usable volume on each side of the planes x = 0, y = 0",
    "loci": "points on det B = 0 (reachable boundary) and det A = 0 (sign change inside the "
    "reachable set), bisected along every grid edge that crosses them",
    "distance_*_m": "Euclidean distance to the nearest locus point (m)",
    "trajectory": "worst value along the reference sampled every 1 ms (value, time s, point m); "
    "torque_ratio = max_i |tau_i| / torque_limit from the analytic inverse dynamics with payload",
}


@dataclass(frozen=True)
class WorkspaceSource:
    """Robot and conditions read from the command's positional argument."""

    params: RobotParams
    torque_limit: float
    payload: float
    branch: Branch
    margin: float
    reference: Trajectory
    duration: float
    description: str


def _robot_file(path: Path, data: dict[str, Any]) -> WorkspaceSource:
    try:
        overrides = RobotOverrides.model_validate(data)
    except ValidationError as exc:
        lines = [
            f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']} (got {e.get('input')!r})"
            for e in exc.errors()
        ]
        raise ScenarioError(f"{path}: invalid robot file:\n  " + "\n  ".join(lines)) from None
    try:
        params = overrides.apply(RobotParams())
    except ValueError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    return WorkspaceSource(params, 10.0, 0.0, "out", 0.1, paper_eq37(), EQ37_DURATION, str(path))


def load_source(path: Path | None) -> WorkspaceSource:
    """The robot of a scenario or robot file, or the paper's robot; raises ScenarioError."""
    if path is None:
        return WorkspaceSource(
            RobotParams(), 10.0, 0.0, "out", 0.1, paper_eq37(), EQ37_DURATION, "paper robot"
        )
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario or robot file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    if isinstance(data, dict) and set(data) <= {"geometry", "masses"}:
        return _robot_file(path, data)
    scenario = load_scenario(path)
    spec = scenario.plant_spec()
    return WorkspaceSource(
        spec.params,
        spec.torque_limit,
        spec.payload,
        scenario.branch,
        scenario.singularity_margin,
        scenario.reference(),
        scenario.duration,
        f"{path} (scenario {scenario.name})",
    )


def reference_times(duration: float) -> Array:
    """Sample times (s) of a reference: every 1 ms, at most 200 001 samples, end included."""
    n = min(math.ceil(duration / REFERENCE_PERIOD), 200_000) + 1
    return np.linspace(0.0, duration, n)


def with_reference(
    analysis: WorkspaceAnalysis, reference: Trajectory, times: Array
) -> tuple[WorkspaceAnalysis, str | None]:
    """The analysis with its trajectory report, or unchanged with the reason it has none (the
    reference leaves this robot's workspace)."""
    try:
        report = trajectory_report(reference, times, analysis.spec, analysis.loci)
    except UnreachableError as exc:
        return analysis, str(exc)
    return replace(analysis, trajectory=report), None


def summary_text(
    analyses: Sequence[WorkspaceAnalysis], points: Sequence[Sequence[float]] = ()
) -> str:
    """The headline numbers of each robot, one block per robot (volumes in litres)."""
    lines = []
    for a in analyses:
        s, t = a.summary(), a.trajectory
        lines.append(
            f"{a.spec.name}: reachable {s['volume_reachable_m3'] * 1e3:.3f} L "
            f"(+-{s['volume_reachable_error_m3'] * 1e3:.3f}), usable "
            f"{s['volume_usable_m3'] * 1e3:.3f} L (+-{s['volume_usable_error_m3'] * 1e3:.3f}), "
            f"GCI {s['gci']:.4f}"
        )
        if a.box is not None:
            b = a.box
            lines.append(
                f"  box |x| <= {b.half_x:.3f}, |y| <= {b.half_y:.3f}, z {b.z_low:.3f}.."
                f"{b.z_high:.3f} m ({b.volume * 1e3:.3f} L)"
            )
        if a.cylinder is not None:
            c = a.cylinder
            lines.append(
                f"  cylinder r {c.radius:.3f}, z {c.z_low:.3f}..{c.z_high:.3f} m "
                f"({c.volume * 1e3:.3f} L)"
            )
        if t is not None:
            lines.append(
                f"  reference: min singularity measure {t.singularity[0]:.3f} at "
                f"t = {t.singularity[1]:.3f} s, max condition {t.condition[0]:.2f}, peak torque "
                f"ratio {t.torque_ratio[0]:.3f}, {t.distance_direct[0] * 1e3:.1f} mm from "
                f"det A = 0, {t.distance_inverse[0] * 1e3:.1f} mm from det B = 0"
            )
        for p in points:
            r = point_report(a, p)
            lines.append(
                f"  point {r['point_m']} m: reachable {r['reachable']}, usable "
                f"{r['usable_pointwise']}, {r['distance_to_direct_locus_m'] * 1e3:.1f} mm from "
                f"det A = 0, {r['distance_to_inverse_locus_m'] * 1e3:.1f} mm from det B = 0"
            )
    return "\n".join(lines)


def _json_bytes(content: dict[str, Any]) -> bytes:
    """JSON (NaN and inf written as null), indented, one trailing newline."""

    def clean(x: Any) -> Any:
        if isinstance(x, float):
            return x if math.isfinite(x) else None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return (json.dumps(clean(content), indent=2, allow_nan=False) + "\n").encode("utf-8")


def write_json(path: Path, content: dict[str, Any]) -> Path:
    """JSON (NaN and inf written as null), atomically (staged, verified, renamed)."""
    return atomic.write_bytes_atomic(path, _json_bytes(content))


def write_outputs(
    analyses: Sequence[WorkspaceAnalysis],
    out: Path,
    header: dict[str, Any],
    path_points: Array | None,
    recording: bool = True,
    points: Sequence[Sequence[float]] = (),
) -> list[Path]:
    """Write workspace.json (with a point report for each of `points`, m), the PNG slices and
    workspace.rrd into out; returns the paths. Every file is staged (delta_sim.runtime.atomic)
    before any replaces an earlier one, so a failure (a full disk at any point) leaves the
    earlier set whole. Raises OSError (atomic.OutputError for a file, naming it) when the
    folder or a file cannot be written."""
    from delta_sim.workspace.plots import (
        MEASURES,
        comparison_figure,
        planes,
        slice_figure,
        stage_png,
    )
    from delta_sim.workspace.recording import stage_recording

    out.mkdir(parents=True, exist_ok=True)
    content = header | {
        "definitions": DEFINITIONS,
        "robots": {a.spec.name: a.to_dict(points) for a in analyses},
    }
    staged: list[atomic.StagedFile] = []
    try:
        staged.append(atomic.stage_bytes(out / "workspace.json", _json_bytes(content)))
        for analysis in analyses:
            slices = planes(analysis)
            for key, measure in MEASURES.items():
                fig = slice_figure(analysis, measure, path_points, slices)
                path = out / f"slices_{analysis.spec.name}_{key}.png"
                staged.append(stage_png(fig, path))
        if len(analyses) > 1:
            for key in ("conditioning", "force"):
                home_z = analyses[0].spec.home[2]
                fig = comparison_figure(analyses, MEASURES[key], home_z, path_points)
                staged.append(stage_png(fig, out / f"comparison_{key}.png", dpi=90))
        if recording:
            staged.append(stage_recording(analyses, out / "workspace.rrd", path_points))
        atomic.commit(staged)
    except BaseException:
        for f in staged:
            f.discard()
        raise
    return [f.path for f in staged]
