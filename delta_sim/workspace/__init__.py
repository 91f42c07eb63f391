"""The robot's workspace: which platform positions are reachable, by which assembly branch,
how far from the inverse and direct singularities and within the joint and torque limits
(`analysis`), its output files (`output`), slice figures (`plots`) and a recording to view in
Rerun (`recording`).

May import: `delta_sim._types`, `delta_sim.model`, `delta_sim.plant` and `delta_sim.experiment`
(a scenario file as the robot to analyse and its reference to check).
"""

__all__ = ["analysis", "grid", "measures", "output", "plots", "recording", "spec"]
