"""The commands on one scenario or recording: `run`, `inspect`, `compare`, `plot` (also of a
study's output), `view`, `validate` and `schema`.

Each is a function of the parsed arguments that returns its exit code (delta_sim.cli.exits) and
imports what it uses when it runs, so that `--help` stays fast. `run --plot` and `plot` share
the rendering of the figures; `inspect`, `compare` and `plot` report a damaged recording alike.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delta_sim.cli.exits import (
    EXIT_DIVERGED,
    EXIT_OK,
    EXIT_OUTPUT,
    EXIT_RECORDING,
    EXIT_SCENARIO,
    EXIT_USAGE,
    error,
    warn,
)

if TYPE_CHECKING:
    from delta_sim.recording import RecordingContents

__all__ = [
    "cmd_compare",
    "cmd_inspect",
    "cmd_plot",
    "cmd_run",
    "cmd_schema",
    "cmd_validate",
    "cmd_view",
]

NO_FOOTER = (
    "delta_sim: warning: the recording has no footer (cut short or its writer never closed); "
    "every run was recovered"
)


def _references(scenario_dict: dict[str, Any]) -> dict[str, list[float]]:
    return {
        c["name"]: c["reference_iae_rad"]
        for c in scenario_dict.get("controllers", [])
        if c.get("reference_iae_rad")
    }


def cmd_run(args: argparse.Namespace) -> int:
    from delta_sim.experiment.report import metrics_table
    from delta_sim.experiment.runner import OutputError, run_scenario
    from delta_sim.experiment.scenario import ScenarioError, load_scenario, parse_scenario
    from delta_sim.recording.viewer import has_display

    if args.view and not has_display():  # said before the run, not after it
        return error(
            "--view needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set): run without "
            "it, then `python -m delta_sim view --web FILE.rrd` (a browser) or "
            "`python -m delta_sim plot FILE.rrd` (the figures)",
            EXIT_USAGE,
        )

    try:
        scenario = load_scenario(args.scenario)
        if args.duration is not None:
            data = scenario.model_dump()
            data["duration"] = args.duration
            scenario = parse_scenario(data, f"{args.scenario} (--duration {args.duration})")
    except ScenarioError as exc:
        return error(str(exc), EXIT_SCENARIO)
    try:
        outcome = run_scenario(
            scenario,
            args.out,
            str(args.scenario),
            None if not args.no_progress else False,
            nthread=args.threads,
        )
    except OutputError as exc:
        return error(str(exc), EXIT_OUTPUT)
    runs = [m.to_dict() for m in outcome.metrics]
    print(f"scenario {scenario.name}: {scenario.description.strip()}".rstrip(": "))
    print(metrics_table(runs, _references(scenario.resolved())))
    print(f"wrote {outcome.rrd_path} and {outcome.metrics_path}")
    for m in outcome.metrics:
        if not m.complete:
            print(f"delta_sim: run incomplete: {m.message}", file=sys.stderr)
    if args.plot:
        code = _plot(outcome.rrd_path, args.out / f"{scenario.name}_figures", "png", None, None)
        if code != EXIT_OK:
            return code
    if args.view:
        from delta_sim.recording.viewer import ViewerError, open_viewer

        try:
            open_viewer(outcome.rrd_path)
        except ViewerError as exc:
            return error(str(exc), EXIT_USAGE)
    return EXIT_OK if outcome.complete else EXIT_DIVERGED


def _recomputed(path: Path) -> tuple[RecordingContents, list[dict[str, Any]]]:
    from delta_sim.experiment.scenario import cycle_spec_of
    from delta_sim.recording import read_recording
    from delta_sim.sim.metrics import metrics_of

    contents = read_recording(path)
    cycle = cycle_spec_of(contents.scenario)
    return contents, [metrics_of(s, cycle).to_dict() for s in contents.runs.values()]


def _damaged(contents: RecordingContents) -> str | None:
    """The error for a recording read only in part, or None when it is whole."""
    if not contents.runs:
        return f"nothing recoverable in {contents.path}: {contents.damage()}"
    if contents.missing:
        return f"{contents.path} is damaged, partly recovered: {contents.damage()}"
    return None


def _scenario_summary(scenario: Any) -> str:
    """One line: the scenario's name, duration, rates and runs (the JSON is behind --scenario)."""
    if not isinstance(scenario, dict):
        return "scenario: not recorded"
    runs = [c.get("name", "?") for c in scenario.get("controllers", []) if isinstance(c, dict)]
    plant = scenario.get("plant", {}) if isinstance(scenario.get("plant"), dict) else {}
    return (
        f"scenario {scenario.get('name', '?')}: {scenario.get('duration', '?')} s, "
        f"control {scenario.get('control_rate', '?')} Hz, plant {plant.get('fidelity', '?')}, "
        f"runs {', '.join(runs) or '-'} (--scenario prints it in full)"
    )


def cmd_inspect(args: argparse.Namespace) -> int:
    from delta_sim.experiment.report import metrics_table
    from delta_sim.recording import RecordingError

    try:
        contents, runs = _recomputed(args.recording)
    except RecordingError as exc:
        return error(str(exc), EXIT_RECORDING)
    damage = _damaged(contents)
    if not contents.runs:
        return error(str(damage), EXIT_RECORDING)
    if not args.no_scenario:
        print(_scenario_summary(contents.scenario))
    print("metrics recomputed from the recorded signals:")
    print(metrics_table(runs, _references(contents.scenario)))
    stored = contents.metrics.get("runs", []) if isinstance(contents.metrics, dict) else []
    if stored == runs:
        print("(equal to the metrics written when the scenario ran)")
    elif damage is None:
        print(
            "delta_sim: warning: the recomputed metrics differ from the stored ones",
            file=sys.stderr,
        )
    if args.scenario:
        print("scenario as run:")
        print(json.dumps(contents.scenario, indent=2))
    if damage is not None:
        return error(damage, EXIT_RECORDING)
    if not contents.complete:
        print(NO_FOOTER, file=sys.stderr)
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from delta_sim.experiment.report import comparison_table
    from delta_sim.recording import RecordingError

    files = {}
    damaged = []
    for path in args.recordings:
        try:
            contents, runs = _recomputed(path)
        except RecordingError as exc:
            return error(str(exc), EXIT_RECORDING)
        damage = _damaged(contents)
        if not contents.runs:
            return error(str(damage), EXIT_RECORDING)
        if damage is not None:
            damaged.append(damage)
        files[str(path)] = runs
    print(comparison_table(files))
    for damage in damaged:
        error(damage, EXIT_RECORDING)
    return EXIT_RECORDING if damaged else EXIT_OK


def _plot(
    recording: Path, out: Path, fmt: str, only: Sequence[str] | None, dpi: float | None
) -> int:
    from delta_sim.recording import RecordingError, read_recording
    from delta_sim.recording.figures import render_recording
    from delta_sim.runtime.atomic import OutputError

    try:
        contents = read_recording(recording)
    except RecordingError as exc:
        return error(str(exc), EXIT_RECORDING)
    damage = _damaged(contents)
    if not contents.runs:
        return error(str(damage), EXIT_RECORDING)
    try:
        paths = render_recording(contents, out, fmt, only, dpi)  # type: ignore[arg-type]
    except ValueError as exc:
        return error(str(exc), EXIT_USAGE)
    except OutputError as exc:  # a figure (named); the earlier figures are unchanged
        return error(str(exc), EXIT_OUTPUT)
    except OSError as exc:  # the folder itself
        return error(f"cannot write the figures to {out}: {exc.strerror or exc}", EXIT_OUTPUT)
    print(f"wrote {len(paths)} figures to {out}: {', '.join(p.name for p in paths)}")
    if damage is not None:  # the figures show the recovered runs only
        print(f"delta_sim: warning: {damage}", file=sys.stderr)
    elif not contents.complete:
        print(NO_FOOTER, file=sys.stderr)
    return EXIT_OK


def _plot_study(
    path: Path, out: Path | None, fmt: str, only: Sequence[str] | None, dpi: float | None
) -> int:
    """The figures of a study's Parquet (into OUT, default <study>_figures/ beside it), or of
    every study in a folder (each into <OUT or the folder>/<study>_figures/)."""
    import matplotlib

    matplotlib.use("Agg")  # Optuna's figures are pyplot's: never a window, also on a desktop
    from delta_sim.runtime.atomic import OutputError
    from delta_sim.study.figures import (
        StudyOutputError,
        find_study_outputs,
        read_study_output,
        render_study,
    )

    try:
        outputs = [
            read_study_output(p) for p in (find_study_outputs(path) if path.is_dir() else [path])
        ]
    except StudyOutputError as exc:
        return error(str(exc), EXIT_RECORDING)
    for study in outputs:
        if path.is_dir():
            folder = (out if out is not None else path) / f"{study.name}_figures"
        else:
            folder = out if out is not None else path.with_name(f"{path.stem}_figures")
        try:
            paths = render_study(study, folder, fmt, only, dpi)
        except ValueError as exc:
            return error(str(exc), EXIT_USAGE)
        except StudyOutputError as exc:
            return error(str(exc), EXIT_RECORDING)
        except OutputError as exc:  # a figure (named); the earlier figures are unchanged
            return error(str(exc), EXIT_OUTPUT)
        except OSError as exc:  # the folder itself
            return error(
                f"cannot write the figures to {folder}: {exc.strerror or exc}", EXIT_OUTPUT
            )
        print(
            f"wrote {len(paths)} figures of study {study.name} to {folder}: "
            f"{', '.join(p.name for p in paths)}"
        )
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    """A recording's figures (the paper's), or a study's (its Parquet or a folder of them)."""
    path: Path = args.recording
    if path.is_dir() or path.suffix.lower() == ".parquet":
        return _plot_study(path, args.out, args.format, args.only, args.dpi)
    out = args.out if args.out is not None else path.with_name(f"{path.stem}_figures")
    return _plot(path, out, args.format, args.only, args.dpi)


def cmd_view(args: argparse.Namespace) -> int:
    """The native viewer (left running; exit 2 at once without a display, saying what to do
    instead), or with --web the web viewer, served until Ctrl-C."""
    from delta_sim.recording import RecordingError
    from delta_sim.recording.reader import check_recording_path
    from delta_sim.recording.viewer import ViewerError, open_viewer

    try:
        check_recording_path(args.recording)
    except RecordingError as exc:
        return error(str(exc), EXIT_RECORDING)
    if args.web:
        return _serve_web(args.recording, args.bind, args.port)
    try:
        open_viewer(args.recording, args.bind)
    except ViewerError as exc:
        return error(str(exc), EXIT_USAGE)
    return EXIT_OK


def _serve_web(path: Path, bind: str, port: int) -> int:
    """Serve path in Rerun's web viewer until Ctrl-C (exit 0) or SIGTERM (143)."""
    from delta_sim.recording.viewer import ViewerError, serve_web
    from delta_sim.runtime import interrupts

    with interrupts.raising() as caught:
        try:
            viewer = serve_web(path, bind, port)
        except ViewerError as exc:
            return error(f"{exc} (is port {port} taken? choose another with --port)", EXIT_USAGE)
        except OSError as exc:
            return error(f"cannot listen on {bind}: {exc.strerror or exc}", EXIT_USAGE)
        try:
            print(f"serving {path} in Rerun's web viewer: open {viewer.url}", flush=True)
            print("(Ctrl-C stops it)", flush=True)
            code = viewer.wait()
        except KeyboardInterrupt:
            viewer.stop()
            print(f"stopped serving {path}", flush=True)
            return caught.exit_code if caught.signum == signal.SIGTERM else EXIT_OK
        viewer.stop()
    return error(f"the Rerun web viewer stopped on its own (exit code {code})", EXIT_USAGE)


def cmd_validate(args: argparse.Namespace) -> int:
    from delta_sim.experiment.scenario import ScenarioError, load_scenario
    from delta_sim.study.spec import is_study, is_suite, load_study, load_suite, read_yaml

    code = EXIT_OK
    for path in args.scenarios:
        try:
            if is_suite(data := read_yaml(path)):
                suite = load_suite(path)
                print(f"{path}: ok (suite {suite.name}, {len(suite.studies)} studies)")
                for message in (m for s in suite.studies for m in s.warnings):
                    warn(message)
                continue
            if is_study(data):
                study = load_study(path)
                spec = study.spec
                size = (
                    f"{study.count()} variants x {len(study.base.controllers)} controllers"
                    if spec.tune is None
                    else f"{spec.tune.trials} trials per group"
                )
                print(f"{path}: ok (study {study.name}, {spec.kind}, {size})")
                for message in study.warnings:
                    warn(message)
                continue
            scenario = load_scenario(path)
            print(f"{path}: ok ({scenario.name}, {len(scenario.controllers)} runs)")
        except ScenarioError as exc:
            print(f"delta_sim: error: {exc}", file=sys.stderr)
            code = EXIT_SCENARIO
    return code


def cmd_schema(args: argparse.Namespace) -> int:
    from pydantic import TypeAdapter

    from delta_sim.experiment.scenario import Scenario
    from delta_sim.study.spec import StudyFile, StudySuite

    schema = (
        TypeAdapter(StudyFile | StudySuite).json_schema()
        if args.study
        else Scenario.model_json_schema()
    )
    print(json.dumps(schema, indent=2))
    return EXIT_OK
