"""The `study` command: a study file (grid, Monte Carlo or tuning) or a suite of them.

Runs on this machine's processes or a Dask cluster (delta_sim.study.executors), keeps finished
runs when interrupted so that the same command resumes, and optionally records chosen runs
(--record best,worst,median). Imports what it uses when it runs, so that `--help` stays fast.
"""

from __future__ import annotations

import argparse
import sys

from delta_sim.cli.exits import (
    EXIT_DIVERGED,
    EXIT_OK,
    EXIT_OUTPUT,
    EXIT_SCENARIO,
    EXIT_USAGE,
    error,
    warn,
)

__all__ = ["cmd_study"]


def cmd_study(args: argparse.Namespace) -> int:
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
        return error(f"--record takes best, worst, median; got {', '.join(bad)}", EXIT_USAGE)
    if args.workers is not None and args.workers < 1:
        return error("--workers must be at least 1", EXIT_USAGE)
    if args.scheduler is not None:
        problem = _bad_scheduler(args.scheduler)
        if problem:
            return error(f"--scheduler {args.scheduler}: {problem}", EXIT_USAGE)
    try:
        if is_suite(read_yaml(args.study)):
            return _cmd_suite(args)
        study = load_study(args.study)
    except ScenarioError as exc:
        return error(str(exc), EXIT_SCENARIO)
    for message in study.warnings:
        warn(message)
    try:
        executor = make_executor(args.scheduler, args.workers)
    except (OSError, TimeoutError, ImportError) as exc:
        return error(f"cannot reach the Dask scheduler {args.scheduler}: {exc}", EXIT_USAGE)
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
                restart=args.restart,
            )
            paths = record_runs(study, outcome.rows, which, args.out) if which else []
        except Interrupted as exc:
            return error(str(exc), caught.exit_code)
        except KeyboardInterrupt:  # outside the runs (journal, summary, recordings)
            return error(
                f"interrupted; finished runs are kept in {args.out}: rerun the same command "
                "(same --out) to resume",
                caught.exit_code,
            )
        except OutputError as exc:
            return error(str(exc), EXIT_OUTPUT)
        except ScenarioError as exc:  # a journal that cannot be resumed (StudyError)
            return error(str(exc), EXIT_SCENARIO)
    print(format_summary(outcome.summary))
    print(f"wrote {outcome.parquet_path} and {outcome.summary_path}")
    for path in paths:
        print(f"wrote {path}")
    failed = outcome.summary["status"]["failed"]
    if failed:
        print(f"delta_sim: {failed} runs failed (see the error column)", file=sys.stderr)
    return EXIT_DIVERGED if failed else EXIT_OK


def _bad_scheduler(address: str) -> str | None:
    """Why address is no Dask scheduler address (None if it looks like one), before any
    connection is tried."""
    try:
        from distributed.comm.addressing import parse_address, parse_host_port
    except ImportError:
        return "a Dask cluster needs the `cluster` extra (pip install 'delta_sim[cluster]')"
    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
    except (ValueError, TypeError) as exc:
        return f"not a scheduler address such as tcp://HOST:8786 ({exc})"
    return None


def _cmd_suite(args: argparse.Namespace) -> int:
    """`study` on a suite file: its studies in turn, then its report (delta_sim.study.suite)."""
    from delta_sim.experiment.runner import OutputError
    from delta_sim.experiment.scenario import ScenarioError
    from delta_sim.study.executors import make_executor
    from delta_sim.study.spec import load_suite
    from delta_sim.study.suite import format_suite, run_suite
    from delta_sim.study.tasks import Interrupted

    if args.record:
        return error("--record is for a single study, not a suite", EXIT_USAGE)
    suite = load_suite(args.study)
    for study in suite.studies:
        for message in study.warnings:
            warn(message)
    try:
        outcome = run_suite(
            suite,
            args.out,
            lambda: make_executor(args.scheduler, args.workers),
            None if not args.no_progress else False,
            args.runs_per_task,
            restart=args.restart,
        )
    except OutputError as exc:
        return error(str(exc), EXIT_OUTPUT)
    except ScenarioError as exc:  # a journal that cannot be resumed (StudyError)
        return error(str(exc), EXIT_SCENARIO)
    except (OSError, TimeoutError, ImportError) as exc:
        return error(f"cannot run the suite: {exc}", EXIT_USAGE)
    except Interrupted as exc:
        return error(str(exc), 130)
    print(format_suite(outcome))
    for o in outcome.outcomes:
        print(f"wrote {o.parquet_path} and {o.summary_path}")
    if outcome.parquet_path is not None:
        print(f"wrote {outcome.parquet_path} and {outcome.summary_path}")
    failed = sum(o.summary["status"]["failed"] for o in outcome.outcomes)
    if failed:
        print(f"delta_sim: {failed} runs failed (see the error column)", file=sys.stderr)
    return EXIT_DIVERGED if failed else EXIT_OK
