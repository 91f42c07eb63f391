"""The `python -m delta_sim` command line: argument parsing, one function per subcommand, and
the one error path that turns every delta_sim error into a one-line message and an exit code.

May import: all of delta_sim (it is the top of the data flow); each command imports what it
uses when it runs, so `--help` stays fast.
"""

__all__ = ["main"]
