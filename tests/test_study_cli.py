"""`study`, `validate` and `schema` on study files as a user runs them: exit codes, messages,
and Ctrl-C (a real SIGINT to a subprocess) that keeps every finished row and resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import yaml

from delta_sim.cli.main import main

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")


def write_study(folder: Path, name: str = "cli", magnitudes=(0.0, 1.0), duration=0.2) -> Path:
    data = {
        "name": name,
        "scenario": BASE,
        "set": {"duration": duration, "disturbances[0].profile.start": 0.05},
        "controllers": ["pd", "pid"],
        "grid": {"disturbances[0].magnitude[*]": list(magnitudes)},
        "runs_per_task": 2,
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_study_command_prints_the_summary_and_writes_the_files(tmp_path, capsys) -> None:
    study = write_study(tmp_path)
    out = tmp_path / "out"
    args = ["study", str(study), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main([*args, "--record", "best"]) == 0
    printed = capsys.readouterr().out
    assert "study cli (grid): 4 runs, 4 complete" in printed
    assert "IAE sum per grid point" in printed
    table = pq.read_table(out / "cli.parquet")
    assert table.num_rows == 4
    summary = json.loads((out / "cli.summary.json").read_text())
    for name, stats in summary["per_controller"].items():
        iae = [r["iae_total_rad"] for r in table.to_pylist() if r["controller"] == name]
        assert stats["iae_total_rad"]["mean"] == sum(iae) / len(iae)
    assert len(list((out / "cli-recordings").glob("*.rrd"))) == 2


def test_validate_and_schema_cover_study_files(tmp_path, capsys) -> None:
    good = write_study(tmp_path)
    assert main(["validate", str(good), str(ROOT / "scenarios" / "nominal.yaml")]) == 0
    out = capsys.readouterr().out
    assert "ok (study cli, grid, 2 variants x 2 controllers)" in out and "ok (nominal" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"name": "bad", "scenario": BASE, "grid": {"plant.mass": [1]}}))
    assert main(["validate", str(bad)]) == 3
    err = capsys.readouterr().err
    assert "'plant.mass'" in err and "closest valid path" in err
    assert main(["study", str(bad), "--out", str(tmp_path)]) == 3
    capsys.readouterr()
    assert main(["schema", "--study"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert {"grid", "random", "tune", "scenario"} <= set(schema["$defs"]["StudyFile"]["properties"])
    assert {"studies", "report"} <= set(schema["$defs"]["StudySuite"]["properties"])
    assert len(schema["anyOf"]) == 2


def test_output_and_usage_errors(tmp_path, capsys) -> None:
    study = write_study(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["study", str(study), "--out", str(blocker), "--workers", "1"]) == 4
    assert main(["study", str(study), "--record", "mean"]) == 2
    assert "--record takes best, worst, median" in capsys.readouterr().err


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_keeps_finished_rows_and_the_rerun_resumes(tmp_path) -> None:
    study = write_study(tmp_path, "intr", magnitudes=[0.1 * i for i in range(12)], duration=0.5)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "delta_sim", "study", str(study), "--out", str(out),
           "--workers", "2", "--no-progress"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_default_sigint,  # a background shell starts jobs with SIGINT ignored
    )  # fmt: skip
    journal = out / "intr.rows.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) >= 1 + 4:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "rerun the same command" in err and "Traceback" not in err
    kept = journal.read_text().splitlines()[1:]
    assert 4 <= len(kept) < 24
    assert not (out / "intr.parquet").exists()
    again = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    rows = pq.read_table(out / "intr.parquet").to_pylist()
    assert len(rows) == 24 and all(r["status"] == "complete" for r in rows)
    assert journal.read_text().splitlines()[1 : 1 + len(kept)] == kept


def test_sigterm_during_a_study_keeps_finished_rows_and_exits_143(tmp_path) -> None:
    """Under `python -m delta_sim` interrupts end the command at once
    (delta_sim.runtime.interrupts), except inside the study's runs, where SIGTERM is handled as
    Ctrl-C is: rows kept, 143."""
    study = write_study(tmp_path, "term", magnitudes=[0.1 * i for i in range(12)], duration=0.5)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "delta_sim", "study", str(study), "--out", str(out),
           "--workers", "2", "--no-progress"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    journal = out / "term.rows.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) >= 1 + 4:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "rerun the same command" in err and "Traceback" not in err
    kept = journal.read_text().splitlines()[1:]
    assert 4 <= len(kept) < 24 and all(line.endswith("}") for line in kept)
    assert not (out / "term.parquet").exists()


def test_validate_and_study_print_the_warning_of_a_disturbance_past_the_end(tmp_path, capsys):
    data = yaml.safe_load(write_study(tmp_path).read_text())
    data["grid"] = {"disturbances[0].profile.start": [0.05, 0.3]}
    path = tmp_path / "late.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["validate", str(path)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"delta_sim: warning: {path}: grid.disturbances[0].profile.start = 0.3: "
        "disturbances[0] starts at 0.3 s, at or after the end of the runs (duration 0.2 s), so "
        "those grid points run without it and give the same results as if it were absent"
    ]
