# Fit of the Table IV reading scenarios/table4/weight_joint_offset.yaml (1 N platform force along -z, every joint started c rad off).
# Three parameters: K_P and K_I (set on every controller entry, so the fuzzy controllers start
# from the same base gains), and the joint offset c (rad), the same on all three joints, in
# [0, 0.24]: from about 0.245 rad on the rods cannot meet at the start (no assembly). Bounds
# keep K_P <= 170 and K_I <= 20, the fuzzy
# entries' upper bounds (fuzzy.high), so those stay >= the base gains.
# Against over-fitting: each trial runs and fits only the four conventional runs (pd, pid,
# pd_disturbed, pid_disturbed: 12 numbers); studies/fit_table4.yaml then runs the best trial's
# parameters on all eight runs and reports the 12 fuzzy numbers as predictions.
# Objective: median relative error of the fitted IAE figures (delta_sim.paper.reference.reference_match).
name: fit_table4_weight_joint_offset
description: "Table IV reading weight_joint_offset: K_P, K_I and initial.joint_offset[*] fitted to the 12 PD/PID figures"
scenario: ../../scenarios/table4/weight_joint_offset.yaml
runs_per_task: 8
tune:
  controllers: [pd, pid, pd_disturbed, pid_disturbed]
  mode: joint
  trials: 48
  batch: 8
  sampler: tpe
  n_startup_trials: 12
  seed: 19
  objective:
    name: reference_match
    fitted_runs: [pd, pid, pd_disturbed, pid_disturbed]
  parameters:
    controllers[*].gains.kp: {low: 20.0, high: 170.0, log: true}
    controllers[*].gains.ki: {low: 0.5, high: 20.0, log: true}
    initial.joint_offset[*]: {low: 0.0, high: 0.24}
