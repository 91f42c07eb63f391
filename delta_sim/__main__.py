"""`python -m delta_sim`: see delta_sim.cli."""

import sys

from delta_sim.cli import main

sys.exit(main())
