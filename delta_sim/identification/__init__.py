"""Identification of the robot's dynamic parameters: the base parameters of the regressor
(delta_sim.model.regressor), exciting trajectories, estimation (OLS, WLS, IV) from measured
signals, the plant's true parameters from its MJCF, and the experiment that runs it all on a
scenario's plant.

May import: numpy, scipy, mujoco, matplotlib, yaml, `delta_sim._types`, `delta_sim.model`,
`delta_sim.plant` (the plant's MJCF: its truth), `delta_sim.control` (the controller output),
`delta_sim.sim` (the batched runs), `delta_sim.experiment` (the scenario and its runner) and
`delta_sim.runtime` (atomic files).
"""

__all__ = ["base", "comparison", "estimation", "excitation", "experiment", "plants", "truth"]
