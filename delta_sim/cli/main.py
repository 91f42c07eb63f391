"""Command line: `python -m delta_sim run | study | inspect | compare | plot | view | validate |
schema | workspace | identify`.

User errors never show a traceback; each has a message and a distinct exit code:

    0 success
    1 a run diverged (its results are written, marked incomplete); for `study`: a run failed
      on every attempt (recorded with status failed and its error)
    2 bad command line (argparse)
    3 scenario or study error: missing file, bad YAML, schema, unreachable or singular reference
    4 output folder or file cannot be written
    5 recording cannot be read (missing, a folder or pipe, not an .rrd, corrupt, damaged)
    70 internal error (a bug: one line naming the exception, "please report"; with
       DELTA_SIM_TRACEBACK=1 the traceback instead) or out of memory
    130 interrupted (SIGINT), 143 terminated (SIGTERM): see delta_sim.runtime.interrupts

main() parses the command line (delta_sim.cli.parser) and calls the command's function
(delta_sim.cli.commands, study_commands, workspace_commands); the codes and the one-line error
are delta_sim.cli.exits, and whatever a command lets escape goes through exits.report.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from delta_sim.cli.commands import (
    cmd_compare,
    cmd_inspect,
    cmd_plot,
    cmd_run,
    cmd_schema,
    cmd_validate,
    cmd_view,
)
from delta_sim.cli.exits import EXIT_CODES, EXIT_OK, report
from delta_sim.cli.identify_commands import cmd_identify
from delta_sim.cli.parser import build_parser
from delta_sim.cli.study_commands import cmd_study
from delta_sim.cli.workspace_commands import cmd_workspace

__all__ = ["EXIT_CODES", "main", "script"]


def script() -> int:
    """The `delta-sim` console script: main() with interrupts handled as by `python -m`."""
    from delta_sim.runtime import interrupts

    interrupts.install()
    code = main()
    interrupts.finished()  # the work is done: a signal during the shutdown must not undo it
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line argv (default: sys.argv[1:]) and return its exit code."""
    args = build_parser().parse_args(argv)
    handlers = {
        "run": cmd_run,
        "study": cmd_study,
        "inspect": cmd_inspect,
        "compare": cmd_compare,
        "plot": cmd_plot,
        "view": cmd_view,
        "validate": cmd_validate,
        "schema": cmd_schema,
        "workspace": cmd_workspace,
        "identify": cmd_identify,
    }
    try:
        return handlers[args.command](args)
    except BrokenPipeError:
        # The reader of our output went away (e.g. `| head`): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except (Exception, KeyboardInterrupt) as exc:
        # Whatever a command let escape: one line and its code (delta_sim.cli.exits.report).
        if os.environ.get("DELTA_SIM_TRACEBACK"):
            raise
        return report(exc)
