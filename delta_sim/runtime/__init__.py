"""What a command needs of the process around it: verified atomic output files (`atomic`),
Ctrl-C / SIGTERM at any instant (`interrupts`, which removes the files `atomic` has staged) and
a study worker's heap that does not grow task after task (`heap`).

May import: the standard library only, so `python -m delta_sim` can install the interrupt
handler before anything heavy is imported.
"""

__all__ = ["atomic", "heap", "interrupts"]
