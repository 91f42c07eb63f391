"""delta_sim: a MuJoCo testbed for the asymmetric 3-RRPaR Delta-family parallel robot.

Modules, in the order data flows: params (Table I/II), kinematics (Section II), dynamics
(Section III), trajectory (Eq. 37 and friends), mjcf + plant (the MuJoCo "real" robot),
fuzzy + control (Section IV), scenario -> run -> metrics + recording, cli.
"""

import sys as _sys

if _sys.argv[:1] == ["-m"]:
    # `python -m delta_sim`: runpy imports this package before __main__, and with it numpy
    # and whatever the package re-exports; handle interrupts from the first instant.
    from delta_sim import interrupts as _interrupts

    _interrupts.install()

from delta_sim.params import PAPER_PARAMS, Geometry, Masses, RobotParams

__all__ = ["PAPER_PARAMS", "Geometry", "Masses", "RobotParams", "__version__"]

__version__ = "0.1.0"
