"""`python -m delta_sim`: see delta_sim.cli.main. Interrupts are handled first
(delta_sim.runtime.interrupts)."""

from delta_sim.runtime import interrupts

interrupts.install()

import sys  # noqa: E402

from delta_sim.cli.main import main  # noqa: E402

code = main()
interrupts.finished()  # the work is done: a signal during the shutdown must not undo the code
sys.exit(code)
