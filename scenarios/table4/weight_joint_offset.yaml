# Table IV reading "a weight on the platform, every joint started off its reference".
# Assumes: every actuated joint starts 0.2245 rad off q_d(0) at the reference's joint rates
# (initial.joint_offset, the reading's own parameter: the e(0) that gives the paper's PD
# undisturbed IAE 0.0487 at K_P 85, claim (a) of docs/table4.md); the paper's disturbance is
# a 1 N force along -z on the platform (a weight) from t = 1.15 s, whose joint pattern is the
# closest of the simple readings to the paper's (claim (d)); ideal plant, 1 kHz, 4 s.
name: weight_joint_offset
description: "Table IV reading: 1 N platform force along -z, joints started 0.2245 rad off"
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
  joint_offset: [0.2245, 0.2245, 0.2245]
paper_disturbance_reading: platform_force
disturbances:
  - target: platform_force
    magnitude: [0.0, 0.0, -1.0]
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
