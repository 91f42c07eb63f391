"""What a command needs of the process around it: verified atomic output files (`atomic`) and
Ctrl-C / SIGTERM at any instant (`interrupts`, which removes the files `atomic` has staged).

May import: the standard library only, so `python -m delta_sim` can install the interrupt
handler before anything heavy is imported.
"""

__all__ = ["atomic", "interrupts"]
