# Fit of the Table IV reading scenarios/table4/joint3_torque.yaml (the disturbance as a torque at joint 3 only).
# Three parameters: K_P and K_I (set on every controller entry, so the fuzzy controllers start
# from the same base gains), and the joint-3 disturbance torque (N.m). Bounds keep K_P <= 170 and K_I <= 20, the fuzzy
# entries' upper bounds (fuzzy.high), so those stay >= the base gains.
# Against over-fitting: each trial runs and fits only the four conventional runs (pd, pid,
# pd_disturbed, pid_disturbed: 12 numbers); studies/fit_table4.yaml then runs the best trial's
# parameters on all eight runs and reports the 12 fuzzy numbers as predictions.
# Objective: median relative error of the fitted IAE figures (delta_sim.paper.reference.reference_match).
name: fit_table4_joint3_torque
description: "Table IV reading joint3_torque: K_P, K_I and disturbances[0].magnitude[2] fitted to the 12 PD/PID figures"
scenario: ../../scenarios/table4/joint3_torque.yaml
runs_per_task: 8
tune:
  controllers: [pd, pid, pd_disturbed, pid_disturbed]
  mode: joint
  trials: 48
  batch: 8
  sampler: tpe
  n_startup_trials: 12
  seed: 20
  objective:
    name: reference_match
    fitted_runs: [pd, pid, pd_disturbed, pid_disturbed]
  parameters:
    controllers[*].gains.kp: {low: 20.0, high: 170.0, log: true}
    controllers[*].gains.ki: {low: 0.5, high: 20.0, log: true}
    disturbances[0].magnitude[2]: {low: 0.5, high: 3.0}
