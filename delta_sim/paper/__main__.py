"""`python -m delta_sim.paper`: the claims about Table IV, or runs against it (see
delta_sim.paper.report)."""

from delta_sim.paper.report import main

raise SystemExit(main())
