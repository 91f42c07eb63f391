"""Rerun recordings: exact round trip, atomic writes, damaged files, blueprint and 3D content.

Headless throughout: files are read back with rerun.chunk.RrdReader, no viewer or server.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
import rerun.blueprint as rrb

from delta_sim import PAPER_PARAMS, recording
from delta_sim.control.computed_torque import ComputedTorque, Gains
from delta_sim.model import trajectory
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.recording import RecordingError, make_blueprint, read_recording, write_recording
from delta_sim.runtime import atomic
from delta_sim.runtime.atomic import OutputError
from delta_sim.sim import result as run_result
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.config import RunConfig
from delta_sim.sim.result import RunResult

SIGNALS = (
    "t", "q", "q_d", "qdot", "qdot_d", "qddot", "qddot_d", "tau", "tau_command", "gains",
    "disturbance", "p", "p_d", "loop_closure",
)  # fmt: skip
SCENARIO = {
    "name": "unit",
    "duration": 0.3,
    "trajectory": {"kind": "paper_eq37"},
    "controllers": [{"name": "pd", "kp": 100.0, "kd": 20.0}, {"name": "pd_fast", "kp": 400}],
    "noise": None,
    "flags": [True, False],
    "tiny": 1e-300,
}


def _run(plant: Plant, name: str, kp: float, kd: float, duration: float = 0.3) -> RunResult:
    ctrl = ComputedTorque(PAPER_PARAMS, Gains(kp=kp, kd=kd), integral=False, torque_limit=10.0)
    return simulate(plant, ctrl, trajectory.paper_eq37(), RunConfig(duration=duration), name=name)


def _metrics(results: list[RunResult]) -> dict:
    """What a caller would compute: integrals over t of the joint and Cartesian errors."""
    out = {}
    for r in results:
        e = r.q_d - r.q
        out[r.controller] = {
            "ise": float(np.trapezoid(np.sum(e**2, axis=1), r.t)),
            "iae_cartesian": float(np.trapezoid(np.linalg.norm(r.p_d - r.p, axis=1), r.t)),
            "max_tau": float(np.max(np.abs(r.tau))),
            "status": r.status,
        }
    return out


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(PlantSpec())


@pytest.fixture(scope="module")
def results(plant: Plant) -> list[RunResult]:
    return [_run(plant, "pd", 100, 20), _run(plant, "pd_fast", 400, 40)]


@pytest.fixture(scope="module")
def written(tmp_path_factory, results, plant) -> Path:
    path = tmp_path_factory.mktemp("rec") / "unit.rrd"
    return write_recording(path, "unit", SCENARIO, _metrics(results), results, plant.model)


def _assert_same_signals(signals: recording.RunSignals, result: RunResult) -> None:
    assert signals.controller == result.controller
    for name in SIGNALS:
        got, want = getattr(signals, name), getattr(result, name)
        assert got.dtype == np.float64, name
        assert got.shape == want.shape, name
        np.testing.assert_array_equal(got, want, err_msg=name)
    assert signals.status == result.status
    assert signals.message == result.message


def _chunks(path: Path) -> list:
    return list(rr.chunk.RrdReader(path).store().stream())


def _column(chunk, name: str) -> list:
    return chunk.to_record_batch().column(name).to_pylist()


def _synthetic(name: str, model: mujoco.MjModel, n: int, seed: int = 0) -> RunResult:
    """A RunResult of random numbers with the shapes simulate() produces (1 kHz, poses 50 Hz)."""
    rng = np.random.default_rng(seed)
    names = tuple(model.body(i).name for i in range(1, model.nbody))
    pose_every = 20
    m = (n - 1) // pose_every + 1
    quat = rng.normal(size=(m, len(names), 4))
    r3 = lambda: rng.normal(size=(n, 3))  # noqa: E731
    return RunResult(
        controller=name,
        t=np.arange(n) * 0.001,
        q=r3(), qdot=r3(), qddot=r3(), q_d=r3(), qdot_d=r3(), qddot_d=r3(), tau=r3(),
        tau_command=r3(), gains=rng.uniform(0, 500, size=(n, 3, 3)),
        disturbance=rng.normal(size=(n, 9)), p=r3(), p_d=r3(),
        loop_closure=rng.uniform(0, 1e-6, size=n),
        pose_t=np.arange(m) * pose_every * 0.001,
        body_pos=rng.normal(size=(m, len(names), 3)),
        body_quat=quat / np.linalg.norm(quat, axis=-1, keepdims=True),
        body_names=names, n=n,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Round trip


def test_round_trip_of_real_runs_is_exact(written, results) -> None:
    contents = read_recording(written)
    assert contents.complete and contents.missing == ()
    assert contents.scenario == SCENARIO
    assert contents.metrics == _metrics(results)
    assert list(contents.runs) == ["pd", "pd_fast"]
    for result in results:
        _assert_same_signals(contents.runs[result.controller], result)
    # Metrics recomputed from what was read back are the very same numbers.
    recovered = [contents.runs[r.controller] for r in results]
    assert _metrics(recovered) == _metrics(results)  # type: ignore[arg-type]


def test_time_timeline_is_integer_nanoseconds_of_t(written, results) -> None:
    for chunk in _chunks(written):
        if chunk.entity_path == "/runs/1_pd/joints":
            ns = pa.array(_column(chunk, "time"), pa.duration("ns")).cast(pa.int64()).to_numpy()
            np.testing.assert_array_equal(ns, np.round(results[0].t * 1e9).astype(np.int64))
            break
    else:
        pytest.fail("no /runs/1_pd/joints chunk")


def test_recording_name_application_and_properties(written) -> None:
    reader = rr.chunk.RrdReader(written)
    (entry,) = reader.recordings()
    assert entry.application_id == "delta_sim"
    props = {}
    for chunk in _chunks(written):
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/__properties" and "RecordingInfo:name" in batch.schema.names:
            props["name"] = _column(chunk, "RecordingInfo:name")[0][0]
        elif chunk.entity_path.startswith("/__properties/"):
            props[chunk.entity_path] = json.loads(_column(chunk, "json")[0][0])
    assert props["name"] == "unit"
    assert props["/__properties/scenario"] == SCENARIO
    header = props["/__properties/delta_sim"]
    assert header["format"] == "delta_sim.recording"
    assert [(r["controller"], r["status"], r["n"]) for r in header["runs"]] == [
        ("pd", "complete", 301),
        ("pd_fast", "complete", 301),
    ]


def _scalars(chunk) -> np.ndarray:
    return np.array(_column(chunk, "Scalars:scalars"), dtype=float)


def test_every_documented_series_is_written(written, results) -> None:
    by_path = {c.entity_path: c for c in _chunks(written) if not c.is_static}
    # The reference is stored once, the runs' own series once each.
    assert "/reference/signals" in by_path
    for part in ("1_pd", "2_pd_fast"):
        assert {f"/runs/{part}/joints", f"/runs/{part}/cartesian"} <= set(by_path)
        assert f"/runs/{part}/reference" not in by_path
    reference = _scalars(by_path["/reference/signals"])
    r = results[1]
    np.testing.assert_array_equal(
        reference, np.column_stack([r.t, r.q_d, r.qdot_d, r.qddot_d, r.p_d])
    )
    # Derived display series hold what they say, in the units their names give.
    joints = _scalars(by_path["/runs/2_pd_fast/joints"])
    np.testing.assert_array_equal(joints[:, 3:6], r.q_d - r.q)
    np.testing.assert_array_equal(joints[:, 12:15], r.tau)
    cartesian = _scalars(by_path["/runs/2_pd_fast/cartesian"])
    np.testing.assert_array_equal(cartesian[:, 3], 1e3 * np.linalg.norm(r.p_d - r.p, axis=1))
    np.testing.assert_array_equal(cartesian[:, 4], r.loop_closure)
    np.testing.assert_array_equal(cartesian[:, 5], 1e6 * r.loop_closure)


def test_constant_series_are_stored_as_values_not_series(written, results) -> None:
    """PD gains never change and these runs are undisturbed: no series, the value in the
    header; tau_command equals tau (never saturated): not stored."""
    by_path = {c.entity_path for c in _chunks(written) if not c.is_static}
    assert not any(p.endswith(("/gains", "/tau_command")) or "/disturbance/" in p for p in by_path)
    header = _header(written)
    for run, result in zip(header["runs"], results, strict=True):
        assert run["tau_command"] == "tau"
        assert run["constant"]["gains"] == [*result.gains[0, :, 0], *result.gains[0, :, 1],
                                            *result.gains[0, :, 2]]  # fmt: skip
        assert run["constant"]["disturbance/joint_torque"] == [0.0, 0.0, 0.0]


def test_saturated_and_scheduled_series_are_stored(tmp_path, plant) -> None:
    """A run whose gains and disturbance vary and whose command saturates keeps them all."""
    run = _synthetic("fuzzy_pid", plant.model, 120, seed=3)
    path = write_recording(tmp_path / "s.rrd", "s", {}, {}, [run], plant.model)
    by_path = {c.entity_path for c in _chunks(path) if not c.is_static}
    for group in ("gains", "tau_command", "disturbance/joint_torque", "disturbance/platform_force"):
        assert f"/runs/1_fuzzy_pid/{group}" in by_path
    _assert_same_signals(read_recording(path).runs["fuzzy_pid"], run)


def test_size_of_the_disturbance_scenario_recording(tmp_path) -> None:
    """The four-run disturbance scenario: the reference once, constants as values. 4 s at
    1 kHz took 19.4 MB in format 1; the budget is 8 MB. A size, not a timing."""
    from delta_sim.cli.main import main

    scenario = Path(__file__).parent.parent / "scenarios" / "disturbance.yaml"
    assert main(["run", str(scenario), "--out", str(tmp_path), "--no-progress"]) == 0
    size = (tmp_path / "disturbance.rrd").stat().st_size
    assert size <= 8_000_000, size


def _header(path: Path) -> dict:
    for chunk in _chunks(path):
        if chunk.entity_path == "/__properties/delta_sim":
            return json.loads(_column(chunk, "json")[0][0])
    raise AssertionError("no delta_sim property")


def test_version_1_files_are_still_read(tmp_path, results, plant, monkeypatch) -> None:
    """A file written by the format-1 writer (main's recording.py before the layout change,
    from git) reads back bit-exactly."""
    root = Path(__file__).parent.parent
    proc = subprocess.run(
        ["git", "-C", str(root), "show", "5ac6fc6:delta_sim/recording.py"],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"the format-1 writer is not in this checkout's history: {proc.stderr}")
    old = tmp_path / "recording_v1.py"
    old.write_text(proc.stdout)
    import importlib.util

    spec = importlib.util.spec_from_file_location("recording_v1", old)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "recording_v1", module)  # dataclasses look it up
    # The format-1 writer imports RunResult from the module that held it, by its old name.
    monkeypatch.setitem(sys.modules, "delta_sim.simulation", run_result)
    spec.loader.exec_module(module)
    path = module.write_recording(tmp_path / "v1.rrd", "v1", SCENARIO, {}, results, plant.model)
    assert _header(path)["version"] == 1
    contents = read_recording(path)
    for result in results:
        _assert_same_signals(contents.runs[result.controller], result)


@pytest.mark.parametrize("n", [150, 1, 0])
def test_diverged_truncated_run_round_trips_with_status_and_message(
    tmp_path, results, plant, n
) -> None:
    broken = copy.copy(results[1])
    broken.n = n
    broken.status = "diverged"
    broken.message = f"pd_fast: stopped at t = {n / 1000:.3f} s: joint error 1.2 rad exceeds 1.0"
    broken = broken.truncated()
    assert len(broken.t) == n
    runs = [results[0], broken]
    path = write_recording(tmp_path / "d.rrd", "diverged", {"n": n}, {}, runs, plant.model)
    contents = read_recording(path)
    assert contents.complete
    assert [s.status for s in contents.runs.values()] == ["complete", "diverged"]
    _assert_same_signals(contents.runs["pd"], results[0])
    _assert_same_signals(contents.runs["pd_fast"], broken)
    assert contents.runs["pd_fast"].n == n
    assert contents.runs["pd_fast"].gains.shape == (n, 3, 3)


def test_controller_names_are_made_entity_safe_and_kept(tmp_path, plant) -> None:
    runs = [
        _synthetic("fuzzy pid/v2", plant.model, 50),
        _synthetic("fuzzy_pid_v2", plant.model, 40),
    ]
    path = write_recording(tmp_path / "names.rrd", "names", {}, {}, runs, plant.model)
    contents = read_recording(path)
    assert list(contents.runs) == ["fuzzy pid/v2", "fuzzy_pid_v2"]
    for run in runs:
        _assert_same_signals(contents.runs[run.controller], run)
    paths = {c.entity_path for c in _chunks(path)}
    assert "/runs/1_fuzzy_pid_v2/joints" in paths
    assert "/runs/2_fuzzy_pid_v2/joints" in paths


def test_bad_input_is_refused_before_anything_is_written(tmp_path, results, plant) -> None:
    path = tmp_path / "bad.rrd"
    with pytest.raises(ValueError, match="unique"):
        write_recording(path, "x", {}, {}, [results[0], results[0]], plant.model)
    with pytest.raises(TypeError, match="JSON"):
        write_recording(path, "x", {"f": object()}, {}, results, plant.model)
    untruncated = copy.copy(results[0])
    untruncated.q = untruncated.q[:-5]
    with pytest.raises(ValueError, match="shape"):
        write_recording(path, "x", {}, {}, [untruncated], plant.model)
    assert list(tmp_path.iterdir()) == []


def test_numpy_values_in_metrics_are_stored_as_plain_json(tmp_path, results, plant) -> None:
    metrics = {"ise": np.float64(0.25), "count": np.int64(3), "vec": np.array([1.0, 2.0])}
    path = write_recording(tmp_path / "np.rrd", "np", {}, metrics, results[:1], plant.model)
    assert read_recording(path).metrics == {"ise": 0.25, "count": 3, "vec": [1.0, 2.0]}


# --------------------------------------------------------------------------------------------
# Atomic write


def test_failure_midway_keeps_the_earlier_file_and_leaves_no_temp(
    tmp_path, results, plant, monkeypatch
) -> None:
    path = write_recording(tmp_path / "s.rrd", "s", SCENARIO, {}, results, plant.model)
    before = path.read_bytes()
    real = recording.writer._log_run
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("disk on fire")
        return real(*args, **kwargs)

    monkeypatch.setattr(recording.writer, "_log_run", failing)
    # A writer's RuntimeError (rerun's "File-writer thread shut down prematurely") is an
    # output error naming the file and the cause.
    with pytest.raises(OutputError, match=r"cannot write .*s\.rrd: disk on fire"):
        write_recording(path, "s", {"other": 1}, {}, results, plant.model)
    assert len(calls) == 2
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.rrd"]
    assert read_recording(path).scenario == SCENARIO


def test_failure_at_the_final_rename_leaves_no_file(tmp_path, results, plant, monkeypatch) -> None:
    def no_replace(src, dst):
        raise OSError("rename refused")

    monkeypatch.setattr(atomic.os, "replace", no_replace)
    with pytest.raises(OutputError, match="rename refused"):
        write_recording(tmp_path / "new.rrd", "s", {}, {}, results, plant.model)
    assert list(tmp_path.iterdir()) == []


def test_rerun_misuse_raises_instead_of_warning(tmp_path, results, plant, monkeypatch) -> None:
    # One nanosecond stamp short: Rerun must refuse the column (strict), not log a warning.
    real = recording.writer._ns
    monkeypatch.setattr(
        recording.writer, "_ns", lambda t: real(t)[:-1] if len(t) > 100 else real(t)
    )
    with pytest.raises(ValueError, match="same length"):
        write_recording(tmp_path / "m.rrd", "m", {}, {}, results, plant.model)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# Damaged and foreign files


@pytest.mark.filterwarnings("ignore::rerun.error_utils.RerunWarning")  # "no footer"
def test_file_of_a_writer_that_never_closed_is_read(tmp_path, results) -> None:
    path = tmp_path / "unclosed.rrd"
    script = textwrap.dedent(
        f"""
        import os
        import rerun as rr
        from delta_sim import PAPER_PARAMS, recording
        from delta_sim.model import trajectory
        from delta_sim.control.computed_torque import ComputedTorque, Gains
        from delta_sim.plant.plant import Plant, PlantSpec
        from delta_sim.sim.closed_loop import simulate
        from delta_sim.sim.config import RunConfig

        plant = Plant(PlantSpec())
        runs = []
        for name, kp, kd in (("pd", 100, 20), ("pd_fast", 400, 40)):
            ctrl = ComputedTorque(PAPER_PARAMS, Gains(kp=kp, kd=kd), integral=False,
                                  torque_limit=10.0)
            runs.append(simulate(plant, ctrl, trajectory.paper_eq37(), RunConfig(duration=0.3),
                                 name=name))
        rec = rr.RecordingStream("delta_sim")
        rec.save({str(path)!r})
        recording.writer._log_recording(rec, "unclosed", '{{"a": 1}}', '{{}}', runs, plant.model)
        rec.flush()
        os._exit(0)  # killed: no footer is ever written
        """
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)
    assert path.stat().st_size > 0
    with pytest.raises(Exception):  # noqa: B017 - the indexed reader needs the footer
        rr.chunk.RrdReader(path).store()
    contents = read_recording(path)
    assert not contents.complete
    assert contents.scenario == {"a": 1}
    assert list(contents.runs) == ["pd", "pd_fast"]
    for result in results:  # the simulation is deterministic
        _assert_same_signals(contents.runs[result.controller], result)


@pytest.mark.parametrize("fraction", [0.02, 0.2, 0.5, 0.8, 0.97])
def test_cut_file_recovers_whole_runs_or_raises_recording_error(
    tmp_path, written, results, fraction
) -> None:
    data = written.read_bytes()
    cut = tmp_path / f"cut_{fraction}.rrd"
    cut.write_bytes(data[: int(len(data) * fraction)])
    try:
        contents = read_recording(cut)
    except RecordingError as exc:
        assert str(cut) in str(exc)
        assert fraction < 0.97, "nearly the whole file is there: its runs must be recovered"
        return
    assert not contents.complete
    assert set(contents.runs) | set(contents.missing) == {"pd", "pd_fast"}
    by_name = {r.controller: r for r in results}
    for name, signals in contents.runs.items():
        _assert_same_signals(signals, by_name[name])
    if fraction >= 0.97:
        assert list(contents.runs) == ["pd", "pd_fast"]


def test_foreign_missing_and_non_rrd_files_raise_recording_error(tmp_path) -> None:
    text = tmp_path / "notes.rrd"
    text.write_text("hello, not a recording\n")
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"")
    garbage = tmp_path / "garbage.rrd"
    garbage.write_bytes(b"RRF2" + os.urandom(4000))
    other = tmp_path / "other.rrd"
    rec = rr.RecordingStream("someone_else")
    rec.save(other)
    rec.send_columns(
        "runs/pd/t",
        indexes=[rr.TimeColumn("time", duration=np.arange(5).astype("timedelta64[ns]"))],
        columns=rr.Scalars.columns(scalars=np.zeros(5)),
    )
    rec.disconnect()
    for path in (text, empty, garbage, other, tmp_path / "absent.rrd", tmp_path):
        with pytest.raises(RecordingError) as info:
            read_recording(path)
        assert str(path) in str(info.value)
    assert issubclass(RecordingError, ValueError)


# --------------------------------------------------------------------------------------------
# Blueprint and 3D


def test_blueprint_builds_with_the_paper_tabs(written) -> None:
    blueprint = make_blueprint(["pd", "fuzzy_pd", "pid x"])
    assert isinstance(blueprint, rrb.Blueprint)
    assert isinstance(make_blueprint([]), rrb.Blueprint)
    reader = rr.chunk.RrdReader(written)
    (entry,) = reader.blueprints()
    names = set()
    for chunk in reader.store(store=entry).stream():
        for column in ("ContainerBlueprint:display_name", "ViewBlueprint:display_name"):
            if column in chunk.to_record_batch().schema.names:
                names.update(v for row in _column(chunk, column) for v in row)
    for tab in (
        "Summary",
        "Fig. 7 joint motion",
        "Fig. 8 tracking",
        "Fig. 9 gains",
        "3D",
        "Cartesian and loop closure",
        "Disturbance and saturation",
    ):
        assert tab in names
    assert {"PD (pd)", "PD (pd_fast)", "q 1 (rad)", "loop closure (µm)"} <= names
    fuzzy = make_blueprint(["pd", "fuzzy_pd"])  # no data: every series assumed stored
    assert isinstance(fuzzy, rrb.Blueprint)


def _message_ends(data: bytes) -> list[int]:
    """Byte offsets where each whole message of an .rrd ends (its framing, reader._salvage)."""
    from delta_sim.recording.reader import _RRD_FRAME, _RRD_HEADER

    ends, off = [], _RRD_HEADER
    while off + _RRD_FRAME.size <= len(data):
        kind, length = _RRD_FRAME.unpack_from(data, off)
        if kind == 0:
            break
        off += _RRD_FRAME.size + length
        ends.append(off)
    return ends


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_blueprint_comes_before_any_run_data(tmp_path, written) -> None:
    """Rerun's web viewer uses a default blueprint only when it arrives before the data: the
    file's prefix that ends just before the first run's series already holds the whole
    blueprint (its tabs), after the properties."""
    data = written.read_bytes()
    ends = _message_ends(data)

    def prefix(k: int) -> rr.chunk.RrdReader:
        path = tmp_path / f"prefix_{k}.rrd"
        path.write_bytes(data[: ends[k]])
        return rr.chunk.RrdReader(path)

    def has_runs(k: int) -> bool:
        try:
            return any(c.entity_path.startswith("/runs/") for c in prefix(k).stream())
        except ValueError:  # "No recording store found": the blueprint's messages only
            return False

    low, high = 0, len(ends) - 1  # the first message holding run data, by bisection
    assert has_runs(high) and not has_runs(low)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if has_runs(mid) else (mid, high)
    before = prefix(low)
    (entry,) = before.blueprints()
    names = set()
    for chunk in before.stream(store=entry):
        if "ContainerBlueprint:display_name" in chunk.to_record_batch().schema.names:
            names.update(
                v for row in _column(chunk, "ContainerBlueprint:display_name") for v in row
            )
    assert {"Summary", "Fig. 8 tracking", "3D"} <= names
    properties = {c.entity_path for c in before.stream() if "__properties" in c.entity_path}
    assert "/__properties/delta_sim" in properties


def _projected_fill(
    eye: rrb.EyeControls3D, points: np.ndarray, aspect: float
) -> tuple[float, float]:
    """Fraction of a 3D view's width and height that points (n, 3) span, seen from eye
    through a pinhole camera with Rerun's default 55-degree vertical field of view."""
    position = np.array(eye.position.as_arrow_array().to_pylist()[0])  # type: ignore[union-attr]
    target = np.array(eye.look_target.as_arrow_array().to_pylist()[0])  # type: ignore[union-attr]
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - position
    depth = rel @ forward
    assert np.all(depth > 0), "part of the robot is behind the eye"
    half = np.tan(np.radians(55.0) / 2)
    x = rel @ right / (depth * half * aspect)
    y = rel @ up / (depth * half)
    assert np.all(np.abs(x) <= 1) and np.all(np.abs(y) <= 1), "part of the robot is out of view"
    return float(np.ptp(x) / 2), float(np.ptp(y) / 2)


def test_3d_views_are_framed_on_the_robot_s_motion(results, plant) -> None:
    """Each run's 3D view (four runs, on a 1920x1000 viewport) looks at what the robot and both
    paths sweep (every geom's box at every pose, p and p_d) from close enough that it spans
    most of the view's width or height, all of it in view (the old row of four tall views,
    framed on a sphere around the bodies' origins, left the robot a third of each)."""
    from dataclasses import replace

    from delta_sim.recording import writer
    from delta_sim.recording.layout import plan_runs

    runs = [replace(results[k % 2], controller=name)
            for k, name in enumerate(("pd", "pid", "fuzzy_pd", "fuzzy_pid"))]  # fmt: skip
    reference, plans = plan_runs(runs)
    data = writer._view_data(runs, reference, plans, None, plant.model)
    blueprint = make_blueprint([r.controller for r in runs], data=data)
    (grid,) = [c for c in blueprint.root_container.contents if c.name == "3D"]
    columns = grid.grid_columns or len(grid.contents)
    rows = -(-len(grid.contents) // columns)
    aspect = (1920 / columns) / (1000 / rows)
    origins = np.concatenate(
        [np.concatenate([r.body_pos.reshape(-1, 3), r.p, r.p_d]) for r in runs]
    )
    geoms = np.concatenate([c for r in runs for c in writer._geom_points(r, plant.model, 1)])
    for view in grid.contents:
        eye = view.properties["EyeControls3D"]
        _projected_fill(eye, origins, aspect)  # every body's origin and both paths in view
        fill_x, fill_y = _projected_fill(eye, geoms, aspect)  # and every geom, filling it
        assert max(fill_x, fill_y) >= 0.8, (fill_x, fill_y)


def test_3d_has_a_transform_per_body_per_run_and_static_geoms(written, results, plant) -> None:
    model = plant.model
    chunks = _chunks(written)
    temporal = {c.entity_path: c for c in chunks if not c.is_static}
    static = {}
    for c in chunks:
        if c.is_static:
            static.setdefault(c.entity_path, []).append(c)
    for result in results:
        part = {"pd": "1_pd", "pd_fast": "2_pd_fast"}[result.controller]
        base = f"/runs/{part}/robot"
        for body_name in result.body_names:
            body = model.body(body_name).id
            path = f"{base}/{body_name}"
            if model.body_weldid[body] == 0:
                assert path in static and path not in temporal
            else:
                chunk = temporal[path]
                assert chunk.num_rows == len(result.pose_t)
                assert "Transform3D:translation" in chunk.to_record_batch().schema.names
            n_geoms = int(np.sum(model.geom_bodyid == body))
            drawn = 0
            for kind, component in (
                ("capsules", "Capsules3D:lengths"),
                ("cylinders", "Cylinders3D:lengths"),
            ):
                for c in static.get(f"{path}/{kind}", []):
                    drawn += len(_column(c, component)[0])
            assert drawn == n_geoms, body_name
        for path in (f"/runs/{part}/path/actual", "/reference/path"):
            (strip,) = static[path]
            points = _column(strip, "LineStrips3D:strips")[0][0]
            assert len(points) == len(result.t)


def _quat_mat(q_xyzw: np.ndarray) -> np.ndarray:
    res = np.zeros(9)
    x, y, z, w = q_xyzw
    mujoco.mju_quat2Mat(res, np.array([w, x, y, z], dtype=float))
    return res.reshape(3, 3)


def test_geoms_land_where_mujoco_puts_them(tmp_path, results, plant) -> None:
    model = plant.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    run = copy.copy(results[0])
    run.body_pos = run.body_pos.copy()
    run.body_quat = run.body_quat.copy()
    run.body_pos[0] = data.xpos[1:]
    run.body_quat[0] = data.xquat[1:]
    path = write_recording(tmp_path / "g.rrd", "g", {}, {}, [run], model)
    chunks = _chunks(path)
    pose = {}
    for c in chunks:
        if (
            c.entity_path.count("/") == 4
            and "Transform3D:translation" in c.to_record_batch().schema.names
        ):
            name = c.entity_path.rsplit("/", 1)[1]
            pose[name] = (
                np.array(_column(c, "Transform3D:translation")[0][0]),
                _quat_mat(np.array(_column(c, "Transform3D:quaternion")[0][0])),
            )
    checked = 0
    for c in chunks:
        kind = c.entity_path.rsplit("/", 1)[1]
        if kind not in ("capsules", "cylinders"):
            continue
        body_name = c.entity_path.rsplit("/", 2)[1]
        body = model.body(body_name).id
        arch = "Capsules3D" if kind == "capsules" else "Cylinders3D"
        where = "translations" if kind == "capsules" else "centers"
        lengths = np.array(_column(c, f"{arch}:lengths")[0])
        offsets = np.array(_column(c, f"{arch}:{where}")[0])
        quats = np.array(_column(c, f"{arch}:quaternions")[0])
        geoms = np.flatnonzero(model.geom_bodyid == body)
        geoms = [
            g
            for g in geoms
            if (model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE) == (kind == "capsules")
        ]
        pos, rot = pose[body_name]
        for k, g in enumerate(geoms):
            axis = rot @ _quat_mat(quats[k])[:, 2]
            start = pos + rot @ offsets[k]
            centre = start + 0.5 * lengths[k] * axis if kind == "capsules" else start
            np.testing.assert_allclose(centre, data.geom_xpos[g], atol=2e-6)
            np.testing.assert_allclose(axis, data.geom_xmat[g].reshape(3, 3)[:, 2], atol=2e-6)
            np.testing.assert_allclose(lengths[k], 2 * model.geom_size[g, 1], rtol=1e-6)
            checked += 1
    assert checked == model.ngeom


# --------------------------------------------------------------------------------------------
# Performance


def test_writing_is_columnar(tmp_path, plant, monkeypatch) -> None:
    """The number of log calls does not grow with the number of samples (speed itself is
    measured in benchmarks/closed_loop.py, never in a timed test)."""
    calls = {"log": 0, "send_columns": 0}
    for name in calls:
        original = getattr(rr.RecordingStream, name)

        def counted(self, *args, _name=name, _original=original, **kwargs):
            # The runs' data only (the default blueprint is logged through the same method).
            if str(args[0] if args else kwargs.get("entity_path", "")).startswith("runs/"):
                calls[_name] += 1
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(rr.RecordingStream, name, counted)
    counts = []
    for n in (401, 4001):
        runs = [_synthetic(f"run_{k}", plant.model, n, seed=k) for k in range(4)]
        calls.update(log=0, send_columns=0)
        path = write_recording(tmp_path / f"big_{n}.rrd", "big", {}, {}, runs, plant.model)
        counts.append(dict(calls))
    assert counts[0] == counts[1]
    assert counts[1]["log"] < 4 * 200
    contents = read_recording(path)
    for run in runs:
        _assert_same_signals(contents.runs[run.controller], run)
    # Random references differ from run to run: each run keeps its own.
    header = _header(path)
    assert [r["reference"] for r in header["runs"]] == ["own"] * 4


def test_rerun_itself_verifies_the_file(written) -> None:
    """Rerun's own loader (`rerun rrd verify`) reads the file without error: an oracle
    independent of our reader."""
    proc = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(written)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "verified without error" in proc.stdout + proc.stderr


def test_legends_go_to_a_corner_the_data_leave_empty() -> None:
    """A rising diagonal fills the left-bottom and right-top corners, a falling one the others:
    the legend goes to a corner the curve does not pass through."""
    from delta_sim.recording.blueprint import _Entry, _quiet_corner

    t = np.linspace(0.0, 4.0, 2001)
    entry = _Entry("runs/1_pd/joints", ["PD"], [(0, 0, 255)], [1.5])
    rising = _quiet_corner([entry], {entry.path: (t, t[:, None])})
    falling = _quiet_corner([entry], {entry.path: (t, -t[:, None])})
    assert rising in (rrb.Corner2D.RightBottom, rrb.Corner2D.LeftTop)
    assert falling in (rrb.Corner2D.RightTop, rrb.Corner2D.LeftBottom)
    high_right = np.where(t > 3.0, 1.0, 0.0)  # data only along the bottom and the right top
    corner = _quiet_corner([entry], {entry.path: (t, high_right[:, None])})
    assert corner == rrb.Corner2D.LeftTop


@pytest.mark.parametrize("decode_max", [0, 1 << 40], ids=["framing only", "decoded"])
def test_verification_accepts_a_whole_file_and_rejects_every_cut_or_patched_one(
    tmp_path, written, monkeypatch, decode_max
) -> None:
    """Both ways verify_complete checks a written file (a long run's file is checked by its
    framing and manifest only, DECODE_MAX): the file as written passes; every cut, a flipped
    footer byte and a message length that no longer leads to the manifest fail."""
    from delta_sim.recording import reader

    monkeypatch.setattr(reader, "DECODE_MAX", decode_max)
    reader.verify_complete(written)
    data = written.read_bytes()
    damaged = {f"cut {f}": data[: int(len(data) * f)] for f in (0.1, 0.5, 0.9, 0.999)}
    damaged["footer magic"] = data[:-12] + b"X" + data[-11:]
    patched = bytearray(data)
    patched[12 + 8] ^= 0x01  # the first message's length
    damaged["message length"] = bytes(patched)
    for what, content in damaged.items():
        bad = tmp_path / f"{what}.rrd"
        bad.write_bytes(content)
        with pytest.raises(RecordingError):
            reader.verify_complete(bad)


# --------------------------------------------------------------------------------------------
# What the controller saw: measured signals and the torque produced (sensing, actuation)

ROOT = Path(__file__).parent.parent
MEASURED = ("q_meas", "qdot_meas", "tau_produced")
SENSING_TAB = "Sensing and actuation"
BASE_COMMIT = "4aab6df"
"""main's commit before measured signals were recorded (this branch's base)."""


@pytest.fixture(scope="module")
def sensed(tmp_path_factory) -> tuple[list[RunResult], Path, mujoco.MjModel]:
    """Real runs (PD and Fuzzy-PID of disturbance.yaml, 0.3 s) with a real robot's sensors and
    drives (the industrial presets): every run has q_meas, qdot_meas and tau_produced; their
    recording, and the plant's model."""
    import delta_sim

    scenario = delta_sim.load_scenario(ROOT / "scenarios" / "disturbance.yaml")
    controllers = [c for c in scenario.model_dump()["controllers"]
                   if c["name"] in ("pd", "fuzzy_pid")]  # fmt: skip
    scenario = scenario.replace(duration=0.3, controllers=controllers,
                                sensing={"preset": "industrial"},
                                actuation={"preset": "industrial"})  # fmt: skip
    ran = delta_sim.run(scenario)
    rrd, _ = delta_sim.write_results(ran, tmp_path_factory.mktemp("sensed"))
    return ran.results, rrd, ran.model


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _assert_measured(signals: recording.RunSignals, result: RunResult) -> None:
    """q_meas, qdot_meas, tau_produced as the RunResult has them: None, or bit for bit."""
    for name in MEASURED:
        got, want = getattr(signals, name), getattr(result, name)
        if want is None:
            assert got is None, name
        else:
            assert got is not None and got.dtype == np.float64, name
            assert got.shape == want.shape == (len(result.t), 3), name
            np.testing.assert_array_equal(_bits(got), _bits(want), err_msg=name)


def test_measured_signals_round_trip_bit_for_bit(sensed) -> None:
    results, rrd, _ = sensed
    contents = read_recording(rrd)
    assert contents.complete and list(contents.runs) == ["pd", "fuzzy_pid"]
    for result in results:
        for name in MEASURED:  # the presets make every one differ from the truth
            assert getattr(result, name) is not None, name
        assert not np.array_equal(result.q_meas, result.q)
        assert not np.array_equal(result.tau_produced, result.tau)
        signals = contents.runs[result.controller]
        _assert_same_signals(signals, result)
        _assert_measured(signals, result)
    header = _header(rrd)
    assert [r.get("optional") for r in header["runs"]] == [["measured", "tau_produced"]] * 2
    by_path = {c.entity_path: c for c in _chunks(rrd) if not c.is_static}
    r = results[1]
    measured = _scalars(by_path["/runs/2_fuzzy_pid/measured"])
    np.testing.assert_array_equal(measured[:, 0:3], r.q_meas)
    np.testing.assert_array_equal(measured[:, 3:6], r.qdot_meas)
    np.testing.assert_array_equal(measured[:, 6:9], r.q_meas - r.q)  # the display copy
    np.testing.assert_array_equal(_scalars(by_path["/runs/2_fuzzy_pid/tau_produced"]),
                                  r.tau_produced)  # fmt: skip


def test_ideal_runs_store_no_measured_entities_and_read_back_none(written, results) -> None:
    """Ideal sensing and drives: the RunResult has none, the file none of the new entities
    nor header entries (its content is what it was before they existed), the reader None."""
    for result in results:
        assert all(getattr(result, name) is None for name in MEASURED)
    paths = {c.entity_path for c in _chunks(written)}
    assert not any(p.endswith(("/measured", "/tau_produced")) for p in paths)
    assert all("optional" not in run for run in _header(written)["runs"])
    for signals in read_recording(written).runs.values():
        assert all(getattr(signals, name) is None for name in MEASURED)


def test_measured_and_produced_are_stored_independently(tmp_path, sensed) -> None:
    """Sensing and drives are ideal or not each on its own: a run with both, one with the
    produced torque only, one with the measured signals only, one with neither; each stores
    and reads back exactly what it has."""
    from dataclasses import replace

    results, _, model = sensed
    real = results[0]
    runs = [
        replace(real, controller="both"),
        replace(real, controller="drives", q_meas=None, qdot_meas=None),
        replace(real, controller="sensors", tau_produced=None),
        replace(real, controller="ideal", q_meas=None, qdot_meas=None, tau_produced=None),
    ]
    path = write_recording(tmp_path / "mixed.rrd", "mixed", {}, {}, runs, model)
    contents = read_recording(path)
    assert contents.complete
    for run in runs:
        _assert_same_signals(contents.runs[run.controller], run)
        _assert_measured(contents.runs[run.controller], run)
    header = _header(path)
    assert [r.get("optional") for r in header["runs"]] == [
        ["measured", "tau_produced"], ["tau_produced"], ["measured"], None,
    ]  # fmt: skip
    paths = {c.entity_path for c in _chunks(path) if not c.is_static}
    assert {p for p in paths if p.endswith(("/measured", "/tau_produced"))} == {
        "/runs/1_both/measured", "/runs/1_both/tau_produced", "/runs/2_drives/tau_produced",
        "/runs/3_sensors/measured",
    }  # fmt: skip
    with pytest.raises(ValueError, match="come together"):
        write_recording(tmp_path / "bad.rrd", "bad", {}, {}, [replace(real, qdot_meas=None)], model)
    with pytest.raises(ValueError, match="tau_produced has shape"):
        write_recording(tmp_path / "bad.rrd", "bad", {}, {},
                        [replace(real, tau_produced=real.tau_produced[:-1])], model)  # fmt: skip


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_a_cut_file_does_not_return_a_run_without_its_measured_signals(tmp_path, sensed) -> None:
    """The measured series are part of a whole run: a file cut after a run's other series but
    before its measured ones names that run missing (never returns it with None for them)."""
    results, rrd, _ = sensed
    data = rrd.read_bytes()
    by_name = {r.controller: r for r in results}
    base = "/runs/2_fuzzy_pid"
    checked = 0
    for k, end in enumerate(_message_ends(data)):
        cut = tmp_path / f"cut_{k}.rrd"
        cut.write_bytes(data[:end])
        try:
            paths = {c.entity_path for c in rr.chunk.RrdReader(cut).stream()}
        except ValueError:  # the blueprint's messages only
            continue
        if {f"{base}/joints", f"{base}/cartesian"} <= paths and f"{base}/measured" not in paths:
            contents = read_recording(cut)
            assert "fuzzy_pid" in contents.missing and "fuzzy_pid" not in contents.runs
            assert contents.found["fuzzy_pid"] == (0, len(by_name["fuzzy_pid"].t))
            _assert_measured(contents.runs["pd"], by_name["pd"])
            checked += 1
    assert checked


def test_files_written_before_measured_signals_still_read(tmp_path, sensed) -> None:
    """A version-2 file written by the writer before measured signals were recorded (main's
    code at BASE_COMMIT, from git, in a subprocess on its own tree) of the same sensed runs:
    it has no measured entities, and reads back as it did, q_meas etc. None."""
    import pickle

    results, _, _ = sensed
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", BASE_COMMIT, "delta_sim"],
                             capture_output=True)  # fmt: skip
    if archive.returncode != 0:
        pytest.skip(f"{BASE_COMMIT} is not in this checkout's history: {archive.stderr!r}")
    tree = tmp_path / "old"
    tree.mkdir()
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
    assert "measured" not in (tree / "delta_sim/recording/layout.py").read_text()
    runs = tmp_path / "runs.pkl"
    runs.write_bytes(pickle.dumps(results))
    path = tmp_path / "old.rrd"
    script = textwrap.dedent(
        """
        import pickle, sys
        from pathlib import Path
        from delta_sim.plant.plant import Plant, PlantSpec
        from delta_sim.recording.writer import write_recording
        runs = pickle.loads(Path(sys.argv[1]).read_bytes())
        write_recording(Path(sys.argv[2]), "old", {}, {}, runs, Plant(PlantSpec()).model)
        """
    )
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, "-c", script, str(runs), str(path)],
                   check=True, timeout=300, env=env, cwd=tmp_path)  # fmt: skip
    assert all("optional" not in run for run in _header(path)["runs"])
    assert not any(c.entity_path.endswith(("/measured", "/tau_produced")) for c in _chunks(path))
    contents = read_recording(path)
    assert contents.complete
    for result in results:
        signals = contents.runs[result.controller]
        _assert_same_signals(signals, result)
        assert all(getattr(signals, name) is None for name in MEASURED)


def _tab(blueprint: rrb.Blueprint, name: str):
    """The blueprint's tab of that name, or None."""
    found = [c for c in blueprint.root_container.contents if c.name == name]
    return found[0] if found else None


def _views(container) -> list:
    if isinstance(container, rrb.TimeSeriesView):
        return [container]
    return [v for c in container.contents for v in _views(c)]


def _blueprint_of(results: list[RunResult], model: mujoco.MjModel) -> rrb.Blueprint:
    from delta_sim.recording import writer
    from delta_sim.recording.layout import plan_runs

    reference, plans = plan_runs(results)
    data = writer._view_data(results, reference, plans, None, model)
    return make_blueprint([r.controller for r in results], data=data)


def test_sensing_tab_shows_measured_against_true_where_there_are_any(
    sensed, results, plant
) -> None:
    """A recording of sensed runs has the "Sensing and actuation" tab: per joint, q against
    q_meas, q_meas - q, qdot against qdot_meas, tau against tau_produced, every run, each
    view's entities stored in the file with the scalars it shows; an ideal recording has
    no such tab (its tabs are the seven it had)."""
    sensed_results, rrd, model = sensed
    tab = _tab(_blueprint_of(sensed_results, model), SENSING_TAB)
    assert tab is not None
    views = _views(tab)
    assert [v.name for v in views[:4:3]] == [
        "q 1 true (wide, light) and measured (rad)",
        "q_meas 1 - q 1: measurement error (rad)",
    ]
    assert len(views) == 12
    stored = {c.entity_path for c in _chunks(rrd) if not c.is_static}
    wanted = {
        0: {"/runs/{}/joints", "/runs/{}/measured"},
        3: {"/runs/{}/measured"},
        6: {"/runs/{}/joints", "/runs/{}/measured"},
        9: {"/runs/{}/joints", "/runs/{}/tau_produced"},
    }
    for first, paths in wanted.items():
        for view in views[first : first + 3]:
            contents = {c.removeprefix("+ ") for c in view.contents}
            assert contents == {p.format(part) for p in paths for part in ("1_pd", "2_fuzzy_pid")}
            assert contents <= stored, view.name
    ideal = _blueprint_of(results, plant.model)
    assert _tab(ideal, SENSING_TAB) is None
    assert [c.name for c in ideal.root_container.contents] == [
        "Summary", "Fig. 7 joint motion", "Fig. 8 tracking", "Fig. 9 gains", "3D",
        "Cartesian and loop closure", "Disturbance and saturation",
    ]  # fmt: skip
    # Drives only: the torque row alone.
    from dataclasses import replace

    drives = [replace(r, q_meas=None, qdot_meas=None) for r in sensed_results]
    only = _views(_tab(_blueprint_of(drives, model), SENSING_TAB))
    assert [v.name for v in only] == [
        f"τ {j} commanded (wide, light) and produced by the drive (N·m)" for j in (1, 2, 3)
    ]
