"""The controllers (Section IV): computed torque (Eqs. 28-33) with PD or PID outer loops, the
fuzzy supervisors that schedule their gains (Table III), the `Controller` protocol a user
controller implements, and the check of what a controller returns (`output`).

May import: numpy, `delta_sim._types`, `delta_sim.model` (M-hat, H-hat) and
`delta_sim.compiled`; never the plant: a controller sees only what the loop measures.
"""

__all__ = ["base_model", "computed_torque", "fuzzy", "output"]
