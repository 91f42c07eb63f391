"""`python -m delta_sim identify` as a user runs it: the files it writes, and that its
identified.yaml is what `model: {identified: PATH}` reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from delta_sim.cli.main import main
from delta_sim.experiment.identified import load_identified
from delta_sim.recording import read_recording


def test_identify_writes_a_model_a_scenario_can_use(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ideal"
    assert main(["identify", "scenarios/nominal.yaml", "--out", str(out), "--exact"]) == 0
    printed = capsys.readouterr().out
    assert "16 base parameters" in printed and "validation torque residual" in printed
    assert {p.name for p in out.iterdir()} >= {"identified.yaml", "torques.png",
                                                 "identification.rrd"}  # fmt: skip
    doc = yaml.safe_load((out / "identified.yaml").read_text())
    model = load_identified(out / "identified.yaml")
    assert np.allclose(model.beta, [r["iv"] for r in doc["base_parameters"]])
    assert sorted(read_recording(out / "identification.rrd").runs) == ["excitation", "validation"]
    # the ideal plant: the mass parameters are found within 1 % even with friction columns in
    rows = {r["name"]: r for r in doc["base_parameters"]}
    assert abs(rows["MPR"]["relative_error"]) < 0.01


def test_a_bad_scenario_is_exit_3(tmp_path: Path, capsys) -> None:
    assert main(["identify", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 3
    assert "no such scenario file" in capsys.readouterr().err
