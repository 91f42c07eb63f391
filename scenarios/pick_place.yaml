# Pick and place: the standard cycle Delta robots' datasheets quote (25 mm up, 305 mm across,
# 25 mm down, a dwell, and back), three times, on the realistic plant with industrial sensing
# and drives and a 0.1 kg payload the controllers know. The 305 mm span fits this robot's
# usable workspace along x at z = -0.27 m (pick and place 31.9 mm from det B = 0, `python -m
# delta_sim workspace scenarios/pick_place.yaml`; the largest span along x there that passes
# the reference check is 0.370 m). Corners blended within 10 mm; a 200 ms dwell at each
# point, what these drives need to settle within 0.2 mm (docs/pick_place.md).
# Limits are Cartesian norms (docs/pick_place.md). Disturbance reading: none (no
# disturbance). Gains: stiffer than disturbance.yaml's, as pick and place needs them: K_P =
# 60^2, K_D = 2 * 60 (critically damped at 60 rad/s), K_I = 0.3 * 60^3 (PID roots stable:
# K_D K_P > K_I); the fuzzy upper bounds twice those, scalings 0.01 rad and 0.1 rad/s.
name: pick_place
description: Three pick-and-place cycles (25/305/25 mm), four controllers, realistic plant
duration: 4.4
timestep: 0.001
control_rate: 1000
seed: 0
plant:
  fidelity: realistic
  payload: 0.1
  torque_limit: 10.0
model:
  payload: 0.1
sensing: {preset: industrial}
actuation: {preset: industrial}
trajectory:
  kind: pick_place
  centre: [0.0, 0.0, -0.27]
  span: 0.305
  height: 0.025
  blend: 0.01
  dwell: 0.2
  cycles: 3
  max_speed: 2.0
  max_acceleration: 20.0
  max_jerk: 400.0
  settle_tolerance: 0.0002
initial:
  kind: on_trajectory
controllers:
  - name: pd
    kind: pd
    gains: {kp: 3600.0, kd: 120.0}
  - name: pid
    kind: pid
    gains: {kp: 3600.0, kd: 120.0, ki: 64800.0}
  - name: fuzzy_pd
    kind: fuzzy_pd
    gains: {kp: 3600.0, kd: 120.0}
    fuzzy:
      high: {kp: 7200.0, kd: 240.0}
      scaling: {e: [0.01, 0.01, 0.01], edot: [0.1, 0.1, 0.1]}
  - name: fuzzy_pid
    kind: fuzzy_pid
    gains: {kp: 3600.0, kd: 120.0, ki: 64800.0}
    fuzzy:
      high: {kp: 7200.0, kd: 240.0, ki: 129600.0}
      scaling: {e: [0.01, 0.01, 0.01], edot: [0.1, 0.1, 0.1]}
