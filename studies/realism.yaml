# Realistic sensing: the four controllers of disturbance.yaml on the realistic plant, over a grid
# of measurement delay (0-4 ms, whole control periods), encoder resolution (2^10-2^20 counts per
# joint turn) and velocity estimator (the exact rate, the backward difference of the encoder
# positions, that difference through a 2nd-order 150 Hz Butterworth low-pass). Everything else is
# disturbance.yaml's: Eq. 37, the 1 N.m joint torque from t = 1.15 s, 4 s, 1 kHz control, RK4
# at 1 ms. The controllers' model is the nominal one. docs/model.md says what each sensor does.
name: realism
description: four controllers against measurement delay x encoder resolution x velocity estimator
scenario: ../scenarios/disturbance.yaml
set:
  duration: 4.0
  plant.fidelity: realistic
grid:
  sensing.delay: [0.0, 0.001, 0.002, 0.003, 0.004]
  sensing.encoder_counts: [1024, 4096, 16384, 65536, 262144, 1048576]
  sensing.velocity:
    - {estimator: exact}
    - {estimator: difference}
    - {estimator: filtered, cutoff_hz: 150.0, order: 2}
