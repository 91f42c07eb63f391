"""The "real" robot: the MJCF generated from the parameters (`mjcf`, the files in models/), the
MuJoCo plant built from it (`plant`: state, actuated joints, loop closure, the mechanism's
effective M and G) and the external disturbances applied to it (`disturbance`).

May import: mujoco, numpy, `delta_sim._types` and `delta_sim.model` (the analytic model
assembles the plant's initial pose and names its geometry).
"""

__all__ = ["disturbance", "mjcf", "plant"]
