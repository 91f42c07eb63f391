"""The command line as a user runs it: every shipped scenario end to end, the round trip
run -> .rrd -> inspect, and user errors that give a message and an exit code, not a traceback."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from delta_sim.cli.main import EXIT_CODES, main
from delta_sim.recording import RecordingError, read_recording

ROOT = Path(__file__).parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_each_shipped_scenario_runs_end_to_end(path, tmp_path, capsys) -> None:
    code = main(["run", str(path), "--out", str(tmp_path), "--duration", "0.3", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0, out
    name = path.stem
    assert (tmp_path / f"{name}.rrd").is_file() and (tmp_path / f"{name}.metrics.json").is_file()
    document = json.loads((tmp_path / f"{name}.metrics.json").read_text())
    assert document["scenario"]["duration"] == 0.3
    assert {"mujoco", "numpy", "numba", "rerun-sdk"} <= set(document["versions"])
    assert "scikit-fuzzy" not in document["versions"]  # a test-only dependency
    for run in document["runs"]:
        assert {"controller", "iae_rad", "iae_total_rad", "disturbed"} <= set(run)
        assert len(run["iae_rad"]) == 3 and run["complete"]
        assert run["controller"] in out
    if name == "paper_table4":
        assert out.count("  paper") == 8


def test_round_trip_run_rrd_inspect_reproduces_the_metrics(tmp_path, capsys) -> None:
    scenario = ROOT / "scenarios" / "disturbance.yaml"
    assert main(["run", str(scenario), "--out", str(tmp_path), "--duration", "1.5"]) == 0
    run_out = capsys.readouterr().out
    document = json.loads((tmp_path / "disturbance.metrics.json").read_text())
    assert [r["disturbed"] for r in document["runs"]] == [True] * 4
    assert main(["inspect", str(tmp_path / "disturbance.rrd"), "--no-scenario"]) == 0
    inspect_out = capsys.readouterr().out
    assert "equal to the metrics written" in inspect_out
    table = [line for line in run_out.splitlines() if line.startswith(("pd", "pid", "fuzzy"))]
    for line in table:
        assert line in inspect_out
    contents = read_recording(tmp_path / "disturbance.rrd")
    assert contents.metrics["runs"] == document["runs"]
    assert contents.scenario == document["scenario"]
    # By default one line of scenario, then the table; the JSON only with --scenario, after it.
    assert main(["inspect", str(tmp_path / "disturbance.rrd")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("scenario disturbance: 1.5 s, control 1000.0 Hz, plant ideal")
    assert lines[1] == "metrics recomputed from the recorded signals:"
    assert "{" not in "".join(lines)
    assert main(["inspect", str(tmp_path / "disturbance.rrd"), "--scenario"]) == 0
    out = capsys.readouterr().out
    table_at, json_at = out.index("metrics recomputed"), out.index("scenario as run:\n{")
    assert table_at < json_at
    assert (
        json.loads(out[json_at + len("scenario as run:\n") :].split("\n}\n")[0] + "\n}")
        == (document["scenario"])
    )


def test_compare_prints_runs_side_by_side(tmp_path, capsys) -> None:
    for name in ("nominal", "disturbance"):
        args = ["run", str(ROOT / "scenarios" / f"{name}.yaml"), "--out", str(tmp_path)]
        assert main([*args, "--duration", "0.2"]) == 0
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "nominal.rrd"), str(tmp_path / "disturbance.rrd")]) == 0
    out = capsys.readouterr().out
    assert out.count("nominal.rrd") == 4 and out.count("disturbance.rrd") == 4


BAD_FILES = {
    "unknown_controller.yaml": (
        "name: x\nduration: 1\ntrajectory: {kind: eq37}\n"
        "controllers: [{name: a, kind: lqr, gains: {kp: 1, kd: 1}}]\n",
        ["controllers[0].kind", "'lqr'"],
    ),
    "bad_yaml.yaml": ("name: [x\n", ["not valid YAML at line"]),
    "unknown_key.yaml": (
        "name: x\nduration: 1\nspeed: 3\ntrajectory: {kind: eq37}\n"
        "controllers: [{name: a, kind: pd, gains: {kp: 1, kd: 1}}]\n",
        ["speed: unknown key"],
    ),
    "outside.yaml": (
        "name: x\nduration: 1\ntrajectory: {kind: hold, point: [0.5, 0, -0.3]}\n"
        "controllers: [{name: a, kind: pd, gains: {kp: 1, kd: 1}}]\n",
        ["leaves the workspace at t = 0.000 s"],
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_scenario_files_exit_3_with_a_message(name, tmp_path, capsys) -> None:
    text, fragments = BAD_FILES[name]
    path = tmp_path / name
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 3
    err = capsys.readouterr().err
    assert err.startswith(f"delta_sim: error: {path}")
    for fragment in fragments:
        assert fragment in err
    assert not (tmp_path / "out").exists()


def test_missing_scenario_file(tmp_path, capsys) -> None:
    assert main(["run", str(tmp_path / "nope.yaml")]) == 3
    assert "no such scenario file" in capsys.readouterr().err


def test_unwritable_output_folder_exits_4(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    scenario = ROOT / "scenarios" / "nominal.yaml"
    assert main(["run", str(scenario), "--out", str(blocker / "sub"), "--duration", "0.05"]) == 4
    assert "cannot create output folder" in capsys.readouterr().err


def test_unreadable_recordings_exit_5(tmp_path, capsys) -> None:
    text = tmp_path / "notes.rrd"
    text.write_text("hello")
    for path in (text, tmp_path / "missing.rrd"):
        assert main(["inspect", str(path)]) == 5
        assert str(path) in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore::rerun.error_utils.RerunWarning")  # "no footer"
def test_inspect_of_a_cut_recording_says_which_runs_are_missing(tmp_path, capsys) -> None:
    scenario = ROOT / "scenarios" / "disturbance.yaml"
    assert main(["run", str(scenario), "--out", str(tmp_path), "--duration", "0.2"]) == 0
    data = (tmp_path / "disturbance.rrd").read_bytes()
    seen_missing = set()
    for fraction in [k / 20 for k in range(2, 20)] + [0.99]:
        cut = tmp_path / f"cut_{fraction}.rrd"
        cut.write_bytes(data[: int(len(data) * fraction)])
        capsys.readouterr()
        try:  # what the file holds, read independently of the CLI
            contents = read_recording(cut)
        except RecordingError:
            continue
        assert not contents.complete
        if not contents.runs:
            continue
        # A partly recovered file is exit 5 (issue 15), one whose runs all survived exit 0.
        code = main(["inspect", str(cut), "--no-scenario"])
        err = capsys.readouterr().err
        assert "unknown" not in err, err
        if contents.missing:
            assert code == 5, err
            lost = err.split("not recoverable: ", 1)[1]
            assert all(f"{name} (" in lost for name in contents.missing), err
        else:
            assert code == 0, err
            assert "every run was recovered" in err, err
        seen_missing.add(bool(contents.missing))
    assert seen_missing == {True, False}


def test_inspect_of_a_filtered_recording_prints_the_whole_runs(tmp_path, capsys) -> None:
    """`rerun rrd filter --drop-entity` leaves a closed file (footer and all) without one run's
    series: the three intact runs are printed and the lost one named, exit 5 (partly
    recovered)."""
    scenario = ROOT / "scenarios" / "disturbance.yaml"
    assert main(["run", str(scenario), "--out", str(tmp_path), "--duration", "0.2"]) == 0
    filtered = tmp_path / "filtered.rrd"
    subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "filter", "--drop-entity", "/runs/2_pid/joints",
         "-o", str(filtered), str(tmp_path / "disturbance.rrd")],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    capsys.readouterr()
    contents = read_recording(filtered)
    assert list(contents.runs) == ["pd", "fuzzy_pd", "fuzzy_pid"]
    assert contents.missing == ("pid",) and not contents.complete
    assert main(["inspect", str(filtered), "--no-scenario"]) == 5
    out, err = capsys.readouterr()
    rows = [line.split()[0] for line in out.splitlines() if line.startswith(("pd", "fuzzy"))]
    assert rows == ["pd", "fuzzy_pd", "fuzzy_pid"], out
    (line,) = err.splitlines()
    assert line.startswith("delta_sim: error: ") and "not recoverable: pid (0 of" in line, err
    assert "recovered runs: pd (" in line, err


def test_exit_codes_are_documented_in_the_readme() -> None:
    readme = (ROOT / "README.md").read_text()
    for code in EXIT_CODES:
        assert f"| {code} |" in readme


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "delta_sim", *args], cwd=cwd, capture_output=True, text=True
    )


def test_user_errors_show_no_traceback_from_a_real_process(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [x\n")
    for args, code in (
        (["run", str(bad)], 3),
        (["run", str(tmp_path / "missing.yaml")], 3),
        (["inspect", str(bad)], 5),
        (["run"], 2),
        (["fly"], 2),
    ):
        proc = _cli(*args, cwd=tmp_path)
        assert proc.returncode == code, proc.stderr
        assert "Traceback" not in proc.stderr and proc.stderr.strip()


def test_a_killed_run_leaves_earlier_results_intact(tmp_path) -> None:
    scenario = str(ROOT / "scenarios" / "disturbance.yaml")
    first = _cli("run", scenario, "--out", "out", "--duration", "0.2", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    rrd, js = tmp_path / "out" / "disturbance.rrd", tmp_path / "out" / "disturbance.metrics.json"
    before = rrd.read_bytes(), js.read_bytes()
    proc = subprocess.Popen(
        [sys.executable, "-m", "delta_sim", "run", scenario, "--out", "out", "--duration", "60"],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(3.0)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (rrd.read_bytes(), js.read_bytes()) == before
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [js.name, rrd.name]
    assert read_recording(rrd).runs.keys() == {"pd", "pid", "fuzzy_pd", "fuzzy_pid"}
    again = _cli("run", scenario, "--out", "out", "--duration", "0.1", cwd=tmp_path)
    assert again.returncode == 0


def test_schema_and_validate_commands(capsys) -> None:
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert {"duration", "trajectory", "controllers"} <= set(schema["required"])
    assert schema["additionalProperties"] is False
    assert main(["validate", *map(str, SCENARIOS)]) == 0
    assert capsys.readouterr().out.count(": ok (") == len(SCENARIOS)


def test_duration_override_obeys_the_same_limits(tmp_path, capsys) -> None:
    scenario = str(ROOT / "scenarios" / "disturbance.yaml")
    assert main(["run", scenario, "--out", str(tmp_path), "--duration", "3600"]) == 3
    err = capsys.readouterr().err
    assert "(--duration 3600.0)" in err and "GB of signal memory" in err and "1.5 GB" in err
    assert main(["run", scenario, "--out", str(tmp_path), "--duration", "-1"]) == 3
    assert "duration: must be > 0.0, got -1.0" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def _message_ends(data: bytes) -> list[int]:
    """Byte offsets where each whole message of an .rrd ends (12-byte header, then (u64 kind,
    u64 length, payload) messages; kind 0 ends the stream)."""
    ends, off = [], 12
    while off + 16 <= len(data):
        kind, length = struct.unpack_from("<QQ", data, off)
        if kind == 0:
            break
        off += 16 + length
        ends.append(off)
    return ends


def _first_readable(data: bytes, path: Path) -> int:
    """The shortest prefix of whole messages of data (written to path) that read_recording
    reads: the blueprint and the recording's properties."""
    for end in _message_ends(data):
        path.write_bytes(data[:end])
        try:
            read_recording(path)
            return end
        except RecordingError:
            continue
    raise AssertionError("no prefix of the file is readable")


def test_damaged_directory_and_pipe_recordings_are_refused_as_such(tmp_path, capsys) -> None:
    scenario = ROOT / "scenarios" / "nominal.yaml"
    args = ["run", str(scenario), "--out", str(tmp_path), "--duration", "0.5", "--no-progress"]
    assert main(args) == 0
    whole = (tmp_path / "nominal.rrd").read_bytes()
    one = tmp_path / "one.yaml"
    data = yaml.safe_load(scenario.read_text())
    data.update(name="one", controllers=data["controllers"][:1])
    one.write_text(yaml.safe_dump(data))
    assert main(["run", str(one), "--out", str(tmp_path), "--duration", "0.5"]) == 0
    capsys.readouterr()
    # A one-run recording cut within the blueprint, which comes first (a third of this short
    # file): nothing of the recording is there, and the error says so.
    one_rrd = (tmp_path / "one.rrd").read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(one_rrd[: int(0.15 * len(one_rrd))])
    assert main(["inspect", str(cut)]) == 5
    (line,) = capsys.readouterr().err.splitlines()
    assert "cut short within the viewer's layout" in line and "nothing recoverable" in line, line
    # Cut just after the properties that follow the blueprint: they name the run, of which no
    # sample is whole.
    cut.write_bytes(one_rrd[: _first_readable(one_rrd, cut)])
    assert main(["inspect", str(cut)]) == 5
    err = capsys.readouterr().err
    assert f"nothing recoverable in {cut}" in err and "pd (" in err and "samples" in err, err
    assert main(["compare", str(tmp_path / "nominal.rrd"), str(cut)]) == 5
    assert f"nothing recoverable in {cut}" in capsys.readouterr().err
    # Most of a four-run recording: some runs whole, the others counted.
    part = tmp_path / "part.rrd"
    start = _first_readable(whole, part)  # the blueprint and the properties
    part.write_bytes(whole[: start + int(0.15 * (len(whole) - start))])  # reference, pd, pid cut
    assert main(["inspect", str(part), "--no-scenario"]) == 5
    captured = capsys.readouterr()
    assert "partly recovered: recovered runs: pd (501 samples)" in captured.err, captured.err
    assert "not recoverable: " in captured.err and " of 501 samples" in captured.err
    assert "pd " in captured.out
    assert main(["compare", str(tmp_path / "nominal.rrd"), str(part)]) == 5
    captured = capsys.readouterr()
    assert "partly recovered" in captured.err and str(part) in captured.out
    # A folder and a named pipe are refused for what they are (the pipe is never opened).
    assert main(["inspect", str(tmp_path)]) == 5
    assert "is a directory" in capsys.readouterr().err
    fifo = tmp_path / "pipe.rrd"
    os.mkfifo(fifo)
    for command in ("inspect", "view"):
        assert main([command, str(fifo)]) == 5
        assert "is a named pipe" in capsys.readouterr().err


def test_threads_option_changes_no_number_and_rejects_zero(tmp_path, capsys) -> None:
    scenario = ROOT / "scenarios" / "disturbance.yaml"
    documents = []
    for threads in ("1", "2"):
        out = tmp_path / threads
        args = ["run", str(scenario), "--out", str(out), "--duration", "0.4", "--threads", threads]
        assert main(args) == 0
        documents.append(json.loads((out / "disturbance.metrics.json").read_text())["runs"])
    assert documents[0] == documents[1]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["run", str(scenario), "--out", str(tmp_path), "--threads", "0"])
    assert exc.value.code == 2
    assert "--threads: must be at least 1, got 0" in capsys.readouterr().err
