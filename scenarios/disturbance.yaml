# The paper's disturbance experiment (Fig. 8, right half of Table IV): all four controllers on
# Eq. 37, a 1 N.m disturbance from t = 1.15 s.
#
# Reading of the paper's disturbance: "D = 1 N.m external torque exerted to the mobile platform"
# is applied here as a persistent 1 N.m torque AT EACH ACTUATED JOINT from t = 1.15 s (target
# joint_torque). A pure torque on the purely translational platform is carried by the
# parallelograms and barely moves it (see platform_torque.yaml); the size of Table IV's
# disturbed errors fits the joint reading.
#
# Gains (docs/control.md): conventional gains calibrated once so that the PD and PID rows come
# near the paper's disturbed figures: K_P = 85 1/s^2, K_D = 2 sqrt(K_P) = 18.44 1/s (critically
# damped error dynamics, Eq. 34), K_I = 10 1/s^3. The fuzzy rows reuse them as the lower gain
# bounds, with round, untuned supervisor settings: upper bounds twice the conventional gains,
# error scaling 0.1 rad, rate scaling 1 rad/s.
name: disturbance
description: PD, PID, Fuzzy-PD, Fuzzy-PID on Eq. 37 with 1 N.m at each actuated joint from t = 1.15 s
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
paper_disturbance_reading: joint_torque
disturbances:
  - target: joint_torque
    magnitude: [1.0, 1.0, 1.0]
    profile: {kind: step, start: 1.15}
controllers:
  - name: pd
    kind: pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    reference_iae_rad: [0.9494, 0.7993, 0.9695]
  - name: pid
    kind: pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    reference_iae_rad: [0.8562, 0.7165, 0.8650]
  - name: fuzzy_pd
    kind: fuzzy_pd
    gains: {kp: 85.0, kd: 18.439088914585774}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.5925, 0.4982, 0.5975]
  - name: fuzzy_pid
    kind: fuzzy_pid
    gains: {kp: 85.0, kd: 18.439088914585774, ki: 10.0}
    fuzzy:
      high: {kp: 170.0, kd: 36.87817782917155, ki: 20.0}
      scaling: {e: [0.1, 0.1, 0.1], edot: [1.0, 1.0, 1.0]}
    reference_iae_rad: [0.4525, 0.4161, 0.5604]
