"""Command line: `python -m delta_sim run | study | inspect | compare | view | validate | schema`.

User errors never show a traceback; each has a message and a distinct exit code:

    0 success
    1 a run diverged (its results are written, marked incomplete); for `study`: a run failed
      on every attempt (recorded with status failed and its error)
    2 bad command line (argparse)
    3 scenario or study error: missing file, bad YAML, schema, unreachable or singular reference
    4 output folder or file cannot be written
    5 recording cannot be read (missing, not an .rrd, corrupt)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["EXIT_CODES", "main"]

EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_SCENARIO, EXIT_OUTPUT, EXIT_RECORDING = 0, 1, 2, 3, 4, 5
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_DIVERGED: "a run diverged (study: a run failed); its results are written, marked",
    EXIT_USAGE: "bad command line",
    EXIT_SCENARIO: "scenario or study error (missing file, bad YAML, schema, bad reference)",
    EXIT_OUTPUT: "output folder or file cannot be written",
    EXIT_RECORDING: "recording cannot be read",
}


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
    view = sub.add_parser("view", help="open a recording in the Rerun viewer (desktop only)")
    view.add_argument("recording", type=Path)
    validate = sub.add_parser("validate", help="check scenario and study files without running")
    validate.add_argument("scenarios", type=Path, nargs="+")
    schema = sub.add_parser("schema", help="print the JSON Schema of scenario files (for editors)")
    schema.add_argument("--study", action="store_true", help="the schema of study files instead")
    return parser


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
    from delta_sim.report import metrics_table
    from delta_sim.runner import OutputError, run_scenario
    from delta_sim.scenario import ScenarioError, load_scenario, parse_scenario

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
            scenario, args.out, str(args.scenario), None if not args.no_progress else False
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
    if args.view:
        from delta_sim.recording import open_viewer

        open_viewer(outcome.rrd_path)
    return EXIT_OK if outcome.complete else EXIT_DIVERGED


def _recomputed(path: Path):
    from delta_sim.metrics import metrics_of
    from delta_sim.recording import read_recording

    contents = read_recording(path)
    return contents, [metrics_of(signals).to_dict() for signals in contents.runs.values()]


def _cmd_inspect(args: argparse.Namespace) -> int:
    from delta_sim.recording import RecordingError
    from delta_sim.report import metrics_table

    try:
        contents, runs = _recomputed(args.recording)
    except RecordingError as exc:
        return _error(str(exc), EXIT_RECORDING)
    if not args.no_scenario:
        print("scenario:")
        print(json.dumps(contents.scenario, indent=2))
    print("metrics recomputed from the recorded signals:")
    print(metrics_table(runs, _references(contents.scenario)))
    stored = contents.metrics.get("runs", []) if isinstance(contents.metrics, dict) else []
    if stored == runs:
        print("(equal to the metrics written when the scenario ran)")
    else:
        print(
            "delta_sim: warning: the recomputed metrics differ from the stored ones",
            file=sys.stderr,
        )
    if not getattr(contents, "complete", True):
        missing = ", ".join(getattr(contents, "missing", ())) or "unknown"
        print(
            f"delta_sim: warning: the recording is incomplete; missing runs: {missing}",
            file=sys.stderr,
        )
    return EXIT_OK


def _cmd_compare(args: argparse.Namespace) -> int:
    from delta_sim.recording import RecordingError
    from delta_sim.report import comparison_table

    files = {}
    for path in args.recordings:
        try:
            files[str(path)] = _recomputed(path)[1]
        except RecordingError as exc:
            return _error(str(exc), EXIT_RECORDING)
    print(comparison_table(files))
    return EXIT_OK


def _cmd_view(args: argparse.Namespace) -> int:
    from delta_sim.recording import open_viewer

    if not args.recording.is_file():
        return _error(f"{args.recording}: no such recording", EXIT_RECORDING)
    open_viewer(args.recording)
    return EXIT_OK


def _cmd_study(args: argparse.Namespace) -> int:
    from delta_sim.executors import make_executor
    from delta_sim.runner import OutputError
    from delta_sim.scenario import ScenarioError
    from delta_sim.study import load_study
    from delta_sim.study_report import format_summary
    from delta_sim.study_runner import record_runs, run_study
    from delta_sim.study_tasks import Interrupted

    which = [w.strip() for w in (args.record or "").split(",") if w.strip()]
    bad = [w for w in which if w not in ("best", "worst", "median")]
    if bad:
        return _error(f"--record takes best, worst, median; got {', '.join(bad)}", EXIT_USAGE)
    if args.workers is not None and args.workers < 1:
        return _error("--workers must be at least 1", EXIT_USAGE)
    try:
        study = load_study(args.study)
    except ScenarioError as exc:
        return _error(str(exc), EXIT_SCENARIO)
    try:
        executor = make_executor(args.scheduler, args.workers)
    except (OSError, TimeoutError, ImportError) as exc:
        return _error(f"cannot reach the Dask scheduler {args.scheduler}: {exc}", EXIT_USAGE)
    try:
        outcome = run_study(
            study, args.out, executor, None if not args.no_progress else False, args.runs_per_task
        )
        paths = record_runs(study, outcome.rows, which, args.out) if which else []
    except Interrupted as exc:
        return _error(str(exc), 130)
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


def _cmd_validate(args: argparse.Namespace) -> int:
    from delta_sim.scenario import ScenarioError, load_scenario
    from delta_sim.study import is_study, load_study, read_yaml

    code = EXIT_OK
    for path in args.scenarios:
        try:
            if is_study(read_yaml(path)):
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
    from delta_sim.scenario import Scenario
    from delta_sim.study import StudyFile

    print(json.dumps((StudyFile if args.study else Scenario).model_json_schema(), indent=2))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {
        "run": _cmd_run,
        "study": _cmd_study,
        "inspect": _cmd_inspect,
        "compare": _cmd_compare,
        "view": _cmd_view,
        "validate": _cmd_validate,
        "schema": _cmd_schema,
    }
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        return _error("interrupted", 130)
    except BrokenPipeError:
        # The reader of our output went away (e.g. `| head`): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
