"""Command line: `python -m delta_sim run | study | inspect | compare | plot | view | validate |
schema | workspace`.

User errors never show a traceback; each has a message and a distinct exit code:

    0 success
    1 a run diverged (its results are written, marked incomplete); for `study`: a run failed
      on every attempt (recorded with status failed and its error)
    2 bad command line (argparse)
    3 scenario or study error: missing file, bad YAML, schema, unreachable or singular reference
    4 output folder or file cannot be written
    5 recording cannot be read (missing, a folder or pipe, not an .rrd, corrupt, damaged)
    130 interrupted (SIGINT), 143 terminated (SIGTERM): see delta_sim.runtime.interrupts
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    from tqdm import tqdm

    from delta_sim.workspace.output import WorkspaceSource
    from delta_sim.workspace.spec import WorkspaceSpec

T = TypeVar("T")

__all__ = ["EXIT_CODES", "main", "script"]

EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_SCENARIO, EXIT_OUTPUT, EXIT_RECORDING = 0, 1, 2, 3, 4, 5
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_DIVERGED: "a run diverged (study: a run failed); its results are written, marked",
    EXIT_USAGE: "bad command line",
    EXIT_SCENARIO: "scenario or study error (missing file, bad YAML, schema, bad reference)",
    EXIT_OUTPUT: "output folder or file cannot be written",
    EXIT_RECORDING: "recording cannot be read or is damaged",
    130: "interrupted (SIGINT)",
    143: "terminated (SIGTERM)",
}


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (argparse reports the ValueError's message)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m delta_sim",
        description="MuJoCo testbed for the 3-RRPaR robot: run scenarios, inspect recordings.",
        epilog="exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run every controller of a scenario file")
    run.add_argument("scenario", type=Path, help="scenario YAML file")
    run.add_argument("--out", type=Path, default=Path("runs"), help="output folder (default runs/)")
    run.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    run.add_argument("--view", action="store_true", help="open the recording in the Rerun viewer")
    run.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    run.add_argument(
        "--threads",
        type=_positive_int,
        help="physics threads (default: one per core, at most one per run; the numbers do not "
        "depend on it; 1 can be faster on a machine busy with other work)",
    )
    run.add_argument(
        "--plot", action="store_true", help="render the figures (png) into OUT/<scenario>_figures/"
    )
    study = sub.add_parser(
        "study", help="run a study file: a grid sweep, a Monte Carlo or gain tuning"
    )
    study.add_argument("study", type=Path, help="study YAML file (studies/)")
    study.add_argument(
        "--out", type=Path, default=Path("runs"), help="output folder (default runs/)"
    )
    study.add_argument(
        "--scheduler", help="Dask scheduler address (tcp://HOST:8786); default: local processes"
    )
    study.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    study.add_argument("--runs-per-task", type=int, help="runs per task (default: the study's)")
    study.add_argument(
        "--record",
        help="write Rerun recordings of chosen runs per controller, e.g. best,worst,median",
    )
    study.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    inspect = sub.add_parser("inspect", help="print a recording's scenario and metrics (headless)")
    inspect.add_argument("recording", type=Path)
    inspect.add_argument("--no-scenario", action="store_true", help="metrics only")
    compare = sub.add_parser("compare", help="print the runs of several recordings side by side")
    compare.add_argument("recordings", type=Path, nargs="+")
    plot = sub.add_parser(
        "plot", help="render the paper's figures from a recording (matplotlib, headless)"
    )
    plot.add_argument("recording", type=Path)
    plot.add_argument(
        "--out", type=Path, help="output folder (default: <recording>_figures/ beside the file)"
    )
    plot.add_argument("--format", choices=("png", "pdf", "svg"), default="png")
    plot.add_argument(
        "--only",
        nargs="+",
        metavar="FIGURE",
        help="fig7 fig8 fig9 fig9_all_joints path3d iae (default: all)",
    )
    plot.add_argument("--dpi", type=float, help="resolution of png files (default 150)")
    view = sub.add_parser("view", help="open a recording in the Rerun viewer (desktop only)")
    view.add_argument("recording", type=Path)
    validate = sub.add_parser("validate", help="check scenario and study files without running")
    validate.add_argument("scenarios", type=Path, nargs="+")
    schema = sub.add_parser("schema", help="print the JSON Schema of scenario files (for editors)")
    schema.add_argument(
        "--study", action="store_true", help="the schema of study and suite files instead"
    )
    _workspace_parser(sub)
    return parser


def _workspace_parser(sub: argparse._SubParsersAction) -> None:
    ws = sub.add_parser(
        "workspace",
        help="workspace, singularity, dexterity and force-capability analysis of the robot",
        description="Reachable and usable workspace on a 3D grid, singularity loci, condition "
        "number, force and acceleration capability, and the reference trajectory's margins; "
        "writes DIR/workspace.json, PNG slices and DIR/workspace.rrd. Lengths in m, angles of "
        "--phi in degrees, other angles in rad.",
    )
    ws.add_argument(
        "source",
        type=Path,
        nargs="?",
        help="scenario file (its plant.robot, torque limit, payload, branch, margin and "
        "reference) or robot file (geometry/masses keys); default: the paper's robot, Eq. 37",
    )
    ws.add_argument(
        "--out", type=Path, default=Path("runs/workspace"), help="output folder (runs/workspace)"
    )
    ws.add_argument(
        "--grid",
        type=int,
        nargs=3,
        metavar=("NX", "NY", "NZ"),
        default=[100, 100, 50],
        help="grid points per axis (default 100 100 50; the convergence grid has half)",
    )
    ws.add_argument(
        "--compare", choices=["symmetric"], help="add the same robot with phi = 0, 120, 240 deg"
    )
    ws.add_argument("--phi", type=float, nargs=3, metavar="DEG", help="limb angles (degrees)")
    for name in ("r", "a", "b", "h"):
        ws.add_argument(f"--{name}", type=float, help=f"geometry {name} of Table I (m)")
    ws.add_argument("--branch", choices=["out", "in"], help="IK branch of every limb")
    ws.add_argument(
        "--margin", type=float, help="smallest singularity measure of a usable point (0.1)"
    )
    ws.add_argument(
        "--joint-limits",
        type=float,
        nargs=2,
        metavar=("LOW", "HIGH"),
        help="limits of every actuated angle q1i (rad)",
    )
    ws.add_argument("--torque-limit", type=float, help="actuator torque limit (N.m)")
    ws.add_argument("--payload", type=float, help="payload on the platform (kg)")
    ws.add_argument(
        "--point",
        type=float,
        nargs=3,
        action="append",
        default=[],
        metavar=("X", "Y", "Z"),
        help="also report the measures and singularity distances at this point (m); repeatable",
    )
    ws.add_argument("--no-recording", action="store_true", help="skip workspace.rrd")
    ws.add_argument("--no-progress", action="store_true", help="never show a progress bar")


def _error(message: str, code: int) -> int:
    print(f"delta_sim: error: {message}", file=sys.stderr)
    return code


def _references(scenario_dict: dict) -> dict[str, list[float]]:
    return {
        c["name"]: c["reference_iae_rad"]
        for c in scenario_dict.get("controllers", [])
        if c.get("reference_iae_rad")
    }


def _cmd_run(args: argparse.Namespace) -> int:
    from delta_sim.experiment.report import metrics_table
    from delta_sim.experiment.runner import OutputError, run_scenario
    from delta_sim.experiment.scenario import ScenarioError, load_scenario, parse_scenario

    try:
        scenario = load_scenario(args.scenario)
        if args.duration is not None:
            data = scenario.model_dump()
            data["duration"] = args.duration
            scenario = parse_scenario(data, f"{args.scenario} (--duration {args.duration})")
    except ScenarioError as exc:
        return _error(str(exc), EXIT_SCENARIO)
    try:
        outcome = run_scenario(
            scenario,
            args.out,
            str(args.scenario),
            None if not args.no_progress else False,
            nthread=args.threads,
        )
    except OutputError as exc:
        return _error(str(exc), EXIT_OUTPUT)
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
        from delta_sim.recording import open_viewer

        open_viewer(outcome.rrd_path)
    return EXIT_OK if outcome.complete else EXIT_DIVERGED


def _recomputed(path: Path):
    from delta_sim.recording import read_recording
    from delta_sim.sim.metrics import metrics_of

    contents = read_recording(path)
    return contents, [metrics_of(signals).to_dict() for signals in contents.runs.values()]


def _damaged(contents) -> str | None:
    """The error for a recording read only in part, or None when it is whole."""
    if not contents.runs:
        return f"nothing recoverable in {contents.path}: {contents.damage()}"
    if contents.missing:
        return f"{contents.path} is damaged, partly recovered: {contents.damage()}"
    return None


def _cmd_inspect(args: argparse.Namespace) -> int:
    from delta_sim.experiment.report import metrics_table
    from delta_sim.recording import RecordingError

    try:
        contents, runs = _recomputed(args.recording)
    except RecordingError as exc:
        return _error(str(exc), EXIT_RECORDING)
    damage = _damaged(contents)
    if not contents.runs:
        return _error(str(damage), EXIT_RECORDING)
    if not args.no_scenario:
        print("scenario:")
        print(json.dumps(contents.scenario, indent=2))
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
    if damage is not None:
        return _error(damage, EXIT_RECORDING)
    if not contents.complete:
        print(
            "delta_sim: warning: the recording has no footer (cut short or its writer never "
            "closed); every run was recovered",
            file=sys.stderr,
        )
    return EXIT_OK


def _cmd_compare(args: argparse.Namespace) -> int:
    from delta_sim.experiment.report import comparison_table
    from delta_sim.recording import RecordingError

    files = {}
    damaged = []
    for path in args.recordings:
        try:
            contents, runs = _recomputed(path)
        except RecordingError as exc:
            return _error(str(exc), EXIT_RECORDING)
        damage = _damaged(contents)
        if not contents.runs:
            return _error(str(damage), EXIT_RECORDING)
        if damage is not None:
            damaged.append(damage)
        files[str(path)] = runs
    print(comparison_table(files))
    for damage in damaged:
        _error(damage, EXIT_RECORDING)
    return EXIT_RECORDING if damaged else EXIT_OK


def _plot(
    recording: Path, out: Path, fmt: str, only: Sequence[str] | None, dpi: float | None
) -> int:
    from delta_sim.recording import RecordingError, read_recording
    from delta_sim.recording.figures import render_recording

    try:
        contents = read_recording(recording)
    except RecordingError as exc:
        return _error(str(exc), EXIT_RECORDING)
    damage = _damaged(contents)
    if not contents.runs:
        return _error(str(damage), EXIT_RECORDING)
    try:
        paths = render_recording(contents, out, fmt, only, dpi)  # type: ignore[arg-type]
    except ValueError as exc:
        return _error(str(exc), EXIT_USAGE)
    except OSError as exc:
        return _error(f"cannot write the figures to {out}: {exc}", EXIT_OUTPUT)
    print(f"wrote {len(paths)} figures to {out}: {', '.join(p.name for p in paths)}")
    if damage is not None:  # the figures show the recovered runs only
        print(f"delta_sim: warning: {damage}", file=sys.stderr)
    elif not contents.complete:
        print(
            "delta_sim: warning: the recording has no footer (cut short or its writer never "
            "closed); every run was recovered",
            file=sys.stderr,
        )
    return EXIT_OK


def _cmd_plot(args: argparse.Namespace) -> int:
    out = (
        args.out
        if args.out is not None
        else args.recording.with_name(f"{args.recording.stem}_figures")
    )
    return _plot(args.recording, out, args.format, args.only, args.dpi)


def _cmd_view(args: argparse.Namespace) -> int:
    from delta_sim.recording import RecordingError, open_viewer
    from delta_sim.recording.reader import check_recording_path

    try:
        check_recording_path(args.recording)
    except RecordingError as exc:
        return _error(str(exc), EXIT_RECORDING)
    open_viewer(args.recording)
    return EXIT_OK


def _cmd_study(args: argparse.Namespace) -> int:
    from delta_sim.experiment.runner import OutputError
    from delta_sim.experiment.scenario import ScenarioError
    from delta_sim.study.executors import make_executor
    from delta_sim.study.report import format_summary
    from delta_sim.study.runner import record_runs, run_study
    from delta_sim.study.spec import is_suite, load_study, read_yaml
    from delta_sim.study.tasks import Interrupted

    which = [w.strip() for w in (args.record or "").split(",") if w.strip()]
    bad = [w for w in which if w not in ("best", "worst", "median")]
    if bad:
        return _error(f"--record takes best, worst, median; got {', '.join(bad)}", EXIT_USAGE)
    if args.workers is not None and args.workers < 1:
        return _error("--workers must be at least 1", EXIT_USAGE)
    try:
        if is_suite(read_yaml(args.study)):
            return _cmd_suite(args)
        study = load_study(args.study)
    except ScenarioError as exc:
        return _error(str(exc), EXIT_SCENARIO)
    try:
        executor = make_executor(args.scheduler, args.workers)
    except (OSError, TimeoutError, ImportError) as exc:
        return _error(f"cannot reach the Dask scheduler {args.scheduler}: {exc}", EXIT_USAGE)
    from delta_sim.runtime import interrupts

    # The study handles an interrupt itself: finished rows are kept and it says how to resume.
    with interrupts.raising() as caught:
        try:
            outcome = run_study(
                study,
                args.out,
                executor,
                None if not args.no_progress else False,
                args.runs_per_task,
            )
            paths = record_runs(study, outcome.rows, which, args.out) if which else []
        except Interrupted as exc:
            return _error(str(exc), caught.exit_code)
        except KeyboardInterrupt:  # outside the runs (journal, summary, recordings)
            return _error(
                f"interrupted; finished runs are kept in {args.out}: rerun the same command "
                "(same --out) to resume",
                caught.exit_code,
            )
        except OutputError as exc:
            return _error(str(exc), EXIT_OUTPUT)
    print(format_summary(outcome.summary))
    print(f"wrote {outcome.parquet_path} and {outcome.summary_path}")
    for path in paths:
        print(f"wrote {path}")
    failed = outcome.summary["status"]["failed"]
    if failed:
        print(f"delta_sim: {failed} runs failed (see the error column)", file=sys.stderr)
    return EXIT_DIVERGED if failed else EXIT_OK


def _cmd_suite(args: argparse.Namespace) -> int:
    """`study` on a suite file: its studies in turn, then its report (delta_sim.study.suite)."""
    from delta_sim.experiment.runner import OutputError
    from delta_sim.study.executors import make_executor
    from delta_sim.study.spec import load_suite
    from delta_sim.study.suite import format_suite, run_suite
    from delta_sim.study.tasks import Interrupted

    if args.record:
        return _error("--record is for a single study, not a suite", EXIT_USAGE)
    suite = load_suite(args.study)
    try:
        outcome = run_suite(
            suite,
            args.out,
            lambda: make_executor(args.scheduler, args.workers),
            None if not args.no_progress else False,
            args.runs_per_task,
        )
    except (OSError, TimeoutError, ImportError) as exc:
        return _error(f"cannot run the suite: {exc}", EXIT_USAGE)
    except Interrupted as exc:
        return _error(str(exc), 130)
    except OutputError as exc:
        return _error(str(exc), EXIT_OUTPUT)
    print(format_suite(outcome))
    for o in outcome.outcomes:
        print(f"wrote {o.parquet_path} and {o.summary_path}")
    if outcome.parquet_path is not None:
        print(f"wrote {outcome.parquet_path} and {outcome.summary_path}")
    failed = sum(o.summary["status"]["failed"] for o in outcome.outcomes)
    if failed:
        print(f"delta_sim: {failed} runs failed (see the error column)", file=sys.stderr)
    return EXIT_DIVERGED if failed else EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    from delta_sim.experiment.scenario import ScenarioError, load_scenario
    from delta_sim.study.spec import is_study, is_suite, load_study, load_suite, read_yaml

    code = EXIT_OK
    for path in args.scenarios:
        try:
            if is_suite(data := read_yaml(path)):
                suite = load_suite(path)
                print(f"{path}: ok (suite {suite.name}, {len(suite.studies)} studies)")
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
                continue
            scenario = load_scenario(path)
            print(f"{path}: ok ({scenario.name}, {len(scenario.controllers)} runs)")
        except ScenarioError as exc:
            print(f"delta_sim: error: {exc}", file=sys.stderr)
            code = EXIT_SCENARIO
    return code


def _cmd_schema(args: argparse.Namespace) -> int:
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


def _workspace_specs(args: argparse.Namespace) -> tuple[WorkspaceSource, list[WorkspaceSpec]]:
    import math
    from dataclasses import replace

    from delta_sim.model.params import PAPER_PARAMS
    from delta_sim.workspace.output import load_source
    from delta_sim.workspace.spec import WorkspaceSpec, symmetric

    source = load_source(args.source)
    lengths = {k: getattr(args, k) for k in ("r", "a", "b", "h") if getattr(args, k) is not None}
    if args.phi is not None:
        lengths["phi"] = tuple(math.radians(v) for v in args.phi)
    geometry = replace(source.params.geometry, **lengths)
    spec = WorkspaceSpec(
        params=replace(source.params, geometry=geometry),
        branch=args.branch or source.branch,
        torque_limit=source.torque_limit if args.torque_limit is None else args.torque_limit,
        payload=source.payload if args.payload is None else args.payload,
        margin=source.margin if args.margin is None else args.margin,
        joint_limits=None if args.joint_limits is None else tuple(args.joint_limits),
        name="paper" if geometry == PAPER_PARAMS.geometry else "robot",
    )
    specs = [spec] + ([symmetric(spec)] if args.compare == "symmetric" else [])
    return source, specs


def _ticking(items: Iterable[T], bar: tqdm) -> Iterator[T]:
    """Yield items, advancing the progress bar after each."""
    for item in items:
        yield item
        bar.update()


def _cmd_workspace(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from delta_sim import __version__
    from delta_sim.experiment.scenario import ScenarioError
    from delta_sim.workspace.analysis import analyse
    from delta_sim.workspace.output import (
        reference_times,
        summary_text,
        with_reference,
        write_outputs,
    )

    if min(args.grid) < 4:
        return _error(f"--grid needs at least 4 points per axis, got {args.grid}", EXIT_USAGE)
    try:
        source, specs = _workspace_specs(args)
    except ScenarioError as exc:
        return _error(str(exc), EXIT_SCENARIO)
    except ValueError as exc:
        return _error(f"bad robot or conditions: {exc}", EXIT_SCENARIO)
    times = reference_times(source.duration)
    analyses = []
    for spec in specs:
        bar = tqdm(
            desc=f"{spec.name} grid",
            unit="slab",
            disable=True if args.no_progress else None,
            leave=False,
            total=args.grid[0],
        )
        with bar:
            analysis = analyse(spec, args.grid, progress=partial(_ticking, bar=bar))
        analysis, warning = with_reference(analysis, source.reference, times)
        if warning:
            print(
                f"delta_sim: warning: {spec.name}: {warning}; no trajectory report", file=sys.stderr
            )
        analyses.append(analysis)
    header = {
        "delta_sim_version": __version__,
        "source": source.description,
        "reference_samples": len(times),
    }
    try:
        written = write_outputs(
            analyses, args.out, header, source.reference(times).p, not args.no_recording, args.point
        )
    except OSError as exc:
        return _error(f"cannot write to {args.out}: {exc}", EXIT_OUTPUT)
    print(summary_text(analyses, args.point))
    print("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK


def script() -> int:
    """The `delta-sim` console script: main() with interrupts handled as by `python -m`."""
    from delta_sim.runtime import interrupts

    interrupts.install()
    return main()


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {
        "run": _cmd_run,
        "study": _cmd_study,
        "inspect": _cmd_inspect,
        "compare": _cmd_compare,
        "plot": _cmd_plot,
        "view": _cmd_view,
        "validate": _cmd_validate,
        "schema": _cmd_schema,
        "workspace": _cmd_workspace,
    }
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        return _error("interrupted (SIGINT); earlier results are unchanged", 130)
    except BrokenPipeError:
        # The reader of our output went away (e.g. `| head`): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
