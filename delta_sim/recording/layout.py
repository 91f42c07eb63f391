"""Where each signal lives in a recording: entity paths, series names and styles, constants.

The layout itself (every entity path and what it holds) is described in docs/recording.md; this
module is its single definition, used by the writer, the reader and the blueprint.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence

import numpy as np
import rerun as rr

from delta_sim._types import Array
from delta_sim.simulation import RunResult

__all__ = ["APPLICATION_ID", "FORMAT", "FORMAT_VERSION", "TIMELINE", "run_entity"]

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
# Per-run colours (tab10), RGB.
_PALETTE = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)  # fmt: skip
_DESIRED_COLOR = (40, 40, 40)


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
