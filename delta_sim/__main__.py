"""`python -m delta_sim`: see delta_sim.cli.main. Interrupts are handled first
(delta_sim.runtime.interrupts)."""

from delta_sim.runtime import interrupts

interrupts.install()

import sys  # noqa: E402

from delta_sim.cli.main import main  # noqa: E402

sys.exit(main())
