"""Write a scenario's runs to one .rrd file, column-wise and atomically.

The file format is described in docs/recording.md. Time series go out with one
``send_columns`` per signal (never one log per sample); the robot is drawn at the display rate
from the poses a RunResult keeps. The file is written to a temporary file beside the target and
renamed into place only once closed and fsynced.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray
from rerun.error_utils import catch_and_log_exceptions

from delta_sim._types import Array
from delta_sim.recording.blueprint import make_blueprint
from delta_sim.recording.geometry import _geom_archetypes, _xyzw
from delta_sim.recording.layout import (
    _DESIRED_COLOR,
    _PALETTE,
    APPLICATION_ID,
    FORMAT,
    FORMAT_VERSION,
    TIMELINE,
    _entity_parts,
    _scalar_entities,
    _series_style,
    run_entity,
)
from delta_sim.simulation import RunResult

__all__ = ["write_recording"]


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
