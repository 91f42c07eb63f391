"""The figures show the recording's signals: every plotted line read back from the matplotlib
artists equals the signal read from the .rrd, IAE bars equal the metrics written when the
scenario ran (computed from the in-memory RunResult, not from the file) and the paper's bars
equal the scenario file's Table IV figures; unreadable recordings exit 5 as for `inspect`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import yaml
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from delta_sim.cli.main import main
from delta_sim.recording import RecordingContents, read_recording
from delta_sim.recording.figures import (
    RECORDING_FIGURES,
    fig7,
    fig8,
    fig9,
    figure_names,
    has_measured,
    iae_chart,
    measured_vs_true,
    path3d,
)

ROOT = Path(__file__).parent.parent
SCENARIO = ROOT / "scenarios" / "disturbance.yaml"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("recorded")
    args = ["run", str(SCENARIO), "--out", str(out), "--duration", "1.5", "--no-progress"]
    assert main(args) == 0
    return out / "disturbance.rrd"


@pytest.fixture(scope="module")
def contents(recorded: Path) -> RecordingContents:
    return read_recording(recorded)


@pytest.fixture(scope="module")
def yaml_scenario() -> dict:
    return yaml.safe_load(SCENARIO.read_text())


def _lines(fig: Figure) -> dict[str, Line2D]:
    lines = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            gid = line.get_gid()
            if gid:
                assert gid not in lines, f"{gid} drawn twice"
                lines[gid] = line
    return lines


def _assert_line(line: Line2D, x: np.ndarray, y: np.ndarray) -> None:
    np.testing.assert_array_equal(np.asarray(line.get_xdata(), float), x)
    np.testing.assert_array_equal(np.asarray(line.get_ydata(), float), y)


def test_fig7_lines_are_the_recorded_joint_motion(contents) -> None:
    run = contents.runs["pd"]  # every run of disturbance.yaml is disturbed: the first is shown
    lines = _lines(fig7(contents))
    signals = ("q", "q_d", "qdot", "qdot_d", "qddot", "qddot_d", "tau")
    assert set(lines) == {f"pd:{s}:{j}" for s in signals for j in (1, 2, 3)}
    for s in signals:
        for j in (1, 2, 3):
            _assert_line(lines[f"pd:{s}:{j}"], run.t, getattr(run, s)[:, j - 1])
    other = _lines(fig7(contents, run="fuzzy_pid"))
    _assert_line(other["fuzzy_pid:tau:3"], contents.runs["fuzzy_pid"].t,
                 contents.runs["fuzzy_pid"].tau[:, 2])  # fmt: skip


def test_fig8_lines_are_tracking_and_error_of_every_run(contents, yaml_scenario) -> None:
    fig = fig8(contents)
    lines = _lines(fig)
    names = [c["name"] for c in yaml_scenario["controllers"]]
    assert len(lines) == 9 * len(names)
    for name in names:
        run = contents.runs[name]
        for j in (1, 2, 3):
            _assert_line(lines[f"{name}:q:{j}"], run.t, run.q[:, j - 1])
            _assert_line(lines[f"{name}:q_d:{j}"], run.t, run.q_d[:, j - 1])
            _assert_line(lines[f"{name}:e:{j}"], run.t, run.q_d[:, j - 1] - run.q[:, j - 1])
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_title(loc="left")]
    assert titles == ["(a) PD", "(b) PID", "(c) Fuzzy-PD", "(d) Fuzzy-PID"]


def test_disturbance_instant_is_marked_where_the_scenario_puts_it(contents, yaml_scenario) -> None:
    start = yaml_scenario["disturbances"][0]["profile"]["start"]
    for fig in (fig7(contents), fig8(contents), fig9(contents)):
        for ax in fig.axes:
            vertical = [
                line.get_xdata()[0]
                for line in ax.get_lines()
                if not line.get_gid() and len(set(line.get_xdata())) == 1
            ]
            assert vertical == [start]


def test_fig9_lines_are_the_scheduled_gains(contents) -> None:
    fuzzy = ("fuzzy_pd", "fuzzy_pid")
    lines = _lines(fig9(contents))
    assert set(lines) == {f"{n}:{g}:3" for n in fuzzy for g in ("K_P", "K_I", "K_D")}
    every = _lines(RECORDING_FIGURES["fig9_all_joints"](contents))
    assert len(every) == 2 * 3 * 3
    for n in fuzzy:
        run = contents.runs[n]
        for k, g in enumerate(("K_P", "K_I", "K_D")):
            _assert_line(lines[f"{n}:{g}:3"], run.t, run.gains[:, 2, k])
            for j in (1, 2, 3):
                _assert_line(every[f"{n}:{g}:{j}"], run.t, run.gains[:, j - 1, k])
    # The fuzzy supervisor really moved them: the figure is not of constants.
    assert np.ptp(contents.runs["fuzzy_pid"].gains[:, 2, 0]) > 1.0


def test_path3d_lines_are_the_platform_paths(contents) -> None:
    lines = _lines(path3d(contents))
    assert set(lines) == {"pd:p_d:xyz"} | {f"{n}:p:xyz" for n in contents.runs}
    for name, run in contents.runs.items():
        np.testing.assert_array_equal(np.asarray(lines[f"{name}:p:xyz"].get_data_3d()), run.p.T)
    np.testing.assert_array_equal(
        np.asarray(lines["pd:p_d:xyz"].get_data_3d()), contents.runs["pd"].p_d.T
    )


def test_iae_bars_equal_the_run_metrics_and_the_papers_table(contents, yaml_scenario) -> None:
    fig = iae_chart(contents)
    bars: dict[str, list[float]] = {}
    for patch in fig.axes[0].patches:
        if patch.get_gid():
            bars.setdefault(patch.get_gid(), []).append(patch.get_height())
    stored = contents.metrics["runs"]  # written by `run` from the RunResults in memory
    paper = [c["reference_iae_rad"] for c in yaml_scenario["controllers"]]
    for j in range(3):
        np.testing.assert_allclose(
            bars[f"measured:iae:{j + 1}"], [r["iae_rad"][j] for r in stored], rtol=1e-12
        )
        assert bars[f"paper:iae:{j + 1}"] == [p[j] for p in paper]
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["PD", "PID", "Fuzzy-PD", "Fuzzy-PID"]


@pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_plot_command_writes_every_figure(recorded, tmp_path, capsys, fmt, magic) -> None:
    out = tmp_path / "figs"
    assert main(["plot", str(recorded), "--out", str(out), "--format", fmt]) == 0
    assert "wrote 6 figures" in capsys.readouterr().out
    files = sorted(out.iterdir())
    assert [f.name for f in files] == sorted(f"{n}.{fmt}" for n in RECORDING_FIGURES)
    for f in files:
        assert f.read_bytes()[: len(magic)] == magic


def test_plot_only_and_unknown_figure(recorded, tmp_path, capsys) -> None:
    assert main(["plot", str(recorded), "--out", str(tmp_path), "--only", "fig8"]) == 0
    assert [f.name for f in tmp_path.iterdir()] == ["fig8.png"]
    assert main(["plot", str(recorded), "--out", str(tmp_path), "--only", "fig10"]) == 2
    assert "unknown figure fig10" in capsys.readouterr().err


def test_run_with_plot_renders_after_the_run(tmp_path, capsys) -> None:
    scenario = ROOT / "scenarios" / "nominal.yaml"
    args = ["run", str(scenario), "--out", str(tmp_path), "--duration", "0.2", "--plot"]
    assert main([*args, "--no-progress"]) == 0
    figures = tmp_path / "nominal_figures"
    assert sorted(f.name for f in figures.iterdir()) == sorted(
        f"{n}.png" for n in RECORDING_FIGURES
    )


def _foreign_rrd(path: Path) -> Path:
    rec = rr.RecordingStream("someone_else")
    rec.save(path)
    rec.log("points", rr.Points3D([[0.0, 0.0, 0.0]]))
    rec.disconnect()
    return path


def test_damaged_or_foreign_recordings_exit_5(recorded, tmp_path, capsys) -> None:
    text = tmp_path / "notes.rrd"
    text.write_text("hello")
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(recorded.read_bytes()[:2000])
    garbled = tmp_path / "garbled.rrd"
    data = bytearray(recorded.read_bytes())
    data[16:] = bytes(len(data) - 16)
    garbled.write_bytes(bytes(data))
    foreign = _foreign_rrd(tmp_path / "foreign.rrd")
    for path in (text, tmp_path / "missing.rrd", cut, garbled, foreign, tmp_path):
        out = tmp_path / f"figs_{path.stem}"
        assert main(["plot", str(path), "--out", str(out)]) == 5, path
        assert str(path) in capsys.readouterr().err
        assert not out.exists()


def test_metrics_json_is_not_mistaken_for_a_recording(recorded, tmp_path) -> None:
    metrics = recorded.with_suffix(".metrics.json")
    assert json.loads(metrics.read_text())["runs"]
    assert main(["plot", str(metrics), "--out", str(tmp_path / "f")]) == 5


def test_the_docs_show_the_figures_plot_renders() -> None:
    """The README shows Fig. 8, docs/table4.md Figs. 8 and 9 (committed, small) and says how to
    regenerate them with `plot`."""
    readme = (ROOT / "README.md").read_text()
    table4 = (ROOT / "docs" / "table4.md").read_text()
    assert "](docs/figures/fig8.png)" in readme
    for name in ("fig8", "fig9"):
        image = ROOT / "docs" / "figures" / f"{name}.png"
        assert f"](figures/{name}.png)" in table4
        assert image.read_bytes()[:4] == b"\x89PNG"
        assert image.stat().st_size < 300_000
    assert "plot runs/disturbance.rrd --out docs/figures --only fig8 fig9" in table4


@pytest.mark.parametrize(
    "scenario", sorted((ROOT / "scenarios").glob("*.yaml")), ids=lambda p: p.stem
)
def test_plot_works_on_every_shipped_scenario(scenario, tmp_path) -> None:
    args = ["run", str(scenario), "--out", str(tmp_path), "--duration", "0.3", "--no-progress"]
    assert main([*args, "--plot"]) in (0, 1)  # 1: a run diverged, its figures still drawn
    contents = read_recording(tmp_path / f"{scenario.stem}.rrd")
    lines = _lines(fig8(contents))
    for name, run in contents.runs.items():
        _assert_line(lines[f"{name}:q:1"], run.t, run.q[:, 0])
    figures = tmp_path / f"{scenario.stem}_figures"
    # a scenario with real sensors or drives gets the measured-against-true figure too
    extra = ["measured.png"] if has_measured(contents) else []
    assert sorted(f.name for f in figures.iterdir()) == sorted(
        [*(f"{n}.png" for n in RECORDING_FIGURES), *extra]
    )


# --------------------------------------------------------------------------------------------
# Measured vs true (sensing and actuation that are not ideal)


@pytest.fixture(scope="module")
def sensed_recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """disturbance.yaml with a real robot's sensors and drives (the industrial presets), run
    by the command line for 0.3 s."""
    out = tmp_path_factory.mktemp("sensed")
    data = yaml.safe_load(SCENARIO.read_text())
    data["sensing"] = {"preset": "industrial"}
    data["actuation"] = {"preset": "industrial"}
    scenario = out / "sensed.yaml"
    scenario.write_text(yaml.safe_dump(data))
    args = ["run", str(scenario), "--out", str(out), "--duration", "0.3", "--no-progress"]
    assert main(args) == 0
    return out / "disturbance.rrd"


def test_measured_figure_lines_are_the_measured_and_true_signals(sensed_recorded) -> None:
    """Per joint: q_meas - q, qdot under qdot_meas, tau under tau_produced, of the run it
    names (default: the first, every run of the file being disturbed), each line holding
    the recorded arrays."""
    contents = read_recording(sensed_recorded)
    for name in ("pd", "fuzzy_pid"):
        run = contents.runs[name]
        assert run.q_meas is not None and run.qdot_meas is not None
        assert run.tau_produced is not None
        fig = measured_vs_true(contents) if name == "pd" else measured_vs_true(contents, name)
        lines = _lines(fig)
        signals = ("q_meas_error", "qdot", "qdot_meas", "tau", "tau_produced")
        assert set(lines) == {f"{name}:{s}:{j}" for s in signals for j in (1, 2, 3)}
        for j in (1, 2, 3):
            k = j - 1
            _assert_line(lines[f"{name}:q_meas_error:{j}"], run.t, run.q_meas[:, k] - run.q[:, k])
            _assert_line(lines[f"{name}:qdot:{j}"], run.t, run.qdot[:, k])
            _assert_line(lines[f"{name}:qdot_meas:{j}"], run.t, run.qdot_meas[:, k])
            _assert_line(lines[f"{name}:tau:{j}"], run.t, run.tau[:, k])
            _assert_line(lines[f"{name}:tau_produced:{j}"], run.t, run.tau_produced[:, k])
        assert not np.array_equal(run.q_meas, run.q)  # the figure shows a real difference


def test_measured_figure_shows_the_rows_a_run_has(sensed_recorded) -> None:
    """Drives only (no q_meas): the torque row alone; neither: no figure (ValueError)."""
    from dataclasses import replace

    contents = read_recording(sensed_recorded)
    drives = replace(contents, runs={n: replace(r, q_meas=None, qdot_meas=None)
                                     for n, r in contents.runs.items()})  # fmt: skip
    assert set(_lines(measured_vs_true(drives))) == {
        f"pd:{s}:{j}" for s in ("tau", "tau_produced") for j in (1, 2, 3)
    }
    ideal = replace(drives, runs={n: replace(r, tau_produced=None) for n, r in drives.runs.items()})
    with pytest.raises(ValueError, match="no run has measured signals"):
        measured_vs_true(ideal)
    assert "measured" in figure_names(drives) and "measured" not in figure_names(ideal)


def test_plot_draws_the_measured_figure_only_where_there_are_measured_signals(
    sensed_recorded, recorded, tmp_path, capsys
) -> None:
    out = tmp_path / "sensed"
    assert main(["plot", str(sensed_recorded), "--out", str(out)]) == 0
    assert "wrote 7 figures" in capsys.readouterr().out
    assert sorted(f.name for f in out.iterdir()) == sorted(
        f"{n}.png" for n in [*RECORDING_FIGURES, "measured"]
    )
    ideal = tmp_path / "ideal"
    assert main(["plot", str(recorded), "--out", str(ideal)]) == 0
    assert "measured.png" not in {f.name for f in ideal.iterdir()}
    assert main(["plot", str(recorded), "--out", str(tmp_path / "x"), "--only", "measured"]) == 2
    assert "no run with measured signals" in capsys.readouterr().err
    assert not (tmp_path / "x" / "measured.png").exists()
