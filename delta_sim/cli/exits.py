"""The exit codes of the command line and the one way a command reports an error.

Each command returns its exit code. A user error is one line on stderr, "delta_sim: error: ...",
never a traceback: error() prints it and returns the code the command exits with. EXIT_CODES
says what each code means (the epilog of `--help`; delta_sim.cli.main lists them too).
"""

from __future__ import annotations

import sys

__all__ = [
    "EXIT_CODES",
    "EXIT_DIVERGED",
    "EXIT_OK",
    "EXIT_OUTPUT",
    "EXIT_RECORDING",
    "EXIT_SCENARIO",
    "EXIT_USAGE",
    "error",
]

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


def error(message: str, code: int) -> int:
    """Print message as the one-line error of delta_sim on stderr; return code."""
    print(f"delta_sim: error: {message}", file=sys.stderr)
    return code
