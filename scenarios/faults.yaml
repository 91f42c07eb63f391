# Fault injection: what a real robot throws at its controller, all in one run of each
# conventional controller. Noisy and biased joint sensors (seeded), a sinusoidal torque
# disturbance at every joint, an unknown 0.15 kg payload picked up at t = 2 s, and actuators
# limited to 3 N.m. Change the seed to change the noise; same seed, same numbers.
# Disturbance reading: this scenario does not reproduce the paper's disturbance (none); its
# sinusoidal joint torques are a fault of its own.
# Gains: as disturbance.yaml (docs/control.md).
name: faults
description: Sensor noise and bias, sinusoidal joint torques, a payload change and weak actuators
duration: 4.0
timestep: 0.001
control_rate: 1000
seed: 42
plant:
  fidelity: realistic
  damping: 0.02
  friction_loss: 0.01
  torque_limit: 3.0
trajectory:
  kind: eq37
initial:
  kind: on_trajectory
paper_disturbance_reading: none
noise:
  q_std: 0.0005
  qdot_std: 0.005
  q_bias: [0.002, -0.001, 0.0]
disturbances:
  - target: joint_torque
    magnitude: [0.3, 0.3, 0.3]
    profile: {kind: sinusoid, start: 0.5, frequency: 2.0}
faults:
  # extra_kg (kg) is added to the platform as built, not to the change before; the platform
  # must keep a positive mass (checked when the file is read).
  payload_changes:
    - {time: 2.0, extra_kg: 0.15}
controllers:
  - name: pd
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
  - name: pid
    kind: pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
