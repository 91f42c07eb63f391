"""Where each signal lives in a recording: entity paths, what is stored once, what not at all.

The layout itself (every entity path and what it holds) is described in docs/recording.md; this
module is its single definition, used by the writer, the reader and the blueprint.

Format version 2 stores each vector signal as one entity with one scalar per joint (or axis),
the reference (t, q_d, qdot_d, qddot_d, p_d) once under ``reference/`` when every run follows
it, and a series that is constant over the run (the gains of a PD or PID, an all-zero
disturbance) not as a series but as its value in the ``delta_sim`` property; ``tau_command`` is
stored only where saturation made it differ from ``tau``; what the controller was told
(``measured``) and the torque the drives produced (``tau_produced``) only for the runs that have
them (OPTIONAL_GROUPS). Version 1 files (one entity per scalar, everything per run) are still
read.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from delta_sim._types import Array
from delta_sim.sim.result import RunResult

__all__ = [
    "APPLICATION_ID",
    "FORMAT",
    "FORMAT_VERSION",
    "GROUPS",
    "OPTIONAL_GROUPS",
    "REFERENCE",
    "TIMELINE",
    "RunPlan",
    "optional_groups",
    "plan_runs",
    "run_entity",
]

APPLICATION_ID = "delta_sim"
FORMAT = "delta_sim.recording"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
TIMELINE = "time"
REFERENCE = "reference"
"""Entity prefix of the shared reference: ``reference/signals`` and ``reference/path``."""
SHARED_REFERENCE = f"{REFERENCE}/signals"

# Version 2: each entity holds several scalars per row (one Rerun series each). Sharing one
# time column and row ids between them is what makes the file small (about 28 bytes of overhead
# per row and entity, 8 per scalar).
_J = (1, 2, 3)
GROUPS: dict[str, tuple[str, ...]] = {
    "reference": (
        "t", *(f"q_d {j}" for j in _J), *(f"qdot_d {j}" for j in _J),
        *(f"qddot_d {j}" for j in _J), *(f"p_d {a}" for a in ("x", "y", "z")),
    ),
    "joints": tuple(f"{s} {j}" for s in ("q", "e", "qdot", "qddot", "tau") for j in _J),
    "tau_command": tuple(f"tau_command {j}" for j in _J),
    "gains": tuple(f"{g} {j}" for g in ("kp", "ki", "kd") for j in _J),
    "disturbance/joint_torque": tuple(f"joint_torque {j}" for j in _J),
    "disturbance/platform_force": tuple(f"platform_force {a}" for a in ("x", "y", "z")),
    "disturbance/platform_torque": tuple(f"platform_torque {a}" for a in ("x", "y", "z")),
    "cartesian": ("p x", "p y", "p z", "error_norm_mm", "loop_closure", "loop_closure_um"),
    "measured": tuple(f"{s} {j}" for s in ("q_meas", "qdot_meas", "q_meas_error") for j in _J),
    "tau_produced": tuple(f"tau_produced {j}" for j in _J),
}  # fmt: skip
"""Entity suffix -> the names of its scalars, in order. Units: t s; q, e rad; qdot rad/s; qddot
rad/s^2; tau, tau_command, joint_torque, platform_torque N.m; platform_force N; p, p_d m;
error_norm_mm |p_d - p| in mm and loop_closure_um the loop closure in um (display copies);
loop_closure m; gains in the controller's units (1/s^2, 1/s^3, 1/s); q_meas rad, qdot_meas
rad/s (what the controller was told), q_meas_error = q_meas - q rad (a display copy: the
encoder's and the delay's error is far below what a plot of q shows); tau_produced N.m (the
torque the drives produced at the joints)."""
OPTIONAL_GROUPS = ("measured", "tau_produced")
"""Groups stored only for a run whose RunResult has them (q_meas and qdot_meas: sensing that is
not ideal; tau_produced: drives that are not), named in the run's ``optional`` header entry.
A run of ideal sensing and drives stores neither and its header has no such entry, so its
recording holds exactly the entities and header it held before they existed."""
CONSTANT_CANDIDATES = (
    "gains", "disturbance/joint_torque", "disturbance/platform_force",
    "disturbance/platform_torque",
)  # fmt: skip
"""Groups stored as a value in the header instead of a series when every row is the same."""


def column(group: str, name: str) -> int:
    """Index of the scalar name in the entity group (e.g. column("joints", "e 2") == 4)."""
    return GROUPS[group].index(name)


# Version 1 (read only).
V1_JOINT_SIGNALS = (
    "q", "q_d", "e", "qdot", "qdot_d", "qddot", "qddot_d", "tau", "tau_command", "kp", "ki", "kd",
)  # fmt: skip
AXES = ("x", "y", "z")
V1_DISTURBANCE_PARTS = (
    *(f"joint_torque_{i}" for i in (1, 2, 3)),
    *(f"platform_force_{a}" for a in AXES),
    *(f"platform_torque_{a}" for a in AXES),
)
V1_VECTOR_FIELDS = ("q", "q_d", "qdot", "qdot_d", "qddot", "qddot_d", "tau", "tau_command")
GAIN_NAMES = ("kp", "ki", "kd")


def _entity_parts(controllers: Sequence[str]) -> dict[str, str]:
    """Unique entity-safe path parts for the controller names, in order: "<k>_<name>" with k
    the run's position (1-based, zero-padded), so that the viewer, which orders legends and
    draws lines by entity path, keeps the scenario's order."""
    parts: dict[str, str] = {}
    width = len(str(len(controllers)))
    for k, name in enumerate(controllers, start=1):
        if name in parts:
            raise ValueError(f"two runs are named {name!r}; controller names must be unique")
        base = re.sub(r"[^A-Za-z0-9_-]", "_", name) or "run"
        parts[name] = f"{k:0{width}d}_{base}"
    return parts


def run_entity(part: str) -> str:
    """The entity path of a run, from its entity part (see docs/recording.md)."""
    return f"runs/{part}"


def group_values(result: RunResult, group: str, rows: slice = slice(None)) -> Array:
    """The (n, k) float64 array stored under the entity group (see GROUPS), for the given rows
    (the writer builds it a chunk of rows at a time, so memory stays flat in the duration)."""
    r = result
    if group == "reference":
        return np.column_stack(
            [r.t[rows], r.q_d[rows], r.qdot_d[rows], r.qddot_d[rows], r.p_d[rows]]
        )
    if group == "joints":
        q = r.q[rows]
        return np.column_stack([q, r.q_d[rows] - q, r.qdot[rows], r.qddot[rows], r.tau[rows]])
    if group == "tau_command":
        return np.asarray(r.tau_command[rows], dtype=np.float64)
    if group == "gains":
        gains = r.gains[rows]
        return np.column_stack([gains[:, :, k] for k in range(3)])
    if group.startswith("disturbance/"):
        k = CONSTANT_CANDIDATES.index(group) - 1
        return np.asarray(r.disturbance[rows, 3 * k : 3 * k + 3], dtype=np.float64)
    if group == "cartesian":
        p, closure = r.p[rows], r.loop_closure[rows]
        error = np.linalg.norm(r.p_d[rows] - p, axis=1)
        return np.column_stack([p, 1e3 * error, closure, 1e6 * closure])
    if group == "measured":
        if r.q_meas is None or r.qdot_meas is None:
            raise KeyError(f"{group}: run {r.controller!r} has ideal sensing (no q_meas)")
        q_meas = r.q_meas[rows]
        return np.column_stack([q_meas, r.qdot_meas[rows], q_meas - r.q[rows]])
    if group == "tau_produced":
        if r.tau_produced is None:
            raise KeyError(f"{group}: run {r.controller!r} has ideal drives (no tau_produced)")
        return np.asarray(r.tau_produced[rows], dtype=np.float64)
    raise KeyError(group)


def optional_groups(result: RunResult) -> tuple[str, ...]:
    """The OPTIONAL_GROUPS the run has (in that order): ``measured`` when it has q_meas and
    qdot_meas, ``tau_produced`` when it has tau_produced."""
    present = {
        "measured": result.q_meas is not None and result.qdot_meas is not None,
        "tau_produced": result.tau_produced is not None,
    }
    return tuple(g for g in OPTIONAL_GROUPS if present[g])


CHUNK_ROWS = 16_384
"""Rows per chunk in which the writer builds and sends a series (and the layout compares)."""


def chunks(n: int) -> list[slice]:
    """Consecutive row slices of at most CHUNK_ROWS covering 0..n."""
    return [slice(k, min(k + CHUNK_ROWS, n)) for k in range(0, n, CHUNK_ROWS)]


def preview_step(n: int) -> int:
    """Every how many rows a series preview keeps (about 400 to 800 rows: what the blueprint's
    legend placement samples, so the preview gives it exactly the same points)."""
    return max(1, n // 400)


def _constant_row(result: RunResult, group: str) -> list[float] | None:
    """The row every sample of the group repeats, bit for bit (so -0.0 and NaN are never
    merged), or None; checked a chunk at a time."""
    n = len(result.t)
    if n == 0:
        return None
    first = np.ascontiguousarray(group_values(result, group, slice(0, 1)), dtype=np.float64)
    for rows in chunks(n):
        values = np.ascontiguousarray(group_values(result, group, rows), dtype=np.float64)
        if not np.all(values.view(np.uint64) == first.view(np.uint64)):
            return None
    return [float(v) for v in first[0]]


@dataclass
class RunPlan:
    """What is written for one run, and where (version 2).

    series: the entity groups logged under ``runs/<part>/<group>`` (the group ``reference``
    too when the run has its own reference), each with a preview of its (n, k) float64 values:
    every preview_step(n)-th row, for the blueprint (the writer builds the full values a chunk
    at a time with group_values); constant: group -> the row
    every sample repeats (not logged); shared_reference: the run's t and reference are the
    first n rows of ``reference/signals``; tau_command_is_tau: tau_command is not logged because
    it equals tau; optional: the OPTIONAL_GROUPS the run has (logged as series when n > 0).
    """

    controller: str
    part: str
    n: int
    shared_reference: bool
    series: dict[str, Array] = field(default_factory=dict)
    constant: dict[str, list[float]] = field(default_factory=dict)
    tau_command_is_tau: bool = False
    optional: tuple[str, ...] = ()

    @property
    def entity(self) -> str:
        return run_entity(self.part)

    def reference_path(self) -> str:
        """The entity of this run's reference signals."""
        return SHARED_REFERENCE if self.shared_reference else f"{self.entity}/reference"

    def header(self) -> dict[str, object]:
        """The run's part of the ``delta_sim`` property beyond name, status and sizes."""
        header: dict[str, object] = {
            "reference": "shared" if self.shared_reference else "own",
            "constant": self.constant,
            "tau_command": "tau" if self.tau_command_is_tau else "own",
        }
        if self.optional:  # absent for ideal sensing and drives: their header is unchanged
            header["optional"] = list(self.optional)
        return header


def _bits(values: Array) -> NDArray[np.uint64]:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def _same_bits(a: Array, b: Array) -> bool:
    return bool(np.array_equal(_bits(a), _bits(b)))


def _shared_reference(results: Sequence[RunResult]) -> RunResult | None:
    """The longest run when every run's reference is a bit-exact prefix of its reference (the
    same trajectory sampled at the same instants); None otherwise. Compared a chunk at a time."""
    nonempty = [r for r in results if len(r.t)]
    if not nonempty:
        return None
    source = max(nonempty, key=lambda r: len(r.t))
    for r in nonempty:
        for rows in chunks(len(r.t)):
            if not _same_bits(
                group_values(r, "reference", rows), group_values(source, "reference", rows)
            ):
                return None
    return source


def plan_runs(results: Sequence[RunResult]) -> tuple[RunResult | None, list[RunPlan]]:
    """(the run whose reference is shared, or None; one RunPlan per run in order). The shared
    reference is the first n rows of that run's group ``reference``."""
    parts = _entity_parts([r.controller for r in results])
    shared = _shared_reference(results)
    plans = []
    for r in results:
        n = len(r.t)
        plan = RunPlan(r.controller, parts[r.controller], n, shared is not None and n > 0)
        plan.optional = optional_groups(r)
        if n:
            preview = slice(None, None, preview_step(n))
            if not plan.shared_reference:
                plan.series["reference"] = group_values(r, "reference", preview)
            plan.series["joints"] = group_values(r, "joints", preview)
            if all(_same_bits(r.tau[rows], r.tau_command[rows]) for rows in chunks(n)):
                plan.tau_command_is_tau = True
            else:
                plan.series["tau_command"] = group_values(r, "tau_command", preview)
            for group in CONSTANT_CANDIDATES:
                row = _constant_row(r, group)
                if row is None:
                    plan.series[group] = group_values(r, group, preview)
                else:
                    plan.constant[group] = row
            plan.series["cartesian"] = group_values(r, "cartesian", preview)
            for group in plan.optional:
                plan.series[group] = group_values(r, group, preview)
        plans.append(plan)
    return shared, plans
