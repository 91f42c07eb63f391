# IAE against the disturbance magnitude: the four controllers of disturbance.yaml with a joint
# torque of 0 to 2 N.m (the same at each actuated joint, from t = 1.15 s), ideal plant, 4 s.
# Where does each one saturate (torque limit 10 N.m) or diverge (joint error above 1 rad)?
name: disturbance_sweep
description: IAE of the four controllers against the disturbance magnitude, 0-2 N.m
scenario: ../scenarios/disturbance.yaml
runs_per_task: 4
grid:
  disturbances[0].magnitude[*]: [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
