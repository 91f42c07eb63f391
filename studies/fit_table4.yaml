# Table IV fitted, one reading at a time (docs/table4.md, "Fitting the readings").
# Each study under studies/table4/ tunes at most three parameters of one reading of the
# paper's unstated setup (K_P, K_I and the reading's own parameter) with Optuna, minimising the
# median relative error of the 12 PD / PID figures (objective reference_match). This suite
# runs them one after another, then runs each one's best trial on all eight runs (the fuzzy
# ones are predictions: 12 numbers the fit never saw) and prints one row per reading.
#   python -m delta_sim study studies/fit_table4.yaml --out runs/studies
name: fit_table4
description: "Table IV: five readings, each fitted on its 12 PD/PID figures, 12 fuzzy predicted"
report: table4
studies:
  - table4/joint_torque_rest.yaml
  - table4/on_trajectory.yaml
  - table4/mass_scale.yaml
  - table4/weight_joint_offset.yaml
  - table4/joint3_torque.yaml
