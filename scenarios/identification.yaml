# Identification target: the realistic plant (uniform rods with their own inertia, joint damping,
# friction loss, armature) carrying a 0.1 kg payload the paper's model does not know, with a
# small industrial Delta robot's sensing and drives (20-bit encoders, 150 Hz velocity filter; a
# 1 ms command delay, 200 W servo motors behind a 10:1 gearbox, 0.2 N.m Coulomb and 0.05 N.m s/rad
# viscous gearbox friction, 0.1 N.m torque noise). `python -m delta_sim identify
# scenarios/identification.yaml --out runs/identified` replaces its trajectory and controllers by
# the excitation and a stiff PD; `python -m delta_sim run` runs its controllers on the paper's
# model, which is the comparison the identification is for (docs/identification.md).
name: identification
description: Realistic plant, unknown 0.1 kg payload, industrial sensing and drives, paper's model
duration: 4.0
timestep: 0.001
control_rate: 1000
seed: 0
plant:
  fidelity: realistic
  damping: 0.02
  friction_loss: 0.01
  armature: 0.0002
  payload: 0.1
  torque_limit: 10.0
sensing:
  preset: industrial
actuation:
  preset: industrial
trajectory:
  kind: eq37
initial:
  kind: on_trajectory
paper_disturbance_reading: none
controllers:
  - name: pd
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
  - name: pid
    kind: pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
  - name: fuzzy_pd
    kind: fuzzy_pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
  - name: fuzzy_pid
    kind: fuzzy_pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155, ki: 20.0}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
