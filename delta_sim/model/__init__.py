"""The paper's analytic robot, the controllers' M-hat and H-hat: parameters (Tables I-II),
closed-form kinematics (Section II), virtual-work dynamics (Section III, Eqs. 11-21), the same
terms batched for the loop (`fastmodel`), reference trajectories (Eq. 37 and others) and the
pick-and-place cycle (`pick_place`, jerk-limited by Ruckig).

Pure mathematics on numpy arrays, SI units. May import: numpy, scipy, ruckig,
`delta_sim._types` and `delta_sim.compiled` (the batched model terms); never MuJoCo.
"""

__all__ = ["dynamics", "fastmodel", "kinematics", "params", "pick_place", "regressor", "trajectory"]
