"""The `python -m delta_sim` command line: the argparse parser (`parser`), the exit codes and
the one error path that turns every delta_sim error into a one-line message and an exit code
(`exits`), and one function per subcommand (`main`).

May import: all of delta_sim (it is the top of the data flow); each command imports what it
uses when it runs, so `--help` stays fast.
"""

__all__ = ["exits", "main", "parser"]
