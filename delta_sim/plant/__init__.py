"""The "real" robot: the MJCF generated from the parameters (`mjcf`, the files in models/), the
MuJoCo plant built from it (`plant`: state, actuated joints, loop closure, the mechanism's
effective M and G), the external disturbances applied to it (`disturbance`), its drives
(`actuation`: command delay, DC motors, friction, torque noise; generated into the MJCF) and
its joint sensors (`sensing`: encoders, velocity estimators, measurement delay, noise).

May import: mujoco, numpy, scipy.signal, `delta_sim._types` and `delta_sim.model` (the analytic
model assembles the plant's initial pose and names its geometry).
"""

__all__ = ["actuation", "disturbance", "mjcf", "plant", "sensing"]
