# Table IV reading "controller mass scale error".
# Assumes: the controller's model (M-hat, H-hat of Eq. 28) has every mass 0.967 times the
# plant's (model.mass_scale, the reading's own parameter, chosen so PD's undisturbed IAE comes
# near the paper's 0.049 per joint): a persistent error from t = 0 that
# PD keeps and PID integrates away (the kind of source claim (c) of docs/table4.md analyses).
# Started on the trajectory; the disturbance is a persistent 1 N.m torque at each actuated
# joint from t = 1.15 s; ideal plant, 1 kHz, 4 s.
name: mass_scale
description: "Table IV reading: controller masses 0.967x the plant, joint torque at each joint"
duration: 4.0
timestep: 0.001
control_rate: 1000
seed: 0
plant:
  fidelity: ideal
  torque_limit: 10.0
trajectory:
  kind: eq37
model:
  mass_scale: 0.967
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
