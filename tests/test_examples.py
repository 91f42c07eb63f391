"""examples/pd_gravity.py, a controller outside the package, through everything a built-in run
goes through: delta_sim.run under the scenario's conditions, write_results, `inspect` (which
recomputes its metrics from the recording) and `plot`; its behaviour checked against the
closed-form steady state of a PD loop with gravity compensation."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import delta_sim
from delta_sim.cli.main import main
from delta_sim.model import dynamics
from delta_sim.recording import figures, style

ROOT = Path(__file__).parent.parent
EXAMPLE = ROOT / "examples" / "pd_gravity.py"

D = np.array([0.5, -1.0, 0.8])  # N.m, joint torque step
KP = np.array([40.0, 50.0, 60.0])  # N.m/rad
KD = 3.0  # N.m s/rad
STEP, END = 0.2, 1.5  # s
HOLD = [0.02, -0.01, -0.29]  # m, away from the axis so that no joint is at a symmetric pose
KP_CT = 400.0  # 1/s^2, the built-in PD beside it (critically damped)


@pytest.fixture(scope="module")
def example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pd_gravity_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def hold_scenario(duration: float = END) -> delta_sim.Scenario:
    return delta_sim.parse_scenario(
        {
            "name": "hold_step",
            "duration": duration,
            "plant": {"fidelity": "ideal", "torque_limit": 10.0},
            "trajectory": {"kind": "hold", "point": HOLD},
            "initial": {"kind": "rest"},
            "disturbances": [
                {
                    "target": "joint_torque",
                    "magnitude": D.tolist(),
                    "profile": {"kind": "step", "start": STEP},
                }
            ],
            "controllers": [
                {"name": "pd", "kind": "pd", "gains": {"kp": KP_CT, "kd": 2 * KP_CT**0.5}}
            ],
        }
    )


@pytest.fixture(scope="module")
def results(example: ModuleType) -> delta_sim.ScenarioResults:
    scenario = hold_scenario()
    controller = example.PDGravity(scenario.model_params(), kp=tuple(KP), kd=KD)
    assert isinstance(controller, delta_sim.Controller)
    return delta_sim.run(scenario, controllers={"pd_gravity": controller})


def slowest_decay_rate(q: np.ndarray) -> float:
    """-max Re(lambda) of the PD+G loop linearised at rest, M qddot = -K_D qdot - K_P e."""
    M = dynamics.mass_matrix(q, delta_sim.PAPER_PARAMS)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ np.diag(KP), -Minv * KD]])
    return float(-np.linalg.eigvals(A).real.max())


def test_physics_consistency_pd_gravity_offset_is_minus_d_over_kp(results) -> None:
    """At rest with G-hat = G: G = tau + d = K_P e + G + d, so e = q_d - q = -d / K_P per
    joint, whatever the inertia. The transient left after END - STEP decays at least like
    exp(-sigma t) with sigma the slowest rate of the linearised loop; the plant's gravity equals
    the model's to ~1e-11 relative (test_plant), so 1e-6 rad is a bound the physics allows."""
    run = results["pd_gravity"]
    assert run.complete and run.t[-1] == pytest.approx(END)
    offset = -D / KP
    sigma = slowest_decay_rate(run.q_d[-1])
    assert np.abs(offset).max() * np.exp(-sigma * (END - STEP)) < 1e-7  # settled by END
    e = run.q_d - run.q
    np.testing.assert_allclose(e[-1], offset, rtol=0, atol=1e-6)
    # before the step, the hold point is held (gravity cancelled, no spring deflection)
    before = run.t < STEP
    assert np.abs(e[before]).max() < 1e-5
    # the recorded torque is the spring's plus G-hat: -d + G(q) at rest
    G = dynamics.gravity(run.q[-1], delta_sim.PAPER_PARAMS)
    np.testing.assert_allclose(run.tau[-1], G - D, atol=1e-4)
    # its own signal, in memory
    np.testing.assert_allclose(run.signals["g_hat"][-1], G, rtol=1e-12)


def test_physics_consistency_builtin_pd_beside_it_keeps_its_own_offset(results) -> None:
    """The scenario's computed-torque PD in the same batch: at rest M-hat K_P e = -d, so
    e = -M-hat(q)^-1 d / K_P, which depends on the inertia (unlike PD+G)."""
    run = results["pd"]
    assert run.complete
    e = run.q_d[-1] - run.q[-1]
    M = dynamics.mass_matrix(run.q[-1], delta_sim.PAPER_PARAMS)
    np.testing.assert_allclose(e, -np.linalg.solve(M, D) / KP_CT, rtol=0, atol=1e-6)
    assert np.abs(e - (-D / KP_CT)).max() > 1e-3  # the inertia matters here


def test_user_run_is_disturbed_like_the_scenario(results) -> None:
    run = results["pd_gravity"]
    after = run.t >= STEP + 0.01
    np.testing.assert_array_equal(run.disturbance[after, :3], np.broadcast_to(D, (after.sum(), 3)))
    assert not run.disturbance[run.t < STEP - 1e-9].any()
    metrics = {m.controller: m for m in results.metrics}
    assert metrics["pd_gravity"].disturbed and metrics["pd_gravity"].complete


def test_user_run_goes_through_write_inspect_and_plot(results, tmp_path, capsys) -> None:
    rrd, metrics_file = delta_sim.write_results(results, tmp_path)
    document = json.loads(metrics_file.read_text())
    assert [r["controller"] for r in document["runs"]] == ["pd", "pd_gravity"]
    assert document["runs"][1] == results.metrics[1].to_dict()
    contents = delta_sim.read_recording(rrd)
    assert list(contents.runs) == ["pd", "pd_gravity"]
    entry = contents.scenario["controllers"][1]
    assert entry["name"] == "pd_gravity" and entry["kind"] == "pd_gravity"
    assert entry["type"] == "pd_gravity_example.PDGravity"
    recomputed = delta_sim.metrics_of(contents.runs["pd_gravity"])
    assert recomputed == results.metrics[1]

    assert main(["inspect", str(rrd), "--no-scenario"]) == 0
    out = capsys.readouterr().out
    assert "pd_gravity" in out and "(equal to the metrics written when the scenario ran)" in out

    # a kind delta_sim does not know: its own name and a colour no built-in kind has
    styles = style.run_styles(list(contents.runs), contents.scenario)
    mine = styles["pd_gravity"]
    assert mine.kind == "" and mine.label == "pd_gravity"
    assert mine.rgb not in style.KIND_RGB.values()
    fig8 = figures.fig8(contents)
    assert fig8.get_suptitle() == "Fig. 8: trajectory tracking"  # not all computed torque
    lines = [line for ax in fig8.axes for line in ax.lines]
    assert len([x for x in lines if str(x.get_gid()).startswith("pd_gravity:e:")]) == 3
    (path,) = [
        x for ax in figures.path3d(contents).axes for x in ax.lines
        if x.get_gid() == "pd_gravity:p:xyz"
    ]  # fmt: skip
    assert path.get_color() == mine.color

    assert main(["plot", str(rrd), "--out", str(tmp_path / "figs")]) == 0
    written = {p.name for p in (tmp_path / "figs").iterdir()}
    assert {f"{name}.png" for name in figures.RECORDING_FIGURES} <= written


def test_example_runs_as_a_script(tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--out", str(tmp_path), "--duration", "0.1", "--alone"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines()]
    (row,) = [r for r in rows if r and r[0] == "pd_gravity"]
    assert row[-1] == "complete"
    # its own names, so it never replaces `run scenarios/disturbance.yaml`'s files
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "disturbance_pd_gravity.metrics.json",
        "disturbance_pd_gravity.rrd",
    ]
    rrd = tmp_path / "disturbance_pd_gravity.rrd"
    (metrics,) = [delta_sim.metrics_of(r) for r in delta_sim.read_recording(rrd).runs.values()]
    assert [f"{x:.4f}" for x in metrics.iae_rad] == row[1:4]
