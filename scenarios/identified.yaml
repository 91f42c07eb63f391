# scenarios/identification.yaml (realistic plant, unknown 0.1 kg payload, industrial sensing and
# drives) with the controllers' model taken from its identification: computed torque on the
# identified M-hat, H-hat and friction instead of the paper's Table II model. Made by
#   python -m delta_sim identify scenarios/identification.yaml --out runs/identified
#   cp runs/identified/identified.yaml models/identified/identification.yaml
# `python -m delta_sim run scenarios/identified.yaml` beside `run scenarios/identification.yaml`
# (the same file without model.identified) compares the two models directly.
name: identified
description: Realistic plant, unknown payload, industrial presets, controllers on the identified model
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
  identified: ../models/identified/identification.yaml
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
