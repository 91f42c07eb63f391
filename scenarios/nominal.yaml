# Nominal tracking (left half of Table IV): the four controllers of disturbance.yaml on Eq. 37
# with no disturbance. The robot starts at rest at p(0) while Eq. 37 starts moving at
# (-0.1 pi, 0, 0) m/s: that initial velocity error is the only error source here.
# Disturbance reading: none (no disturbance). Gains: as disturbance.yaml (docs/control.md).
name: nominal
description: PD, PID, Fuzzy-PD, Fuzzy-PID on Eq. 37 without disturbance, starting at rest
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
paper_disturbance_reading: none
controllers:
  - name: pd
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    reference_iae_rad: [0.0487, 0.0484, 0.0501]
  - name: pid
    kind: pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    reference_iae_rad: [0.0089, 0.0078, 0.0082]
  - name: fuzzy_pd
    kind: fuzzy_pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.0485, 0.0481, 0.0498]
  - name: fuzzy_pid
    kind: fuzzy_pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155, ki: 20.0}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.0080, 0.0068, 0.0073]
