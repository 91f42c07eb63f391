# Model mismatch: the realistic plant (uniform rods with their own inertia, joint damping,
# friction loss, motor armature, and a 0.1 kg payload the controller does not know about)
# driven by controllers whose M-hat and H-hat are the paper's lumped model without payload.
# Started on the trajectory, so every error comes from the mismatch. PID removes the
# steady part of it; PD cannot.
# Disturbance reading: none (no disturbance). Gains: as disturbance.yaml (docs/control.md).
name: model_mismatch
description: Realistic plant with an unmodelled payload and friction vs the paper's model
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
model:
  payload: 0.0
  mass_scale: 1.0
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
