"""Rerun recordings of a scenario: every controller's run side by side, readable back headless.

One ``.rrd`` file per scenario (application id ``delta_sim``, recording name = the scenario's
name). Time series are written column-wise (one ``send_columns`` per signal, never one log per
sample) on the timeline ``time`` (a duration, integer nanoseconds of the control instant). The
robot is drawn at the display rate from the poses a RunResult already keeps.

Entity-path layout (``<run>`` is the controller name made entity-safe: characters outside
``[A-Za-z0-9_-]`` become ``_``; the exact mapping is stored in the ``delta_sim`` property):

=============================================  ==============================================
``runs/<run>/t``                               control instant t (s), float64 Scalars: the
                                               bit-exact copy of RunResult.t (the ``time``
                                               timeline is round(t * 1e9) ns, for display)
``runs/<run>/joint_<i>/<signal>``              i in 1..3, signal in q, q_d, e (= q_d - q),
                                               qdot, qdot_d, qddot, qddot_d, tau (applied),
                                               tau_command, kp, ki, kd (rad, rad/s, rad/s^2,
                                               N.m; gains in the controller's units)
``runs/<run>/disturbance/<part>``              joint_torque_1..3 (N.m), platform_force_x|y|z
                                               (N), platform_torque_x|y|z (N.m)
``runs/<run>/cartesian/<axis>/p``, ``.../p_d``  platform actual and desired position (m),
                                               axis in x, y, z
``runs/<run>/cartesian/error_norm``            |p_d - p| (m)
``runs/<run>/loop_closure``                    loop-closure error (m)
``runs/<run>/status``                          static TextDocument: status and message
``runs/<run>/robot/<body>``                    world Transform3D of the body at pose_t
                                               (static for bodies welded to the world)
``runs/<run>/robot/<body>/<kind>``             static geoms of the body in its frame, kind in
                                               capsules, cylinders, boxes, ellipsoids
``runs/<run>/path/desired``, ``.../actual``    static LineStrips3D of p_d and p (m)
=============================================  ==============================================

Every scalar is float64 in Rerun, so signals round-trip bit-exactly. Transforms and geometry are
float32 (display only; not read back).

Recording properties (``/__properties/<name>``, static, each one ``AnyValues`` string field
``json`` holding a JSON document):

- ``delta_sim``: ``{"format": "delta_sim.recording", "version": 1, "runs": [...]}`` with, per
  run in the original order, its controller name, entity part, status, message, number of
  samples n and number of poses;
- ``scenario`` and ``metrics``: the dicts given to :func:`write_recording`.

JSON keeps str/int/float/bool/None, lists and dicts (NaN and inf included); tuples come back as
lists and non-string keys as strings. NumPy scalars and arrays are converted with ``.item()`` /
``.tolist()``.

Why t is stored twice: ns / 1e9 is not always the float64 t came from (for t = k * 1 ms,
k <= 4000, 564 of 4001 instants differ by up to 4.4e-16 s), so metrics integrated over the
timeline would not be bit-equal; read_recording returns the float64 series.

A blueprint laid out like the paper's figures is sent with the file as its default blueprint.
Files are written atomically: to a temporary file beside the target, then ``os.replace``.
Reading needs neither viewer nor server (rerun.chunk.RrdReader); a file without footer or cut
short is read message by message and its complete runs are returned.
"""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import uuid
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray
from rerun.error_utils import RerunWarning, catch_and_log_exceptions

from delta_sim.simulation import RunResult

__all__ = [
    "APPLICATION_ID",
    "FORMAT",
    "FORMAT_VERSION",
    "TIMELINE",
    "RecordingContents",
    "RecordingError",
    "RunSignals",
    "make_blueprint",
    "open_viewer",
    "read_recording",
    "run_entity",
    "write_recording",
]

Array = NDArray[np.float64]

APPLICATION_ID = "delta_sim"
FORMAT = "delta_sim.recording"
FORMAT_VERSION = 1
TIMELINE = "time"

_JOINT_SIGNALS = (
    "q", "q_d", "e", "qdot", "qdot_d", "qddot", "qddot_d", "tau", "tau_command", "kp", "ki", "kd",
)  # fmt: skip
_AXES = ("x", "y", "z")
_DISTURBANCE_PARTS = (
    *(f"joint_torque_{i}" for i in (1, 2, 3)),
    *(f"platform_force_{a}" for a in _AXES),
    *(f"platform_torque_{a}" for a in _AXES),
)
# RunResult fields of shape (n, 3) stored one column per joint as joint_<i>/<field>.
_VECTOR_FIELDS = ("q", "q_d", "qdot", "qdot_d", "qddot", "qddot_d", "tau", "tau_command")
_GAIN_NAMES = ("kp", "ki", "kd")
_FIG7_QUANTITIES = (("q", "rad"), ("qdot", "rad/s"), ("qddot", "rad/s²"), ("tau", "N·m"))
# Per-run colours (tab10), RGB.
_PALETTE = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)  # fmt: skip
_DESIRED_COLOR = (40, 40, 40)
# .rrd framing as written by rerun-sdk 0.41 (checked on its files, not a documented API): a
# 12-byte stream header starting with b"RRF2", then messages of (u64 kind, u64 length,
# payload), little-endian; kind 0 ends the stream. Only used to salvage a cut file.
_RRD_MAGIC = b"RRF2"
_RRD_HEADER = 12
_RRD_FRAME = struct.Struct("<QQ")


class RecordingError(ValueError):
    """A file that is missing, not an .rrd, not a delta_sim recording, or unreadable."""


@dataclass
class RunSignals:
    """One run read back from a recording: the RunResult's signals as float64 arrays.

    t (s), shape (n,); q, q_d, qdot, qdot_d, qddot, qddot_d (rad, rad/s, rad/s^2), tau, tau_command
    (N.m): (n, 3); gains: (n, 3 joints, kp ki kd); disturbance: (n, 9) joint torque (N.m),
    platform force (N), platform torque (N.m); p, p_d (m): (n, 3); loop_closure (m): (n,).
    """

    controller: str
    t: Array
    q: Array
    q_d: Array
    qdot: Array
    qdot_d: Array
    qddot: Array
    qddot_d: Array
    tau: Array
    tau_command: Array
    gains: Array
    disturbance: Array
    p: Array
    p_d: Array
    loop_closure: Array
    status: Literal["complete", "diverged"] = "complete"
    message: str = ""

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def complete(self) -> bool:
        return self.status == "complete"


@dataclass
class RecordingContents:
    """What read_recording returns.

    runs: by controller name, in the order they were written. complete is False when the file
    had to be read without its footer (a writer that never closed, or a cut file) and missing
    names the runs that could not be recovered from it.
    """

    path: Path
    scenario: dict[str, Any]
    metrics: dict[str, Any]
    runs: dict[str, RunSignals]
    complete: bool = True
    missing: tuple[str, ...] = field(default_factory=tuple)


# --------------------------------------------------------------------------------------------
# Entity paths


def _entity_parts(controllers: Sequence[str]) -> dict[str, str]:
    """Unique entity-safe path parts for the controller names, in order."""
    parts: dict[str, str] = {}
    used: set[str] = set()
    for name in controllers:
        if name in parts:
            raise ValueError(f"two runs are named {name!r}; controller names must be unique")
        base = re.sub(r"[^A-Za-z0-9_-]", "_", name) or "run"
        part, k = base, 2
        while part in used:
            part, k = f"{base}_{k}", k + 1
        parts[name] = part
        used.add(part)
    return parts


def run_entity(part: str) -> str:
    """The entity path of a run, from its entity part (see the module docstring)."""
    return f"runs/{part}"


def _scalar_entities(result: RunResult) -> Iterator[tuple[str, Array]]:
    """(entity suffix, float64 signal of shape (n,)) for every time series of a run."""
    yield "t", result.t
    e = result.q_d - result.q
    per_joint: dict[str, Array] = {
        "q": result.q, "q_d": result.q_d, "e": e, "qdot": result.qdot, "qdot_d": result.qdot_d,
        "qddot": result.qddot, "qddot_d": result.qddot_d, "tau": result.tau,
        "tau_command": result.tau_command, "kp": result.gains[:, :, 0],
        "ki": result.gains[:, :, 1], "kd": result.gains[:, :, 2],
    }  # fmt: skip
    for i in range(3):
        for name in _JOINT_SIGNALS:
            yield f"joint_{i + 1}/{name}", per_joint[name][:, i]
    for k, part in enumerate(_DISTURBANCE_PARTS):
        yield f"disturbance/{part}", result.disturbance[:, k]
    for k, axis in enumerate(_AXES):
        yield f"cartesian/{axis}/p", result.p[:, k]
        yield f"cartesian/{axis}/p_d", result.p_d[:, k]
    yield "cartesian/error_norm", np.linalg.norm(result.p_d - result.p, axis=1)
    yield "loop_closure", result.loop_closure


def _series_label(suffix: str) -> str:
    """ "joint_2/q_d" -> "q_d 2", "cartesian/x/p" -> "p x", "disturbance/platform_force_x" ->
    "platform_force_x"."""
    parts = suffix.split("/")
    if parts[0].startswith("joint_"):
        return f"{parts[1]} {parts[0].removeprefix('joint_')}"
    if parts[0] == "cartesian" and len(parts) == 3:
        return f"{parts[2]} {parts[1]}"
    return parts[-1]


def _series_style(controller: str, suffix: str, color: tuple[int, int, int]) -> rr.SeriesLines:
    desired = suffix.endswith("_d")
    return rr.SeriesLines(
        names=f"{controller}: {_series_label(suffix)}",
        colors=_DESIRED_COLOR if desired else color,
        widths=1.0 if desired else 1.5,
    )


# --------------------------------------------------------------------------------------------
# Blueprint


def _series_view(name: str, entities: Iterable[str]) -> rrb.TimeSeriesView:
    contents = [f"+ /{path}" for path in entities]
    return rrb.TimeSeriesView(origin="/", contents=contents or ["- /**"], name=name)


def make_blueprint(
    controllers: Sequence[str],
    fuzzy: Sequence[str] | None = None,
) -> rrb.Blueprint:
    """The default blueprint, laid out like the paper's figures.

    controllers: run names in order; fuzzy: those whose gains are scheduled (default: names
    containing "fuzzy"; when there are none, the gains tab shows every run). Tabs: "Fig. 7
    joint motion" (q, qdot, qddot, tau: one view per quantity and joint, all runs), "Fig. 8
    tracking" (per run: q and q_d per joint, and the joint errors), "Fig. 9 gains" (Kp, Ki, Kd
    per joint), "3D" (one Spatial3DView per run: robot and paths), "Cartesian and loop
    closure".
    """
    parts = _entity_parts(controllers)
    if fuzzy is None:
        fuzzy = [c for c in controllers if "fuzzy" in c.lower()]
    gain_runs = [parts[c] for c in (fuzzy or controllers)]
    runs = [parts[c] for c in controllers]
    joints = (1, 2, 3)

    fig7 = rrb.Grid(
        contents=[
            _series_view(f"{sig} {j} ({unit})", (f"runs/{r}/joint_{j}/{sig}" for r in runs))
            for sig, unit in _FIG7_QUANTITIES
            for j in joints
        ],
        grid_columns=3,
        name="Fig. 7 joint motion",
    )
    fig8 = rrb.Horizontal(
        contents=[
            rrb.Vertical(
                contents=[
                    *(
                        _series_view(
                            f"{c}: q {j}, q_d {j} (rad)",
                            (f"runs/{parts[c]}/joint_{j}/q", f"runs/{parts[c]}/joint_{j}/q_d"),
                        )
                        for j in joints
                    ),
                    _series_view(
                        f"{c}: e = q_d - q (rad)", (f"runs/{parts[c]}/joint_{j}/e" for j in joints)
                    ),
                ],
                name=c,
            )
            for c in controllers
        ],
        name="Fig. 8 tracking",
    )
    fig9 = rrb.Grid(
        contents=[
            _series_view(
                f"{gain.capitalize()} {j}", (f"runs/{r}/joint_{j}/{gain}" for r in gain_runs)
            )
            for gain in _GAIN_NAMES
            for j in joints
        ],
        grid_columns=3,
        name="Fig. 9 gains",
    )
    spatial = rrb.Horizontal(
        contents=[
            rrb.Spatial3DView(
                origin="/",
                contents=[f"+ /runs/{parts[c]}/robot/**", f"+ /runs/{parts[c]}/path/**"],
                name=f"{c}: robot and paths",
            )
            for c in controllers
        ],
        name="3D",
    )
    cartesian = rrb.Grid(
        contents=[
            *(
                _series_view(
                    f"p_{a}, p_d_{a} (m)",
                    (f"runs/{r}/cartesian/{a}/{s}" for r in runs for s in ("p", "p_d")),
                )
                for a in _AXES
            ),
            _series_view("|p_d - p| (m)", (f"runs/{r}/cartesian/error_norm" for r in runs)),
            _series_view("loop closure (m)", (f"runs/{r}/loop_closure" for r in runs)),
        ],
        grid_columns=3,
        name="Cartesian and loop closure",
    )
    return rrb.Blueprint(
        rrb.Tabs(fig7, fig8, fig9, spatial, cartesian, active_tab=0),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


# --------------------------------------------------------------------------------------------
# Geometry


def _quat_to_mat(q_wxyz: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in w, x, y, z order."""
    w, x, y, z = np.moveaxis(np.asarray(q_wxyz, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _xyzw(q_wxyz: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """MuJoCo (w, x, y, z) quaternions to Rerun's (x, y, z, w), float32."""
    q = np.asarray(q_wxyz, dtype=np.float32)
    return np.ascontiguousarray(q[..., [1, 2, 3, 0]])


def _geom_archetypes(model: mujoco.MjModel, body: int) -> list[tuple[str, Any]]:
    """(child entity name, static archetype) for the body's geoms, in the body frame.

    MuJoCo sizes: capsule and cylinder (radius, half-length), box half-sizes, sphere radius,
    ellipsoid semi-axes; capsules and cylinders lie along the geom's local z. Planes, meshes,
    height fields and SDFs are not drawn.
    """
    ids = np.flatnonzero(model.geom_bodyid == body)
    by_type: dict[int, list[int]] = {}
    for g in ids:
        by_type.setdefault(int(model.geom_type[g]), []).append(int(g))
    out: list[tuple[str, Any]] = []
    gt = mujoco.mjtGeom

    def common(g: list[int]) -> dict[str, Any]:
        rgba = np.clip(np.round(model.geom_rgba[g] * 255), 0, 255).astype(np.uint8)
        return {"quaternions": _xyzw(model.geom_quat[g]), "colors": rgba}

    if caps := by_type.get(int(gt.mjGEOM_CAPSULE)):
        size = model.geom_size[caps]
        axis = _quat_to_mat(model.geom_quat[caps])[:, :, 2]
        # Rerun's capsule runs from its origin along +z: start at the lower cap's centre.
        start = model.geom_pos[caps] - size[:, 1:2] * axis
        out.append(
            (
                "capsules",
                rr.Capsules3D(
                    lengths=2 * size[:, 1], radii=size[:, 0], translations=start, **common(caps)
                ),
            )
        )
    if cyls := by_type.get(int(gt.mjGEOM_CYLINDER)):
        size = model.geom_size[cyls]
        out.append(
            (
                "cylinders",
                rr.Cylinders3D(
                    lengths=2 * size[:, 1],
                    radii=size[:, 0],
                    centers=model.geom_pos[cyls],
                    **common(cyls),
                ),
            )
        )
    if boxes := by_type.get(int(gt.mjGEOM_BOX)):
        out.append(
            (
                "boxes",
                rr.Boxes3D(
                    half_sizes=model.geom_size[boxes],
                    centers=model.geom_pos[boxes],
                    fill_mode="solid",
                    **common(boxes),
                ),
            )
        )
    spheres = by_type.get(int(gt.mjGEOM_SPHERE), []) + by_type.get(int(gt.mjGEOM_ELLIPSOID), [])
    if spheres:
        size = np.array(
            [
                np.repeat(model.geom_size[g, 0], 3)
                if model.geom_type[g] == gt.mjGEOM_SPHERE
                else model.geom_size[g]
                for g in spheres
            ]
        )
        out.append(
            (
                "ellipsoids",
                rr.Ellipsoids3D(
                    half_sizes=size,
                    centers=model.geom_pos[spheres],
                    fill_mode="solid",
                    **common(spheres),
                ),
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# Writing


def _json_default(value: object) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable: {value!r}")


def _to_json(value: object, what: str) -> str:
    try:
        return json.dumps(value, default=_json_default, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"the {what} must be JSON-compatible: {exc}") from exc


def _ns(t: Array) -> NDArray[np.timedelta64]:
    """Seconds to a timedelta64[ns] array, rounded to the nearest nanosecond.

    Rerun's TimeColumn(duration=...) reads a plain int or float array as SECONDS (and
    truncates after multiplying by 1e9); a timedelta64[ns] array is taken exactly.
    """
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _check_result(result: RunResult) -> int:
    n = len(result.t)
    shapes = {
        "q": (n, 3), "q_d": (n, 3), "qdot": (n, 3), "qdot_d": (n, 3), "qddot": (n, 3),
        "qddot_d": (n, 3), "tau": (n, 3), "tau_command": (n, 3), "gains": (n, 3, 3),
        "disturbance": (n, 9), "p": (n, 3), "p_d": (n, 3), "loop_closure": (n,),
    }  # fmt: skip
    for name, shape in shapes.items():
        got = np.shape(getattr(result, name))
        if got != shape:
            raise ValueError(
                f"run {result.controller!r}: {name} has shape {got}, expected {shape}; "
                "pass result.truncated() for an incomplete run"
            )
    m = len(result.pose_t)
    nb = len(result.body_names)
    if np.shape(result.body_pos) != (m, nb, 3) or np.shape(result.body_quat) != (m, nb, 4):
        raise ValueError(f"run {result.controller!r}: body poses do not match pose_t and bodies")
    if n and not np.all(np.isfinite(result.t)):
        raise ValueError(f"run {result.controller!r}: t is not finite; pass result.truncated()")
    if m and not np.all(np.isfinite(result.pose_t)):
        raise ValueError(f"run {result.controller!r}: pose_t is not finite")
    return n


def _log_run(
    rec: rr.RecordingStream,
    result: RunResult,
    part: str,
    color: tuple[int, int, int],
    model: mujoco.MjModel,
) -> None:
    base = run_entity(part)
    n = len(result.t)
    name = result.controller
    text = result.status if not result.message else f"{result.status}: {result.message}"
    rec.log(f"{base}/status", rr.TextDocument(text), static=True, strict=True)
    if n:
        time = [rr.TimeColumn(TIMELINE, duration=_ns(result.t))]
        for suffix, values in _scalar_entities(result):
            path = f"{base}/{suffix}"
            rec.log(path, _series_style(name, suffix, color), static=True, strict=True)
            rec.send_columns(
                path,
                indexes=time,
                columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)),
                strict=True,
            )
        rec.log(
            f"{base}/path/desired",
            rr.LineStrips3D([result.p_d.astype(np.float32)], colors=_DESIRED_COLOR, radii=0.0008),
            static=True,
            strict=True,
        )
        rec.log(
            f"{base}/path/actual",
            rr.LineStrips3D([result.p.astype(np.float32)], colors=color, radii=0.001),
            static=True,
            strict=True,
        )

    # The robot: one world transform per body at the display rate, geoms static beneath it.
    pose_time = [rr.TimeColumn(TIMELINE, duration=_ns(result.pose_t))]
    for j, body_name in enumerate(result.body_names):
        body = model.body(body_name).id
        path = f"{base}/robot/{body_name}"
        for child, archetype in _geom_archetypes(model, body):
            rec.log(f"{path}/{child}", archetype, static=True, strict=True)
        if not len(result.pose_t):
            continue
        if model.body_weldid[body] == 0:  # welded to the world: it never moves
            rec.log(
                path,
                rr.Transform3D(
                    translation=result.body_pos[0, j].astype(np.float32),
                    quaternion=_xyzw(result.body_quat[0, j]),
                ),
                static=True,
                strict=True,
            )
        else:
            rec.send_columns(
                path,
                indexes=pose_time,
                columns=rr.Transform3D.columns(
                    translation=result.body_pos[:, j].astype(np.float32),
                    quaternion=_xyzw(result.body_quat[:, j]),
                ),
                strict=True,
            )


def _log_recording(
    rec: rr.RecordingStream,
    scenario_name: str,
    scenario_json: str,
    metrics_json: str,
    results: Sequence[RunResult],
    model: mujoco.MjModel,
) -> None:
    """Log a whole scenario into rec (any sink). Properties go first and are flushed, so a cut
    file still says what it is."""
    parts = _entity_parts([r.controller for r in results])
    runs = [
        {
            "controller": r.controller,
            "entity": parts[r.controller],
            "status": r.status,
            "message": r.message,
            "n": len(r.t),
            "n_pose": len(r.pose_t),
        }
        for r in results
    ]
    header = {"format": FORMAT, "version": FORMAT_VERSION, "runs": runs}
    # Strict: a misuse of the Rerun API raises instead of being logged as a warning, so a
    # failed write never produces a silently incomplete file.
    with catch_and_log_exceptions(context="delta_sim.recording", strict=True):
        rec.send_recording_name(scenario_name)
        rec.send_property("delta_sim", rr.AnyValues(json=_to_json(header, "run list")))
        rec.send_property("scenario", rr.AnyValues(json=scenario_json))
        rec.send_property("metrics", rr.AnyValues(json=metrics_json))
        rec.flush()
        # Geoms of the world body itself (none in this model) are static world geometry.
        for child, archetype in _geom_archetypes(model, 0):
            rec.log(f"world/{child}", archetype, static=True, strict=True)
        for k, result in enumerate(results):
            _log_run(rec, result, parts[result.controller], _PALETTE[k % len(_PALETTE)], model)
        rec.flush()


def _fuzzy_runs(results: Sequence[RunResult]) -> list[str]:
    """Runs whose gains are scheduled: named fuzzy*, or with gains that change over time."""
    out = []
    for r in results:
        varying = len(r.gains) > 1 and bool(np.any(np.ptp(r.gains, axis=0) > 0))
        if "fuzzy" in r.controller.lower() or varying:
            out.append(r.controller)
    return out


def write_recording(
    path: Path,
    scenario_name: str,
    scenario: dict[str, Any],
    metrics: dict[str, Any],
    results: Sequence[RunResult],
    model: mujoco.MjModel,
) -> Path:
    """Write one scenario's runs to an .rrd file at path, atomically; returns path.

    results: each controller's RunResult (complete, or truncated() when diverged), with unique
    controller names; model: the MuJoCo model they ran on (for the bodies' geoms). scenario and
    metrics must be JSON-compatible (see the module docstring). The file is written to a
    temporary file in the same directory and moved onto path only once closed, so a failure
    never leaves a partial file under path and an earlier file there survives it.
    """
    path = Path(path)
    names = [r.controller for r in results]
    _entity_parts(names)  # unique names, before anything is written
    for r in results:
        _check_result(r)
        for body_name in r.body_names:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name) < 0:
                raise ValueError(f"run {r.controller!r}: body {body_name!r} is not in the model")
    scenario_json = _to_json(scenario, "scenario")
    metrics_json = _to_json(metrics, "metrics")
    blueprint = make_blueprint(names, _fuzzy_runs(results))

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    try:
        rec.save(tmp, default_blueprint=blueprint)
        _log_recording(rec, scenario_name, scenario_json, metrics_json, results, model)
        rec.flush()
        rec.disconnect()  # closes the file sink: writes the footer
        if not tmp.is_file():
            raise OSError(f"rerun did not write {tmp}")
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            tmp.unlink(missing_ok=True)
        raise
    return path


# --------------------------------------------------------------------------------------------
# Reading


@dataclass
class _Collected:
    properties: dict[str, str] = field(default_factory=dict)
    # entity path (without the leading "/") -> list of (time ns, values) pieces
    scalars: dict[str, list[tuple[NDArray[np.int64], Array]]] = field(default_factory=dict)


def _list_values(column: pa.ChunkedArray | pa.Array) -> pa.Array:
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    return column


def _collect(chunks: Iterable[Any], out: _Collected) -> None:
    """Gather properties and scalar columns from chunks (rerun.chunk.Chunk)."""
    for chunk in chunks:
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if entity.startswith("__properties/") and "json" in names:
            values = _list_values(batch.column("json")).to_pylist()
            for row in values:
                if row:
                    out.properties[entity.removeprefix("__properties/")] = row[-1]
        elif "Scalars:scalars" in names and TIMELINE in names and entity.startswith("runs/"):
            column = _list_values(batch.column("Scalars:scalars"))
            offsets = np.asarray(column.offsets)
            if np.any(np.diff(offsets) != 1):
                raise RecordingError(f"{entity}: expected one scalar per row")
            values = np.asarray(column.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
            time = _list_values(batch.column(TIMELINE)).cast(pa.int64())
            ns = np.asarray(time.to_numpy(zero_copy_only=False), dtype=np.int64)
            out.scalars.setdefault(entity, []).append((ns, values))


def _salvage(data: bytes, target: Path) -> bool:
    """Write to target the prefix of data made of whole messages; False if none."""
    if data[:4] != _RRD_MAGIC or len(data) < _RRD_HEADER:
        return False
    off, end = _RRD_HEADER, _RRD_HEADER
    while off + _RRD_FRAME.size <= len(data):
        kind, length = _RRD_FRAME.unpack_from(data, off)
        if kind == 0 or off + _RRD_FRAME.size + length > len(data):
            break
        off += _RRD_FRAME.size + length
        end = off
    if end == _RRD_HEADER:
        return False
    target.write_bytes(data[:end])
    return True


def _read_chunks(path: Path) -> tuple[_Collected, bool]:
    """All properties and scalar columns of the file's recording; (collected, complete).

    In order: the indexed store (needs the footer); else the file's messages in order (a
    writer that never closed: no footer, but whole messages); else the whole messages of a
    cut file, salvaged into a temporary copy. rerun-sdk 0.41 may report a cut file from the
    RrdReader constructor or only from its first use, so every step is attempted as a whole.
    """
    with open(path, "rb") as fh:
        if fh.read(len(_RRD_MAGIC)) != _RRD_MAGIC:
            raise RecordingError(f"{path}: not an .rrd file")
    with warnings.catch_warnings():
        # "RRD file has no footer/manifest": expected for a writer that never closed.
        warnings.simplefilter("ignore", RerunWarning)
        errors: list[str] = []
        for complete, attempt in ((True, _read_store), (False, _read_stream)):
            out = _Collected()
            try:
                attempt(path, out)
                return out, complete
            except RecordingError:
                raise
            except Exception as exc:
                errors.append(f"{type(exc).__name__}: {exc}")
        out = _Collected()
        with tempfile.TemporaryDirectory() as tmp:
            trimmed = Path(tmp) / "salvaged.rrd"
            if _salvage(path.read_bytes(), trimmed):
                try:
                    _read_stream(trimmed, out)
                except RecordingError:
                    raise
                except Exception as exc:  # a damaged message: what came before it is kept
                    errors.append(f"{type(exc).__name__}: {exc}")
        if not out.properties and not out.scalars:
            raise RecordingError(f"{path}: unreadable .rrd file ({errors[-1]})")
        return out, False


def _read_store(path: Path, out: _Collected) -> None:
    reader = rr.chunk.RrdReader(path)
    if not reader.recordings():
        raise RecordingError(f"{path}: the .rrd file holds no recording")
    _collect(reader.store().stream(), out)


def _read_stream(path: Path, out: _Collected) -> None:
    _collect(rr.chunk.RrdReader(path).stream(), out)


def _signal(collected: _Collected, entity: str, n: int) -> Array | None:
    pieces = collected.scalars.get(entity)
    if n == 0:
        return np.zeros(0)
    if not pieces:
        return None
    ns = np.concatenate([p[0] for p in pieces])
    values = np.concatenate([p[1] for p in pieces])
    order = np.argsort(ns, kind="stable")
    values = values[order]
    return values if len(values) == n else None


def _run_signals(collected: _Collected, run: dict[str, Any]) -> RunSignals | None:
    """A run's signals, or None if any of them is missing or incomplete."""
    base = run_entity(str(run["entity"]))
    n = int(run["n"])

    def get(suffix: str) -> Array | None:
        return _signal(collected, f"{base}/{suffix}", n)

    t = get("t")
    if t is None:
        return None
    arrays: dict[str, Array] = {}
    for name in _VECTOR_FIELDS:
        cols = [get(f"joint_{i}/{name}") for i in (1, 2, 3)]
        if any(c is None for c in cols):
            return None
        arrays[name] = np.stack(cols, axis=1).reshape(n, 3)  # type: ignore[arg-type]
    gains = np.zeros((n, 3, 3))
    for i in range(3):
        for k, gain in enumerate(_GAIN_NAMES):
            col = get(f"joint_{i + 1}/{gain}")
            if col is None:
                return None
            gains[:, i, k] = col
    disturbance = np.zeros((n, 9))
    for k, part in enumerate(_DISTURBANCE_PARTS):
        col = get(f"disturbance/{part}")
        if col is None:
            return None
        disturbance[:, k] = col
    p, p_d = np.zeros((n, 3)), np.zeros((n, 3))
    for k, axis in enumerate(_AXES):
        cp, cd = get(f"cartesian/{axis}/p"), get(f"cartesian/{axis}/p_d")
        if cp is None or cd is None:
            return None
        p[:, k], p_d[:, k] = cp, cd
    loop = get("loop_closure")
    if loop is None:
        return None
    status = run.get("status", "complete")
    return RunSignals(
        controller=str(run["controller"]),
        t=t,
        gains=gains,
        disturbance=disturbance,
        p=p,
        p_d=p_d,
        loop_closure=loop,
        status="diverged" if status == "diverged" else "complete",
        message=str(run.get("message", "")),
        **arrays,
    )


def _property(collected: _Collected, path: Path, name: str) -> Any:
    text = collected.properties.get(name)
    if text is None:
        raise RecordingError(f"{path}: no {name!r} property: not a delta_sim recording or cut")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{path}: the {name!r} property is not valid JSON") from exc


def read_recording(path: Path) -> RecordingContents:
    """Read a recording written by write_recording: scenario, metrics and every run's signals.

    Headless (no viewer, no server). Signals come back bit-equal to the RunResult's (t
    included: it is stored as a float64 series beside the nanosecond timeline). A file
    without a footer (its writer never closed) or cut short is read message by message: the
    runs it holds entirely are returned and the others listed in ``missing``. Raises
    RecordingError, naming the file, for a missing, foreign, corrupt or unreadable file.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording file")
    collected, complete = _read_chunks(path)
    header = _property(collected, path, "delta_sim")
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RecordingError(f"{path}: not a delta_sim recording")
    if header.get("version") != FORMAT_VERSION:
        raise RecordingError(
            f"{path}: recording format version {header.get('version')!r}, "
            f"this reader knows version {FORMAT_VERSION}"
        )
    scenario = _property(collected, path, "scenario")
    metrics = _property(collected, path, "metrics")
    runs: dict[str, RunSignals] = {}
    missing: list[str] = []
    for run in header.get("runs", []):
        signals = _run_signals(collected, run)
        if signals is None:
            missing.append(str(run["controller"]))
        else:
            runs[signals.controller] = signals
    if missing and complete:
        raise RecordingError(f"{path}: corrupt recording: no complete signals for {missing}")
    return RecordingContents(
        path=path,
        scenario=scenario,
        metrics=metrics,
        runs=runs,
        complete=complete and not missing,
        missing=tuple(missing),
    )


# --------------------------------------------------------------------------------------------
# Viewer


def open_viewer(path: Path) -> None:
    """Open the recording in the Rerun viewer that rerun-sdk ships (a separate process; returns
    at once). Needs a display; never called by the tests."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    subprocess.Popen([sys.executable, "-m", "rerun", str(path)])
