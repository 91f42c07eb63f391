# Tune K_P, K_D (PD) and K_P, K_D, K_I (PID) by IAE (Eq. 36), as the paper says it did, on the
# paper's scenario: Eq. 37 for 4 s from rest at p(0), scored over both halves of Table IV
# (undisturbed, and 1 N.m at each actuated joint from t = 1.15 s). Objective: the IAE sum over
# the three joints, summed over the two conditions. Each controller is its own Optuna study
# (TPE, 16 random start-up trials, 8 trials per batch). The fuzzy controllers are not tuned:
# they run with their hand settings in the baseline, for the ordering.
name: tune_paper
description: PD and PID gains tuned by IAE on Table IV's two conditions
scenario: ../scenarios/disturbance.yaml
tune:
  controllers: [pd, pid]
  mode: each
  trials: 64
  batch: 8
  sampler: tpe
  n_startup_trials: 16
  seed: 36
  objective:
    name: iae_sum
  parameters:
    controllers[*].gains.kp: {low: 10.0, high: 2000.0, log: true}
    controllers[*].gains.kd: {low: 2.0, high: 200.0, log: true}
    controllers[pid].gains.ki: {low: 0.5, high: 2000.0, log: true}
  conditions:
    - name: undisturbed
      set:
        controllers[*].disturbed: false
    - name: disturbed
