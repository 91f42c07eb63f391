"""The `python -m delta_sim` command line: the argparse parser (`parser`), one function per
subcommand (`commands`: run, inspect, compare, plot, view, validate, schema; `study_commands`;
`workspace_commands`), the exit codes and the one error path that turns every delta_sim error
into a one-line message and an exit code (`exits`), and `main`, which ties them together.

May import: all of delta_sim (it is the top of the data flow); each command imports what it
uses when it runs, so `--help` stays fast.
"""

__all__ = [
    "commands",
    "exits",
    "identify_commands",
    "main",
    "parser",
    "study_commands",
    "workspace_commands",
]
