"""The exit codes of the command line and the one way a command reports an error.

Each command returns its exit code. A user error is one line on stderr, "delta_sim: error: ...",
never a traceback: error() prints it and returns the code the command exits with. EXIT_CODES
says what each code means (the epilog of `--help`; delta_sim.cli.main lists them too).

Whatever a command lets escape ends the same way (delta_sim.cli.main calls report()): an
exception of delta_sim's own is a user error with its class's code (EXIT_BY_CLASS), a full disk
met outside the atomic writers is an output error, and anything else is a bug of delta_sim,
reported as one line "internal error: ..." with EXIT_INTERNAL (DELTA_SIM_TRACEBACK=1 lets the
traceback through instead, for whoever fixes it). Classes are matched by name along the
exception's MRO, so this module imports none of the (heavy) modules that define them.
"""

from __future__ import annotations

import errno
import sys

__all__ = [
    "EXIT_BY_CLASS",
    "EXIT_CODES",
    "EXIT_DIVERGED",
    "EXIT_INTERNAL",
    "EXIT_OK",
    "EXIT_OUTPUT",
    "EXIT_RECORDING",
    "EXIT_SCENARIO",
    "EXIT_USAGE",
    "error",
    "exit_code_for",
    "report",
    "warn",
]

EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_SCENARIO, EXIT_OUTPUT, EXIT_RECORDING = 0, 1, 2, 3, 4, 5
EXIT_INTERNAL = 70  # EX_SOFTWARE of sysexits.h: an internal software error
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_DIVERGED: "a run diverged (study: a run failed); its results are written, marked",
    EXIT_USAGE: "bad command line",
    EXIT_SCENARIO: "scenario or study error (missing file, bad YAML, schema, bad reference)",
    EXIT_OUTPUT: "output folder or file cannot be written",
    EXIT_RECORDING: "recording (or a study's output, for plot) cannot be read or is damaged",
    EXIT_INTERNAL: "internal error (a bug of delta_sim: please report it) or out of memory",
    130: "interrupted (SIGINT)",
    143: "terminated (SIGTERM)",
}


def error(message: str, code: int) -> int:
    """Print message as the one-line error of delta_sim on stderr; return code."""
    print(f"delta_sim: error: {message}", file=sys.stderr)
    return code


def warn(message: str) -> None:
    """Print message as a one-line warning of delta_sim on stderr (the command goes on)."""
    print(f"delta_sim: warning: {message}", file=sys.stderr)


# Exception class (module.qualname) -> exit code; the first class along an exception's MRO
# found here decides (StudyError is a ScenarioError). tests/test_cli_errors.py holds every
# exception class delta_sim defines to a decided code.
EXIT_BY_CLASS = {
    "delta_sim.runtime.atomic.OutputError": EXIT_OUTPUT,
    "delta_sim.experiment.scenario.ScenarioError": EXIT_SCENARIO,
    "delta_sim.model.kinematics.UnreachableError": EXIT_SCENARIO,
    # identify: an excitation outside a limit, data that do not excite a base parameter
    "delta_sim.identification.experiment.IdentificationError": EXIT_SCENARIO,
    "delta_sim.identification.estimation.RankError": EXIT_SCENARIO,
    "delta_sim.recording.reader.RecordingError": EXIT_RECORDING,
    "delta_sim.study.figures.StudyOutputError": EXIT_RECORDING,  # plot: a study's output
    # no display, or a viewer that cannot start: README exit code 2, "use view --web or plot"
    "delta_sim.recording.viewer.ViewerError": EXIT_USAGE,
    "builtins.KeyboardInterrupt": 130,
}
# Errors the system gives only when writing: a full disk, a quota, a read-only file system.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG}
_MAX_MESSAGE = 400  # characters of an unexpected exception's text in its one line


def exit_code_for(exc: BaseException) -> int:
    """The exit code of an exception that escaped a command (see the module docstring)."""
    for cls in type(exc).__mro__:
        code = EXIT_BY_CLASS.get(f"{cls.__module__}.{cls.__qualname__}")
        if code is not None:
            return code
    if isinstance(exc, OSError) and exc.errno in _WRITE_ERRNOS:
        return EXIT_OUTPUT
    return EXIT_INTERNAL


def _one_line(text: str) -> str:
    """text on one line (whitespace runs, newlines included, become one space), shortened."""
    flat = " ".join(text.split())
    return flat if len(flat) <= _MAX_MESSAGE else flat[: _MAX_MESSAGE - 3] + "..."


def report(exc: BaseException) -> int:
    """Print the one-line error of an exception that escaped a command; return its exit code."""
    code = exit_code_for(exc)
    text = _one_line(str(exc))
    if code != EXIT_INTERNAL:
        if isinstance(exc, KeyboardInterrupt):
            return error(text or "interrupted (SIGINT); earlier results are unchanged", code)
        return error(text or type(exc).__name__, code)
    what = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    if isinstance(exc, MemoryError):
        return error(
            f"out of memory ({what}): the command needs more memory than this machine has "
            "free; make it smaller (a shorter run, a coarser grid, fewer runs)",
            code,
        )
    return error(
        f"internal error: {what} (a bug of delta_sim: please report it with the command line; "
        "DELTA_SIM_TRACEBACK=1 shows the traceback)",
        code,
    )
