# The other reading of the paper's disturbance: "D = 1 N.m external torque exerted to the
# mobile platform at t = 1.15 s" taken literally, as a 1 N.m torque about x on the platform
# (target platform_torque). The platform only translates, so the parallelograms carry a pure
# torque and it barely moves: compare with disturbance.yaml (torque at each actuated joint).
# Gains: as disturbance.yaml (docs/control.md).
name: platform_torque
description: PD and Fuzzy-PD on Eq. 37 with the paper's 1 N.m read as a torque on the platform
duration: 4.0
timestep: 0.001
control_rate: 1000
seed: 0
plant:
  fidelity: ideal
  torque_limit: 10.0
trajectory:
  kind: eq37
initial:
  kind: rest
paper_disturbance_reading: platform_torque
disturbances:
  - target: platform_torque
    magnitude: [1.0, 0.0, 0.0]
    profile: {kind: step, start: 1.15}
controllers:
  - name: pd
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
  - name: fuzzy_pd
    kind: fuzzy_pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
