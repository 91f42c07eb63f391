"""Write a scenario's runs to one .rrd file, column-wise and atomically.

The file format is described in docs/recording.md. Time series go out with one
``send_columns`` per signal (never one log per sample); the robot is drawn at the display rate
from the poses a RunResult keeps. The file is staged beside the target, fsynced and verified
(its footer is there and it reads back) before it is renamed into place (delta_sim.runtime.atomic).
"""

from __future__ import annotations

import errno
import json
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
from delta_sim.recording.blueprint import ViewData, make_blueprint
from delta_sim.recording.geometry import _geom_archetypes, _quat_to_mat, _xyzw
from delta_sim.recording.layout import (
    APPLICATION_ID,
    FORMAT,
    FORMAT_VERSION,
    GROUPS,
    REFERENCE,
    SHARED_REFERENCE,
    TIMELINE,
    RunPlan,
    _entity_parts,
    chunks,
    group_values,
    plan_runs,
    preview_step,
)
from delta_sim.recording.reader import RecordingError, verify_complete
from delta_sim.recording.style import DESIRED_RGB, JOINT_RGB, LIMIT_RGB, RunStyle, run_styles
from delta_sim.runtime import atomic
from delta_sim.sim.result import RunResult

__all__ = ["stage_recording", "write_recording"]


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
        "q": (n, 3),
        "q_d": (n, 3),
        "qdot": (n, 3),
        "qdot_d": (n, 3),
        "qddot": (n, 3),
        "qddot_d": (n, 3),
        "tau": (n, 3),
        "tau_command": (n, 3),
        "gains": (n, 3, 3),
        "disturbance": (n, 9),
        "p": (n, 3),
        "p_d": (n, 3),
        "loop_closure": (n,),
    }
    if (result.q_meas is None) != (result.qdot_meas is None):
        raise ValueError(
            f"run {result.controller!r}: q_meas and qdot_meas come together (both None for "
            "ideal sensing)"
        )
    for name in ("q_meas", "qdot_meas", "tau_produced"):
        if getattr(result, name) is not None:
            shapes[name] = (n, 3)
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


def _default_style(label: str, group: str, rgb: tuple[int, int, int]) -> rr.SeriesLines:
    """The style an entity has outside the blueprint's views (e.g. dragged into a new view):
    joint colours in turn, each scalar named after the run."""
    names = GROUPS[group]
    colors = [JOINT_RGB[k % 3] for k in range(len(names))] if len(names) > 1 else [rgb]
    return rr.SeriesLines(names=[f"{label}: {n}" for n in names], colors=colors, widths=1.5)


def _send_series(
    rec: rr.RecordingStream,
    path: str,
    values: Array,
    time: list[rr.TimeColumn],
    style: rr.SeriesLines,
) -> None:
    rec.log(path, style, static=True, strict=True)
    rec.send_columns(
        path,
        indexes=time,
        columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)),
        strict=True,
    )


ACTUAL_RADIUS = 0.002
DESIRED_RADIUS = 0.001
"""Radii (m) of the 3D paths: the actual one in its run's colour, twice as thick as the light
grey desired one, so the desired path shows where they part and is hidden inside the actual
one where they agree."""


FLUSH_BYTES = 8 * 2**20
"""Values sent between two flushes of the sink (bytes): rerun-sdk 0.41 keeps every encoded
chunk in memory until a flush (a 600 s, 4-run scenario: about the size of the file, ~0.7 GB,
when nothing is flushed), so memory grows with a run until this budget and is flat after;
a flush after every send instead took 0.09 s of the 0.28 s that the 4 s disturbance.yaml
recording takes to write (80 flushes; at this budget it is one)."""


class _Flusher:
    """Flushes a recording stream once FLUSH_BYTES of values have been sent since the last
    flush, so memory stays bounded whatever the duration, without a flush per send."""

    def __init__(self, rec: rr.RecordingStream, every: int = FLUSH_BYTES) -> None:
        self.rec, self.every, self.pending = rec, every, 0

    def sent(self, nbytes: int) -> None:
        self.pending += nbytes
        if self.pending >= self.every:
            self.rec.flush()
            self.pending = 0


def _send_group(
    rec: rr.RecordingStream,
    path: str,
    result: RunResult,
    group: str,
    style: rr.SeriesLines,
    flusher: _Flusher,
) -> None:
    """The run's series group (layout.group_values) under path, one send_columns per chunk of
    rows, so the values of a long run are never all built at once (flushed by flusher)."""
    rec.log(path, style, static=True, strict=True)
    for rows in chunks(len(result.t)):
        values = group_values(result, group, rows)
        rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=_ns(result.t[rows]))],
            columns=rr.Scalars.columns(scalars=values),
            strict=True,
        )
        flusher.sent(values.nbytes + 8 * len(values))


def _log_reference(rec: rr.RecordingStream, source: RunResult, flusher: _Flusher) -> None:
    """The shared reference: reference/signals (t, q_d, qdot_d, qddot_d, p_d) and the path."""
    style = _default_style("reference", "reference", DESIRED_RGB)
    _send_group(rec, SHARED_REFERENCE, source, "reference", style, flusher)
    path = np.asarray(source.p_d, dtype=np.float32)
    rec.log(
        f"{REFERENCE}/path",
        rr.LineStrips3D([path], colors=DESIRED_RGB, radii=DESIRED_RADIUS),
        static=True,
        strict=True,
    )


def _log_limits(rec: rr.RecordingStream, t: Array, torque_limit: float | None) -> None:
    """The actuator limit +-L (N.m) as two horizontal lines (first and last instant only)."""
    if torque_limit is None or len(t) == 0:
        return
    ends = np.array([t[0], t[-1]])
    style = rr.SeriesLines(names=["+limit", "-limit"], colors=[LIMIT_RGB] * 2, widths=1.0)
    values = np.array([[torque_limit, -torque_limit]] * 2, dtype=np.float64)
    _send_series(rec, "limits/torque", values, [rr.TimeColumn(TIMELINE, duration=_ns(ends))], style)


def _log_run(
    rec: rr.RecordingStream,
    result: RunResult,
    plan: RunPlan,
    style: RunStyle,
    model: mujoco.MjModel,
    flusher: _Flusher,
) -> None:
    base = plan.entity
    n = len(result.t)
    rec.log(
        f"{base}/status",
        rr.TextDocument(_status_markdown(style, result, plan), media_type="text/markdown"),
        static=True,
        strict=True,
    )
    if n:
        for suffix in plan.series:
            _send_group(
                rec,
                f"{base}/{suffix}",
                result,
                suffix,
                _default_style(style.label, suffix, style.rgb),
                flusher,
            )
        if not plan.shared_reference:
            rec.log(
                f"{base}/path/desired",
                rr.LineStrips3D(
                    [result.p_d.astype(np.float32)], colors=DESIRED_RGB, radii=DESIRED_RADIUS
                ),
                static=True,
                strict=True,
            )
        rec.log(
            f"{base}/path/actual",
            rr.LineStrips3D([result.p.astype(np.float32)], colors=style.rgb, radii=ACTUAL_RADIUS),
            static=True,
            strict=True,
        )
        flusher.sent(2 * result.p.nbytes)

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
                    quaternion=rr.Quaternion(xyzw=_xyzw(result.body_quat[0, j])),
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
            flusher.sent(7 * 4 * len(result.pose_t))


def _status_markdown(style: RunStyle, result: RunResult, plan: RunPlan) -> str:
    """The run's status, message and the series stored as constants (what they hold)."""
    mark = "complete" if result.status == "complete" else "**DIVERGED**"
    lines = [f"### {style.label} (`{result.controller}`): {mark}"]
    if len(result.t):
        lines.append(f"{len(result.t)} samples, t = {result.t[0]:g} to {result.t[-1]:g} s")
    if result.message:
        lines.append(result.message)
    constant = [
        f"- {group}: "
        + ", ".join(f"{name} = {value:g}" for name, value in zip(GROUPS[group], row, strict=True))
        for group, row in plan.constant.items()
    ]
    stored = {
        "measured": "what the controller was told: q_meas, qdot_meas (sensing not ideal)",
        "tau_produced": "the torque the drives produced: tau_produced (drives not ideal)",
    }
    if plan.optional:
        lines.append("Also stored:\n\n" + "\n".join(f"- {stored[g]}" for g in plan.optional))
    if plan.tau_command_is_tau:
        constant.append("- tau_command = tau (never saturated)")
    if constant:
        lines.append(
            "Constant over the run (stored as values, not series):\n\n" + "\n".join(constant)
        )
    return "\n\n".join(lines)


def _summary_markdown(
    scenario_name: str,
    metrics: dict[str, Any],
    styles: dict[str, RunStyle],
    scenario: dict[str, Any],
) -> str:
    """A table of every run: status and IAE per joint (the paper's sum beside it when known)."""
    rows = metrics.get("runs", []) if isinstance(metrics, dict) else []
    paper = {
        str(c.get("name")): c["reference_iae_rad"]
        for c in scenario.get("controllers", []) or []
        if isinstance(c, dict) and c.get("reference_iae_rad")
    }
    lines = [f"## {scenario_name}", ""]
    if not rows:
        return "\n".join([*lines, "(no metrics stored)"])
    lines += [
        "| run | status | IAE 1 | IAE 2 | IAE 3 | IAE sum | paper sum | max abs e (rad) "
        "| peak tau (N.m) |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for row in rows:
        if not isinstance(row, dict):
            continue
        name = str(row.get("controller", ""))
        label = styles[name].label if name in styles else name
        iae = row.get("iae_rad") or [float("nan")] * 3
        status = str(row.get("status", ""))
        cells = [
            f"{label} (`{name}`)",
            status if status == "complete" else f"**{status}**",
            *(f"{x:.4f}" for x in iae),
            f"{sum(iae):.4f}",
            f"{sum(paper[name]):.4f}" if name in paper else "",
            f"{max(row.get('max_abs_error_rad') or [float('nan')]):.3g}",
            f"{max(row.get('peak_torque_nm') or [float('nan')]):.3g}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "IAE in rad s (Eq. 36; the paper labels it rad); paper: Table IV."]
    return "\n".join(lines)


def _torque_limit(scenario: dict[str, Any]) -> float | None:
    plant = scenario.get("plant") if isinstance(scenario, dict) else None
    limit = plant.get("torque_limit") if isinstance(plant, dict) else None
    return float(limit) if isinstance(limit, int | float) and limit > 0 else None


def _log_recording(
    rec: rr.RecordingStream,
    scenario_name: str,
    scenario_json: str,
    metrics_json: str,
    results: Sequence[RunResult],
    model: mujoco.MjModel,
) -> None:
    """Log a whole scenario into rec (any sink). Properties go first and are flushed, so a cut
    file still says what it is; then the shared reference, then run after run."""
    reference, plans = plan_runs(results)
    scenario = json.loads(scenario_json)
    styles = run_styles([r.controller for r in results], scenario)
    runs = [
        {
            "controller": r.controller,
            "entity": plan.part,
            "status": r.status,
            "message": r.message,
            "n": len(r.t),
            "n_pose": len(r.pose_t),
            **plan.header(),
        }
        for r, plan in zip(results, plans, strict=True)
    ]
    header = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "reference_n": 0 if reference is None else len(reference.t),
        "runs": runs,
    }
    # Strict: a misuse of the Rerun API raises instead of being logged as a warning, so a
    # failed write never produces a silently incomplete file.
    with catch_and_log_exceptions(context="delta_sim.recording", strict=True):
        rec.send_recording_name(scenario_name)
        rec.send_property("delta_sim", rr.AnyValues(json=_to_json(header, "run list")))
        rec.send_property("scenario", rr.AnyValues(json=scenario_json))
        rec.send_property("metrics", rr.AnyValues(json=metrics_json))
        rec.flush()
        summary = _summary_markdown(scenario_name, json.loads(metrics_json), styles, scenario)
        rec.log(
            "summary",
            rr.TextDocument(summary, media_type="text/markdown"),
            static=True,
            strict=True,
        )
        # Geoms of the world body itself (none in this model) are static world geometry.
        for child, archetype in _geom_archetypes(model, 0):
            rec.log(f"world/{child}", archetype, static=True, strict=True)
        longest = max(results, key=lambda r: len(r.t), default=None)
        flusher = _Flusher(rec)
        if reference is not None:
            _log_reference(rec, reference, flusher)
        if longest is not None:
            _log_limits(rec, longest.t, _torque_limit(scenario))
        for result, plan in zip(results, plans, strict=True):
            _log_run(rec, result, plan, styles[result.controller], model, flusher)
        rec.flush()


def _view_data(
    results: Sequence[RunResult],
    reference: RunResult | None,
    plans: Sequence[RunPlan],
    torque_limit: float | None,
    model: mujoco.MjModel | None = None,
) -> ViewData:
    """What the blueprint places legends and frames the 3D views with (previews of the logged
    series: the rows the legend placement samples, layout.preview_step; the points swept, with
    the model's geoms when given)."""
    series: dict[str, tuple[Array, Array]] = {}
    for r, plan in zip(results, plans, strict=True):
        for suffix, values in plan.series.items():
            series[f"{plan.entity}/{suffix}"] = (r.t[:: preview_step(len(r.t))], values)
    if reference is not None:
        preview = slice(None, None, preview_step(len(reference.t)))
        series[SHARED_REFERENCE] = (
            reference.t[preview],
            group_values(reference, "reference", preview),
        )
    longest = max(results, key=lambda r: len(r.t), default=None)
    if longest is not None and len(longest.t) and torque_limit is not None:
        ends = np.array([longest.t[0], longest.t[-1]])
        series["limits/torque"] = (ends, np.array([[torque_limit, -torque_limit]] * 2))
    return ViewData(plans=plans, series=series, points=_swept_points(results, model))


SWEPT_POINTS = 20_000
"""Points of the sample the 3D views are framed on (about 0.5 MB whatever the duration)."""


def _geom_points(result: RunResult, model: mujoco.MjModel, step: int) -> list[Array]:
    """Every step-th pose of the run's geoms: the eight corners of each geom's box in its own
    frame (MuJoCo's geom_aabb), in the world (m); so the base plate's and the platform's rims
    are framed too, not only the bodies' origins."""
    out = []
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    rotation = _quat_to_mat(result.body_quat[::step])  # (m, nb, 3, 3)
    position = np.asarray(result.body_pos[::step], dtype=float)  # (m, nb, 3)
    for j, name in enumerate(result.body_names):
        body = model.body(name).id
        first, count = model.body_geomadr[body], model.body_geomnum[body]
        for g in range(first, first + count):
            box = model.geom_aabb[g]
            local = (
                model.geom_pos[g] + (box[:3] + signs * box[3:]) @ _quat_to_mat(model.geom_quat[g]).T
            )  # (8, 3) in the body frame
            out.append((position[:, j, None, :] + local @ rotation[:, j].transpose(0, 2, 1))
                       .reshape(-1, 3))  # fmt: skip
    return out


def _swept_points(
    results: Sequence[RunResult], model: mujoco.MjModel | None = None
) -> Array | None:
    """A sample of what the robot and the paths sweep (m, (k, 3)): the geoms at the display rate
    (given the model; else the bodies' origins), p and p_d, finite ones only, each strided
    down so the sample stays near SWEPT_POINTS (no copy of a long run's points); None when
    there is none."""
    arrays: list[Array] = []
    total = sum(
        2 * len(r.t) + len(r.pose_t) * (8 * model.ngeom if model is not None else len(r.body_names))
        for r in results
    )
    step = max(1, total // SWEPT_POINTS)
    for r in results:
        if len(r.pose_t):
            if model is not None:
                arrays += _geom_points(r, model, step)
            else:
                arrays.append(np.asarray(r.body_pos[::step], dtype=float).reshape(-1, 3))
        arrays += [np.asarray(a[::step], dtype=float).reshape(-1, 3) for a in (r.p, r.p_d)]
    arrays = [a for a in arrays if len(a)]
    if not arrays:
        return None
    sample = np.concatenate(arrays)
    sample = sample[np.all(np.isfinite(sample), axis=1)]
    return sample if len(sample) else None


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
    metrics must be JSON-compatible (see docs/recording.md). The file is staged beside path,
    verified and renamed into place (delta_sim.runtime.atomic), so a failure never leaves a partial
    file under path and an earlier file there survives it byte for byte. Raises
    delta_sim.runtime.atomic.OutputError (naming the file and the cause) when it cannot be written.
    """
    atomic.commit([stage_recording(path, scenario_name, scenario, metrics, results, model)])
    return Path(path)


def stage_recording(
    path: Path,
    scenario_name: str,
    scenario: dict[str, Any],
    metrics: dict[str, Any],
    results: Sequence[RunResult],
    model: mujoco.MjModel,
) -> atomic.StagedFile:
    """Write the recording to a verified temporary file beside path, not yet renamed into place:
    commit it with delta_sim.runtime.atomic.commit (together with other files of the same result).
    Bad input raises ValueError or TypeError before anything is written."""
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
    reference, plans = plan_runs(results)
    data = _view_data(results, reference, plans, _torque_limit(scenario), model)
    status = {r.controller: (r.status, float(r.t[-1]) if len(r.t) else None) for r in results}
    blueprint = make_blueprint(names, scenario=scenario, data=data, status=status)

    path.parent.mkdir(parents=True, exist_ok=True)

    def produce(target: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        try:
            # The default blueprint goes first, before the recording's own messages: Rerun's
            # web viewer uses one only when it arrives before the data (the native viewer takes
            # it anywhere). A file cut short then still holds the blueprint, its properties and
            # its whole runs; the views of the runs it lost are empty.
            rec.save(target, default_blueprint=blueprint)
            _log_recording(rec, scenario_name, scenario_json, metrics_json, results, model)
        finally:
            rec.disconnect()  # closes the file sink: writes the footer

    return atomic.stage_stream(path, produce, _verify)


def _verify(tmp: Path) -> None:
    """The staged file is a complete .rrd (footer present, every message whole, reads back)."""
    try:
        verify_complete(tmp)
    except RecordingError as exc:
        raise OSError(errno.EIO, f"the written file is incomplete or unreadable ({exc})") from None
