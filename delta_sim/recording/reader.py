"""Read a recording back headless (no viewer, no server): scenario, metrics, every run's signals.

The indexed store of rerun.chunk.RrdReader needs the file's footer. Two kinds of file lack it,
and both are read rather than refused (``RecordingContents.complete`` is then False and
``missing`` names the runs that could not be recovered):

- a file whose writer was killed before closing it (no footer, but every message whole): read
  message by message with ``RrdReader.stream()``;
- a file cut short (a full disk, a copy interrupted): its prefix of whole messages is salvaged
  into a temporary copy, using the .rrd framing rerun-sdk 0.41 writes (a 12-byte stream header
  starting with b"RRF2", then (u64 kind, u64 length, payload) messages, little-endian; kind 0
  ends the stream; checked on its files, not a documented API), and that copy is streamed.

The properties are written and flushed before any signal, so a salvaged file still says what it
is; a run is returned only when every one of its signals is there in full.
"""

from __future__ import annotations

import json
import stat
import struct
import tempfile
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import NDArray
from rerun.error_utils import RerunWarning

from delta_sim._types import Array
from delta_sim.recording.layout import (
    AXES,
    FORMAT,
    FORMAT_VERSION,
    GAIN_NAMES,
    GROUPS,
    OPTIONAL_GROUPS,
    READABLE_VERSIONS,
    REFERENCE,
    SHARED_REFERENCE,
    TIMELINE,
    V1_DISTURBANCE_PARTS,
    V1_VECTOR_FIELDS,
    run_entity,
)
from delta_sim.sim.signals import Signals

__all__ = [
    "RecordingContents",
    "RecordingError",
    "RunSignals",
    "check_recording_path",
    "read_recording",
    "verify_complete",
]

# .rrd framing as written by rerun-sdk 0.41 (checked on its files, not a documented API): a
# 12-byte stream header starting with b"RRF2", then messages of (u64 kind, u64 length,
# payload), little-endian; kind 0 ends the stream. Only used to salvage a cut file.
_RRD_MAGIC = b"RRF2"
_RRD_HEADER = 12
_RRD_FRAME = struct.Struct("<QQ")
# A closed file ends with the manifest (the payload of the kind-0 message) and a 32-byte
# trailer: (u64 manifest offset, u64 manifest length, u32 checksum, b"RRF2FOOT", u32 version).
_RRD_TRAILER = struct.Struct("<QQI8sI")
_RRD_FOOTER_MAGIC = b"RRF2FOOT"
DECODE_MAX = 128 * 2**20
"""Bytes up to which verify_complete also decodes every chunk of a written file."""


class RecordingError(ValueError):
    """A file that is missing, not an .rrd, not a delta_sim recording, or unreadable."""


@dataclass
class RunSignals(Signals):
    """One run read back from a recording: its Signals as float64 arrays, and its status.

    q_meas, qdot_meas (n, 3): what the controller was told (encoder-quantized, delayed,
    estimated velocity; rad, rad/s; at the instants t), and tau_produced (n, 3): the torque the
    drives produced at the joints (N.m); each bit-equal to the RunResult's, None where the run's
    sensing (or drives) were ideal, and in files written before they were recorded.
    """

    status: Literal["complete", "diverged"] = "complete"
    message: str = ""
    q_meas: Array | None = None
    qdot_meas: Array | None = None
    tau_produced: Array | None = None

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
    had to be read without its footer (a writer that never closed, or a cut file) or when some
    of its runs are not whole (a cut file, or a closed one that lost series, e.g. to
    `rerun rrd filter`); missing names the runs that could not be recovered from it.
    """

    path: Path
    scenario: dict[str, Any]
    metrics: dict[str, Any]
    runs: dict[str, RunSignals]
    complete: bool = True
    missing: tuple[str, ...] = field(default_factory=tuple)
    # For each run in missing: (samples found in the file, samples the run had), taken from its
    # least complete signal; a run is returned only when every signal is there in full.
    found: dict[str, tuple[int, int]] = field(default_factory=dict)

    def damage(self) -> str:
        """One line saying which runs were recovered and how much of the others is there."""
        kept = ", ".join(f"{name} ({s.n} samples)" for name, s in self.runs.items()) or "none"
        lost = ", ".join(
            f"{name} ({got} of {total} samples, {100 * got / max(total, 1):.0f} %)"
            for name, (got, total) in self.found.items()
        )
        return f"recovered runs: {kept}; not recoverable: {lost or 'none'}"


@dataclass
class _Collected:
    properties: dict[str, str] = field(default_factory=dict)
    # entity path (without the leading "/") -> list of (time ns (rows,), values (rows, k)) pieces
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
        elif (
            "Scalars:scalars" in names
            and TIMELINE in names
            and entity.startswith(("runs/", f"{REFERENCE}/"))
        ):
            column = _list_values(batch.column("Scalars:scalars"))
            offsets = np.asarray(column.offsets)
            widths = np.diff(offsets)
            if len(widths) == 0:
                continue
            if np.any(widths != widths[0]) or widths[0] < 1:
                raise RecordingError(f"{entity}: expected the same number of scalars per row")
            values = np.asarray(column.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
            values = values.reshape(len(widths), int(widths[0]))
            time = _list_values(batch.column(TIMELINE)).cast(pa.int64())
            ns = np.asarray(time.to_numpy(zero_copy_only=False), dtype=np.int64)
            out.scalars.setdefault(entity, []).append((ns, values))


def _footer_problem(path: Path) -> str | None:
    """Why the file is not a complete, closed .rrd (by its framing alone), or None.

    Checks the trailer, that the manifest it points to ends the file, and that the messages
    from the stream header on are whole and lead exactly to the end-of-stream message that
    holds the manifest. Reads only the 16-byte message headers.
    """
    size = path.stat().st_size
    with open(path, "rb") as fh:
        if fh.read(len(_RRD_MAGIC)) != _RRD_MAGIC:
            return "not an .rrd file"
        if size < _RRD_HEADER + _RRD_FRAME.size + _RRD_TRAILER.size:
            return f"cut short: {size} bytes, no footer"
        fh.seek(size - _RRD_TRAILER.size)
        offset, length, _, magic, _ = _RRD_TRAILER.unpack(fh.read(_RRD_TRAILER.size))
        if magic != _RRD_FOOTER_MAGIC:
            return "no footer (cut short, or its writer never closed it)"
        if offset + length + _RRD_TRAILER.size != size:
            return "the footer does not match the file size"
        pos = _RRD_HEADER
        while True:
            fh.seek(pos)
            head = fh.read(_RRD_FRAME.size)
            if len(head) < _RRD_FRAME.size:
                return f"a message header is cut at byte {pos}"
            kind, frame_length = _RRD_FRAME.unpack(head)
            if kind == 0:
                break
            pos += _RRD_FRAME.size + frame_length
            if pos > offset:
                return f"a message runs past the manifest (byte {pos} > {offset})"
        if pos + _RRD_FRAME.size != offset or frame_length != length:
            return "the end-of-stream message does not hold the manifest the footer names"
    return None


def verify_complete(path: Path) -> None:
    """Raise RecordingError unless path is a complete, closed .rrd that rerun reads back.

    The framing check (``_footer_problem``: every message whole, up to the end-of-stream
    message holding the manifest the footer names) and rerun-sdk's own reader:
    ``RrdReader(path)`` parses the manifest with its "no footer" warning treated as an error,
    and at least one recording is listed. A file of at most DECODE_MAX bytes is also decoded
    chunk by chunk; rerun-sdk 0.41 holds about the whole file in memory to decode it, so a
    larger one (a long run) is checked by its framing and manifest only, keeping the memory of
    a write flat in the run's length.
    """
    path = Path(path)
    check_recording_path(path)
    problem = _footer_problem(path)
    if problem is not None:
        raise RecordingError(f"{path}: {problem}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RerunWarning)
            reader = rr.chunk.RrdReader(path)
            if not reader.recordings():
                raise RecordingError(f"{path}: the .rrd file holds no recording")
            if path.stat().st_size <= DECODE_MAX:
                for chunk in reader.stream():
                    chunk.to_record_batch()
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(f"{path}: rerun cannot read it back: {exc}") from None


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
        layout_only = False
        with tempfile.TemporaryDirectory() as tmp:
            trimmed = Path(tmp) / "salvaged.rrd"
            if _salvage(path.read_bytes(), trimmed):
                try:
                    _read_stream(trimmed, out)
                except RecordingError:
                    raise
                except Exception as exc:  # a damaged message: what came before it is kept
                    errors.append(f"{type(exc).__name__}: {exc}")
                    layout_only = _layout_only(trimmed)
        if not out.properties and not out.scalars:
            if layout_only:
                raise RecordingError(
                    f"{path}: cut short within the viewer's layout (the blueprint, which comes "
                    "first), before any of its data: nothing recoverable"
                )
            raise RecordingError(f"{path}: unreadable .rrd file ({errors[-1]})")
        return out, False


def _layout_only(path: Path) -> bool:
    """Whether the whole messages of path hold a blueprint and no recording at all."""
    try:
        reader = rr.chunk.RrdReader(path)
        return bool(reader.blueprints()) and not reader.recordings()
    except Exception:
        return False


def _read_store(path: Path, out: _Collected) -> None:
    reader = rr.chunk.RrdReader(path)
    if not reader.recordings():
        raise RecordingError(f"{path}: the .rrd file holds no recording")
    _collect(reader.store().stream(), out)


def _read_stream(path: Path, out: _Collected) -> None:
    _collect(rr.chunk.RrdReader(path).stream(), out)


def _signal(collected: _Collected, entity: str, n: int, prefix: bool = False) -> Array | None:
    """The (n, k) values of entity in time order; None if missing or of another length
    (prefix: the first n rows of a longer series, for the shared reference)."""
    pieces = collected.scalars.get(entity)
    if n == 0:
        return np.zeros((0, 1))
    if not pieces:
        return None
    ns = np.concatenate([p[0] for p in pieces])
    values = np.concatenate([p[1] for p in pieces])
    order = np.argsort(ns, kind="stable")
    values = values[order]
    if prefix and len(values) >= n:
        return values[:n]
    return values if len(values) == n else None


def _samples_found(collected: _Collected, run: dict[str, Any]) -> int:
    """Samples of the run's least complete signal present in collected (0 if one is absent).

    Version 2 (a header with ``constant``): every series group the run stores (layout.GROUPS
    less its constants and a tau_command equal to tau; the shared reference's first n rows).
    Version 1: the run's scalar entities present in the file.
    """
    n = int(run["n"])

    def rows(entity: str) -> int:
        return sum(len(piece[1]) for piece in collected.scalars.get(entity, []))

    base = run_entity(str(run["entity"]))
    if "constant" in run:
        constant = run.get("constant") or {}
        absent = set(OPTIONAL_GROUPS) - set(run.get("optional") or ())
        counts = []
        for group in GROUPS:
            if group in constant or (group == "tau_command" and run.get("tau_command") == "tau"):
                continue
            if group in absent:
                continue
            if group == "reference" and run.get("reference") == "shared":
                counts.append(min(rows(SHARED_REFERENCE), n))
            else:
                counts.append(rows(f"{base}/{group}"))
        return min(counts, default=0)
    prefix = base + "/"
    counts = [rows(entity) for entity in collected.scalars if entity.startswith(prefix)]
    return min(counts, default=0)


def _run_signals_v1(collected: _Collected, run: dict[str, Any]) -> RunSignals | None:
    """A version 1 run (one entity per scalar, everything per run), or None if incomplete."""
    base = run_entity(str(run["entity"]))
    n = int(run["n"])

    def get(suffix: str) -> Array | None:
        values = _signal(collected, f"{base}/{suffix}", n)
        return None if values is None else values[:, 0]

    t = get("t")
    if t is None:
        return None
    arrays: dict[str, Array] = {}
    for name in V1_VECTOR_FIELDS:
        cols = [get(f"joint_{i}/{name}") for i in (1, 2, 3)]
        if any(c is None for c in cols):
            return None
        arrays[name] = np.stack(cols, axis=1).reshape(n, 3)  # type: ignore[arg-type]
    gains = np.zeros((n, 3, 3))
    for i in range(3):
        for k, gain in enumerate(GAIN_NAMES):
            col = get(f"joint_{i + 1}/{gain}")
            if col is None:
                return None
            gains[:, i, k] = col
    disturbance = np.zeros((n, 9))
    for k, part in enumerate(V1_DISTURBANCE_PARTS):
        col = get(f"disturbance/{part}")
        if col is None:
            return None
        disturbance[:, k] = col
    p, p_d = np.zeros((n, 3)), np.zeros((n, 3))
    for k, axis in enumerate(AXES):
        cp, cd = get(f"cartesian/{axis}/p"), get(f"cartesian/{axis}/p_d")
        if cp is None or cd is None:
            return None
        p[:, k], p_d[:, k] = cp, cd
    loop = get("loop_closure")
    if loop is None:
        return None
    return _signals(run, t, gains, disturbance, p, p_d, loop, arrays)


def _signals(
    run: dict[str, Any],
    t: Array,
    gains: Array,
    disturbance: Array,
    p: Array,
    p_d: Array,
    loop: Array,
    arrays: dict[str, Array],
) -> RunSignals:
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


def _run_signals_v2(collected: _Collected, run: dict[str, Any]) -> RunSignals | None:
    """A version 2 run (see layout.GROUPS): its own groups, the shared reference's first n
    rows, constants from the header. None if any group is missing or incomplete."""
    base = run_entity(str(run["entity"]))
    n = int(run["n"])
    shared = run.get("reference") == "shared"
    constant = run.get("constant") or {}
    # The optional groups the run stores (absent: none); a name this reader does not know
    # (a later writer's) is skipped, the run's other signals are still read.
    optional = run.get("optional") or []
    if not isinstance(optional, list):
        raise RecordingError(f"run {run.get('controller')!r}: optional is not a list: {optional!r}")

    def get(group: str) -> Array | None:
        k = len(GROUPS[group])
        if group in constant:
            row = np.asarray(constant[group], dtype=np.float64)
            return np.tile(row, (n, 1)) if row.shape == (k,) else None
        if n == 0:
            return np.zeros((0, k))
        if group == "reference" and shared:
            values = _signal(collected, SHARED_REFERENCE, n, prefix=True)
        else:
            values = _signal(collected, f"{base}/{group}", n)
        return values if values is not None and values.shape == (n, k) else None

    got: dict[str, Array] = {}
    for group in GROUPS:
        if group == "tau_command" and run.get("tau_command") == "tau":
            continue
        if group in OPTIONAL_GROUPS and group not in optional:
            continue
        values = get(group)
        if values is None:
            return None
        got[group] = values
    ref, joints, cart = got["reference"], got["joints"], got["cartesian"]
    arrays = {
        "q_d": ref[:, 1:4], "qdot_d": ref[:, 4:7], "qddot_d": ref[:, 7:10],
        "q": joints[:, 0:3], "qdot": joints[:, 6:9], "qddot": joints[:, 9:12],
        "tau": joints[:, 12:15],
    }  # fmt: skip
    arrays["tau_command"] = got.get("tau_command", arrays["tau"])
    if "measured" in got:
        arrays["q_meas"], arrays["qdot_meas"] = got["measured"][:, 0:3], got["measured"][:, 3:6]
    if "tau_produced" in got:
        arrays["tau_produced"] = got["tau_produced"]
    arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    gains = np.ascontiguousarray(got["gains"].reshape(n, 3, 3).transpose(0, 2, 1))
    disturbance = np.concatenate([got[g] for g in GROUPS if g.startswith("disturbance/")], axis=1)
    return _signals(run, ref[:, 0].copy(), gains, disturbance, np.ascontiguousarray(cart[:, 0:3]),
                    np.ascontiguousarray(ref[:, 10:13]), cart[:, 4].copy(), arrays)  # fmt: skip


def _property(collected: _Collected, path: Path, name: str) -> Any:
    text = collected.properties.get(name)
    if text is None:
        raise RecordingError(f"{path}: no {name!r} property: not a delta_sim recording or cut")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{path}: the {name!r} property is not valid JSON") from exc


def check_recording_path(path: Path) -> None:
    """RecordingError unless path is a regular file (never opens a pipe, which could block)."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such recording file") from None
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise RecordingError(f"{path}: is a directory, not a recording file")
    if not stat.S_ISREG(mode):
        kind = "a named pipe" if stat.S_ISFIFO(mode) else "not a regular file"
        raise RecordingError(f"{path}: is {kind}, not a recording file (refused)")


def read_recording(path: Path) -> RecordingContents:
    """Read a recording written by write_recording: scenario, metrics and every run's signals.

    Headless (no viewer, no server). Signals come back bit-equal to the RunResult's (t
    included: it is stored as a float64 series beside the nanosecond timeline). A file
    without a footer (its writer never closed) or cut short is read message by message: the
    runs it holds entirely are returned and the others listed in ``missing`` (as are the runs
    of a closed file that lost some of their series, e.g. to ``rerun rrd filter``). Raises
    RecordingError, naming the file, for a missing, foreign, corrupt or unreadable file.

    Examples
    --------
    >>> import tempfile, numpy as np, delta_sim
    >>> scenario = delta_sim.load_scenario("scenarios/disturbance.yaml").replace(duration=0.05)
    >>> results = delta_sim.run(scenario)
    >>> rrd, _ = delta_sim.write_results(results, tempfile.mkdtemp())
    >>> contents = delta_sim.read_recording(rrd)
    >>> list(contents.runs), contents.complete, contents.scenario["name"]
    (['pd', 'pid', 'fuzzy_pd', 'fuzzy_pid'], True, 'disturbance')
    >>> np.array_equal(contents.runs["pd"].q, results["pd"].q)
    True
    >>> delta_sim.metrics_of(contents.runs["pd"]) == results.metrics[0]
    True
    """
    path = Path(path)
    check_recording_path(path)
    collected, complete = _read_chunks(path)
    header = _property(collected, path, "delta_sim")
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RecordingError(f"{path}: not a delta_sim recording")
    version = header.get("version")
    if version not in READABLE_VERSIONS:
        raise RecordingError(
            f"{path}: recording format version {version!r}, this reader knows versions "
            f"{', '.join(map(str, READABLE_VERSIONS))} (writes {FORMAT_VERSION})"
        )
    read_run = _run_signals_v1 if version == 1 else _run_signals_v2
    scenario = _property(collected, path, "scenario")
    metrics = _property(collected, path, "metrics")
    runs: dict[str, RunSignals] = {}
    missing: list[str] = []
    found: dict[str, tuple[int, int]] = {}
    for run in header.get("runs", []):
        signals = read_run(collected, run)
        if signals is None:
            missing.append(str(run["controller"]))
            found[missing[-1]] = (_samples_found(collected, run), int(run["n"]))
        else:
            runs[signals.controller] = signals
    # A closed file can lack runs too (e.g. `rerun rrd filter --drop-entity` removed some of
    # their series): like a cut file, its whole runs are returned and the others named.
    return RecordingContents(
        path=path,
        scenario=scenario,
        metrics=metrics,
        runs=runs,
        complete=complete and not missing,
        missing=tuple(missing),
        found=found,
    )
