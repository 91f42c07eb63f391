# IAE against the disturbance magnitude: the four controllers of disturbance.yaml with a joint
# torque of 0 to 2 N.m, the same at each actuated joint, from t = 1.15 s; ideal plant, 4 s.
# Where does each one saturate (torque limit 10 N.m) or diverge (joint error above 1 rad)? None
# does within 0-2 N.m, so the sweep goes on to 10 N.m to find where they do.
name: disturbance_sweep
description: IAE of the four controllers against the disturbance magnitude, 0-2 N.m and on to 10 N.m
scenario: ../scenarios/disturbance.yaml
runs_per_task: 4
grid:
  disturbances[0].magnitude[*]: [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0]
