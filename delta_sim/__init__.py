"""delta_sim: a MuJoCo testbed for the asymmetric 3-RRPaR Delta-family parallel robot.

Modules, in the order data flows: params (Table I/II), kinematics (Section II), dynamics
(Section III), trajectory (Eq. 37 and friends), mjcf + plant (the MuJoCo "real" robot),
fuzzy + control (Section IV), scenario -> run -> metrics + recording, cli.
"""

from delta_sim.params import PAPER_PARAMS, Geometry, Masses, RobotParams

__all__ = ["PAPER_PARAMS", "Geometry", "Masses", "RobotParams", "__version__"]

__version__ = "0.1.0"
