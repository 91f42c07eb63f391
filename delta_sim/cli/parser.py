"""The argparse parser of `python -m delta_sim`: every subcommand with its arguments and flags.

Apart from the commands (delta_sim.cli.commands, study_commands, workspace_commands) so that
what the command line accepts reads in one place; it imports only the standard library (and
the exit codes, for the epilog), which keeps `--help` and a bad command line fast. A bad
command line is one line, like every other error (exit 2). Flags that size what a command
allocates are bounded here: --workers (WORKERS_PER_CORE per core), --runs-per-task (the
study file's own bound) and --dpi.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from delta_sim.cli.exits import EXIT_CODES, EXIT_USAGE

__all__ = ["build_parser"]


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (argparse reports the ValueError's message)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _port(text: str) -> int:
    """argparse type: a TCP port, 1 to 65535."""
    value = _positive_int(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"a port is at most 65535, got {value}")
    return value


def _int_in(low: int, high: int, why: str = "") -> Callable[[str], int]:
    """argparse type: an integer in [low, high]; why says where the upper bound comes from."""

    def parse(text: str) -> int:
        value = _positive_int(text) if low == 1 else int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be between {low} and {high}{why}, got {value}")
        return value

    return parse


def _dpi(text: str) -> float:
    """argparse type of --dpi: a finite resolution in [DPI_MIN, DPI_MAX] (a huge one would
    need gigabytes for one figure)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and DPI_MIN <= value <= DPI_MAX):
        raise argparse.ArgumentTypeError(f"must be between {DPI_MIN} and {DPI_MAX}, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse's parser with its errors as the one line every delta_sim error is."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"delta_sim: error: {message} (see {self.prog} --help)\n")


# Bounds of the flags that size what a command allocates.
DPI_MIN, DPI_MAX = 10, 1200
MAX_RUNS_PER_TASK = 100_000  # the study file's own bound (study.schema)
WORKERS_PER_CORE = 4  # local worker processes per core at most
MAX_WORKERS = WORKERS_PER_CORE * (os.cpu_count() or 1)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (main() dispatches on its `command`)."""
    parser = _Parser(
        prog="python -m delta_sim",
        description="MuJoCo testbed for the 3-RRPaR robot: run scenarios, inspect recordings.",
        epilog="exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run every controller of a scenario file")
    run.add_argument("scenario", type=Path, help="scenario YAML file")
    run.add_argument("--out", type=Path, default=Path("runs"), help="output folder (default runs/)")
    run.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    run.add_argument(
        "--view",
        action="store_true",
        help="open the recording in the Rerun viewer (needs a display; else see `view --web`)",
    )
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
    ident = sub.add_parser(
        "identify",
        help="identify a scenario's plant: excitation, least squares, identified.yaml",
    )
    ident.add_argument(
        "scenario", type=Path, help="scenario YAML file (its plant, sensing, actuation)"
    )
    ident.add_argument("--out", type=Path, default=Path("runs/identified"), help="output folder")
    ident.add_argument("--seed", type=int, default=0, help="seed of the excitation's optimisation")
    ident.add_argument(
        "--exact",
        action="store_true",
        help="use the plant's own q, qdot, qddot (ideal sensors: the test of the method)",
    )
    ident.add_argument(
        "--compare",
        action="store_true",
        help="then run the scenario's controller entries on the paper's, identified and true model",
    )
    ident.add_argument(
        "--plants",
        type=_positive_int,
        help="instead: N random plants (payload, friction, armature, masses), each identified "
        "and compared as --compare does; writes OUT/plants.json",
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
    study.add_argument(
        "--workers",
        type=_int_in(1, MAX_WORKERS, f" ({WORKERS_PER_CORE} per core)"),
        help="local worker processes (default: one per core)",
    )
    study.add_argument(
        "--runs-per-task",
        type=_int_in(1, MAX_RUNS_PER_TASK),
        help="runs per task (default: the study's)",
    )
    study.add_argument(
        "--record",
        help="write Rerun recordings of chosen runs per controller, e.g. best,worst,median",
    )
    study.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    study.add_argument(
        "--restart",
        action="store_true",
        help="discard the journals in OUT of this study (finished runs, Optuna trials) and "
        "start afresh, e.g. after the study file changed",
    )
    inspect = sub.add_parser("inspect", help="print a recording's metrics and scenario (headless)")
    inspect.add_argument("recording", type=Path)
    shown = inspect.add_mutually_exclusive_group()
    shown.add_argument(
        "--scenario", action="store_true", help="also print the scenario as run (JSON), after"
    )
    shown.add_argument(
        "--no-scenario", action="store_true", help="metrics only, not even the scenario's summary"
    )
    compare = sub.add_parser("compare", help="print the runs of several recordings side by side")
    compare.add_argument("recordings", type=Path, nargs="+")
    plot = sub.add_parser(
        "plot",
        help="render the paper's figures from a recording, or a study's figures from its "
        "Parquet or output folder (matplotlib, headless)",
    )
    plot.add_argument(
        "recording",
        type=Path,
        metavar="PATH",
        help="a recording (.rrd), a study's <study>.parquet (its summary beside it) or a folder "
        "of study outputs",
    )
    plot.add_argument(
        "--out",
        type=Path,
        help="output folder (default: <recording or study>_figures/ beside the file; for a "
        "folder, <study>_figures/ in it for each study)",
    )
    plot.add_argument("--format", choices=("png", "pdf", "svg"), default="png")
    plot.add_argument(
        "--only",
        nargs="+",
        metavar="FIGURE",
        help="of a recording: fig7 fig8 fig9 fig9_all_joints path3d iae, and measured (what "
        "the controller was told against the truth; only where sensing or drives are not "
        "ideal); of a study: iae_distribution iae_sweep tuning_history tuning_importances "
        "(default: all that apply)",
    )
    plot.add_argument(
        "--dpi", type=_dpi, help=f"resolution of png files ({DPI_MIN} to {DPI_MAX}, default 150)"
    )
    view = sub.add_parser(
        "view",
        help="open a recording in the Rerun viewer (desktop), or serve it to a browser (--web)",
    )
    view.add_argument("recording", type=Path)
    view.add_argument(
        "--web",
        action="store_true",
        help="serve it in Rerun's web viewer and print the URL to open (Ctrl-C stops it)",
    )
    view.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="address the viewer listens on (default 127.0.0.1, this machine only; "
        "0.0.0.0 is every interface)",
    )
    view.add_argument(
        "--port",
        type=_port,
        default=9090,
        help="port of the web viewer's page (--web; default 9090)",
    )
    validate = sub.add_parser("validate", help="check scenario and study files without running")
    validate.add_argument("scenarios", type=Path, nargs="+")
    schema = sub.add_parser("schema", help="print the JSON Schema of scenario files (for editors)")
    schema.add_argument(
        "--study", action="store_true", help="the schema of study and suite files instead"
    )
    _workspace_parser(sub)
    return parser


def _workspace_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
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
