"""The workspace analysis as a Rerun recording (rerun-sdk 0.41), written atomically.

Per robot NAME (entity /NAME):
- maps/<measure>: the usable grid points of every 4th z layer (thinned in x and y to at most
  60 000 points) coloured by the measure (viridis, dark = low), one cloud per measure;
  legend: a text document with each colour scale's range (legend/text) and the colour ramp
  (legend/ramp);
- singularities/inverse (orange) and singularities/direct (red): points on the loci;
- regions/box and regions/cylinder: the largest usable box and cylinder, wireframe;
- trajectory: the reference's path; robot: the robot at its home pose (base, upper links, both
  rods of each parallelogram, platform) as line strips.
The blueprint has one tab per robot: a 3D view of the singularities and regions, one per
measure, and the legend.
"""

from __future__ import annotations

import errno
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from matplotlib import colormaps

from delta_sim._types import Array
from delta_sim.model import kinematics
from delta_sim.recording.reader import RecordingError, verify_complete
from delta_sim.runtime import atomic
from delta_sim.workspace.analysis import WorkspaceAnalysis
from delta_sim.workspace.plots import MEASURES

__all__ = ["APPLICATION_ID", "robot_strips", "stage_recording", "write_recording"]

APPLICATION_ID = "delta_sim_workspace"
_INVERSE_COLOR = (255, 140, 0)
_DIRECT_COLOR = (220, 20, 60)
_TRAJECTORY_COLOR = (255, 255, 255)
_ROBOT_COLOR = (70, 130, 180)
_MAX_LOCUS_POINTS = 40_000
_MAX_MAP_POINTS = 60_000
_LAYER_STRIDE = 4


def robot_strips(analysis: WorkspaceAnalysis, p: Sequence[float] | None = None) -> list[Array]:
    """Line strips (m) of the robot with its platform at p (default: its home pose): base and
    platform triangles, the upper links A_iB_i and both rods of each parallelogram (offset
    +-rod_spacing/2 along y_i)."""
    g = analysis.spec.params.geometry
    pose = analysis.spec.home if p is None else np.asarray(p, dtype=float)
    q = kinematics.actuated_angles(pose, g, analysis.spec.branch)
    base, elbows = kinematics.base_points(g), kinematics.elbow_points(q, g)
    plat = kinematics.platform_points(pose, g)
    y_axes = kinematics.limb_rotations(g)[:, :, 1]
    strips = [np.vstack([base, base[:1]]), np.vstack([plat, plat[:1]])]
    strips += [np.vstack([base[i], elbows[i]]) for i in range(3)]
    for i in range(3):
        for side in (-0.5, 0.5):
            offset = side * g.rod_spacing * y_axes[i]
            strips.append(np.vstack([elbows[i] + offset, plat[i] + offset]))
    return strips


def _colors(values: Array, low: float, high: float) -> Array:
    scaled = np.clip((values - low) / (high - low if high > low else 1.0), 0.0, 1.0)
    return (colormaps["viridis"](scaled)[:, :3] * 255).astype(np.uint8)


def _subsample(points: Array, limit: int) -> Array:
    return points if len(points) <= limit else points[:: -(-len(points) // limit)]


def _log_robot(rec: rr.RecordingStream, analysis: WorkspaceAnalysis, path: Array | None) -> str:
    name = analysis.spec.name
    maps, usable = analysis.maps, analysis.usable
    pts = analysis.grid.points()
    # Every _LAYER_STRIDE-th z layer, so that the inside shows between the layers.
    layers = usable[:, :, ::_LAYER_STRIDE]
    stride = max(1, int(np.ceil(np.sqrt(np.count_nonzero(layers) / _MAX_MAP_POINTS))))
    sub = np.zeros_like(usable)
    sub[::stride, ::stride, ::_LAYER_STRIDE] = True
    chosen = usable & sub
    legend = [f"# {name}: colour scales (viridis: dark = low, bright = high)", ""]
    for key, measure in MEASURES.items():
        values = measure.values(maps)[chosen]
        finite = np.isfinite(values)
        low, high = (
            (float(np.percentile(values[finite], 1)), float(np.percentile(values[finite], 99)))
            if finite.any()
            else (0.0, 1.0)
        )
        rec.log(
            f"{name}/maps/{key}",
            rr.Points3D(
                pts[chosen][finite].astype(np.float32),
                colors=_colors(values[finite], low, high),
                radii=0.0015,
            ),
            static=True,
        )
        legend.append(f"- **{key}**: {measure.label}, from {low:.4g} (dark) to {high:.4g} (bright)")
    ramp = (colormaps["viridis"](np.linspace(0, 1, 256))[None, :, :3] * 255).astype(np.uint8)
    rec.log(f"{name}/legend/ramp", rr.Image(np.repeat(ramp, 16, axis=0)), static=True)
    legend += [
        "",
        "- orange points: inverse singularities (det B = 0, the reachable boundary)",
        "- red points: direct singularities (det A = 0)",
        "- white line: the reference trajectory; blue: the robot at its home pose",
        "- green wireframes: the largest usable box and cylinder on the z axis",
    ]
    rec.log(
        f"{name}/legend/text",
        rr.TextDocument("\n".join(legend), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    for kind, locus, color in (
        ("inverse", analysis.loci.inverse, _INVERSE_COLOR),
        ("direct", analysis.loci.direct, _DIRECT_COLOR),
    ):
        shown = _subsample(locus, _MAX_LOCUS_POINTS).astype(np.float32)
        rec.log(
            f"{name}/singularities/{kind}",
            rr.Points3D(shown, colors=color, radii=0.001),
            static=True,
        )
    if analysis.box is not None:
        b = analysis.box
        rec.log(
            f"{name}/regions/box",
            rr.Boxes3D(
                centers=[(0.0, 0.0, 0.5 * (b.z_low + b.z_high))],
                half_sizes=[(b.half_x, b.half_y, 0.5 * (b.z_high - b.z_low))],
                colors=(50, 205, 50),
                fill_mode=rr.components.FillMode.MajorWireframe,
            ),
            static=True,
        )
    if analysis.cylinder is not None:
        c = analysis.cylinder
        rec.log(
            f"{name}/regions/cylinder",
            rr.Cylinders3D(
                lengths=[c.z_high - c.z_low],
                radii=[c.radius],
                centers=[(0.0, 0.0, 0.5 * (c.z_low + c.z_high))],
                colors=(144, 238, 144),
                fill_mode=rr.components.FillMode.MajorWireframe,
            ),
            static=True,
        )
    if path is not None:
        rec.log(
            f"{name}/trajectory",
            rr.LineStrips3D([path.astype(np.float32)], colors=_TRAJECTORY_COLOR, radii=0.0015),
            static=True,
        )
    rec.log(
        f"{name}/robot",
        rr.LineStrips3D(robot_strips(analysis), colors=_ROBOT_COLOR, radii=0.003),
        static=True,
    )
    return name


def _tab(name: str) -> rrb.Container:
    common = [f"/{name}/robot", f"/{name}/trajectory"]
    views: list[rrb.View] = [
        rrb.Spatial3DView(
            origin="/",
            contents=[f"/{name}/singularities/**", f"/{name}/regions/**", *common],
            name="singularities and usable regions",
        )
    ]
    views += [
        rrb.Spatial3DView(origin="/", contents=[f"/{name}/maps/{key}", *common], name=key)
        for key in MEASURES
    ]
    legend = rrb.Vertical(
        rrb.TextDocumentView(origin=f"/{name}/legend/text", name="legend"),
        rrb.Spatial2DView(origin=f"/{name}/legend/ramp", name="colour ramp: low to high"),
        row_shares=[3, 1],
    )
    return rrb.Horizontal(rrb.Grid(*views, grid_columns=3), legend, column_shares=[4, 1], name=name)


def stage_recording(
    analyses: Sequence[WorkspaceAnalysis], path: Path, trajectory: Array | None = None
) -> atomic.StagedFile:
    """Write every analysis (and the reference path (n, 3) m, if any) to a verified temporary
    file beside path, not yet renamed into place (delta_sim.runtime.atomic). Rerun's file
    sink writes through a pipe that delta_sim copies to disk (atomic.stage_stream), so a full
    disk is an atomic.OutputError here, never a hang or a silently cut file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blueprint = rrb.Blueprint(rrb.Tabs(*[_tab(a.spec.name) for a in analyses]))

    def produce(target: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        try:
            rec.save(target, default_blueprint=blueprint)
            rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            for analysis in analyses:
                _log_robot(rec, analysis, trajectory)
            rec.flush()
        finally:
            rec.disconnect()  # closes the file sink: writes the footer

    def verify(tmp: Path) -> None:
        try:
            verify_complete(tmp)
        except RecordingError as exc:
            raise OSError(errno.EIO, f"the written file is incomplete ({exc})") from None

    return atomic.stage_stream(path, produce, verify)


def write_recording(
    analyses: Sequence[WorkspaceAnalysis], path: Path, trajectory: Array | None = None
) -> Path:
    """Write every analysis (and the reference path (n, 3) m, if any) to path, atomically
    (stage_recording); returns path."""
    atomic.commit([stage_recording(analyses, path, trajectory)])
    return Path(path)
