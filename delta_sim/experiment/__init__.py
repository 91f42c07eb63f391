"""A scenario file to results on disk: the sections of a scenario file (`schema`), the whole
file as one model with its loader (`scenario`), the one-line messages of its schema errors
(`messages`), the checks of its reference and plant against the robot (`checks`), running every
controller of it and writing the .rrd and .metrics.json (`runner`), and the terminal tables of
metrics (`report`).

May import: `delta_sim._types`, `delta_sim.model`, `delta_sim.plant`, `delta_sim.control`,
`delta_sim.sim`, `delta_sim.recording` and `delta_sim.runtime`.
"""

__all__ = ["checks", "identified", "messages", "report", "runner", "scenario", "schema"]
