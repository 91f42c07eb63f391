# Table IV reading "joint torque, started on the trajectory".
# Assumes: the robot starts on Eq. 37 with the reference velocity (no initial error at all), so
# the undisturbed rows measure only the discretisation (1 kHz sampled control); the disturbance
# is a persistent 1 N.m torque at each actuated joint from t = 1.15 s; exact model, ideal
# plant, 4 s. Shows that the paper's undisturbed errors need an error source it does not state.
name: on_trajectory
description: "Table IV reading: joint torque at each joint, started on the trajectory"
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
  kind: on_trajectory
paper_disturbance_reading: joint_torque
disturbances:
  - target: joint_torque
    magnitude: [1.0, 1.0, 1.0]
    profile: {kind: step, start: 1.15}
controllers:
  - name: pd
    disturbed: false
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    reference_iae_rad: [0.0487, 0.0484, 0.0501]
  - name: pid
    disturbed: false
    kind: pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    reference_iae_rad: [0.0089, 0.0078, 0.0082]
  - name: fuzzy_pd
    disturbed: false
    kind: fuzzy_pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.0485, 0.0481, 0.0498]
  - name: fuzzy_pid
    disturbed: false
    kind: fuzzy_pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155, ki: 20.0}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.0080, 0.0068, 0.0073]
  - name: pd_disturbed
    disturbed: true
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    reference_iae_rad: [0.9494, 0.7993, 0.9695]
  - name: pid_disturbed
    disturbed: true
    kind: pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    reference_iae_rad: [0.8562, 0.7165, 0.8650]
  - name: fuzzy_pd_disturbed
    disturbed: true
    kind: fuzzy_pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.5925, 0.4982, 0.5975]
  - name: fuzzy_pid_disturbed
    disturbed: true
    kind: fuzzy_pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155, ki: 20.0}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.4525, 0.4161, 0.5604]
