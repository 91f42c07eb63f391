# studies/robustness.yaml on a robot with real sensors and drives: the same 200 random realistic
# plants, disturbance and noise, run by the same four controllers, with the industrial presets
# of docs/model.md on top (20-bit motor encoders behind a 10:1 gear, velocity from the encoder
# difference through a 2nd-order 150 Hz low-pass, the command applied one 1 ms bus cycle late,
# 200 W DC servo motors with their rotor inertia, 0.2 N.m Coulomb and 0.05 N.m.s/rad friction,
# 0.1 N.m torque noise). The question: does Fuzzy-PID still beat PID, pair by pair?
name: robustness_realistic
description: robustness.yaml with the industrial sensing and actuation presets
scenario: ../scenarios/disturbance.yaml
set:
  duration: 4.0
  plant.fidelity: realistic
  sensing.preset: industrial
  actuation.preset: industrial
random:
  samples: 200
  seed: 2026
  parameters:
    plant.payload: {dist: uniform, low: 0.0, high: 0.2}
    plant.friction_loss: {dist: uniform, low: 0.0, high: 0.05}
    plant.armature: {dist: uniform, low: 0.0, high: 0.001}
    plant.robot.masses.m_p: {dist: uniform, low: 0.36, high: 0.44}
    plant.robot.masses.m_a: {dist: uniform, low: 0.27, high: 0.33}
    plant.robot.masses.m_b: {dist: uniform, low: 0.09, high: 0.11}
    noise.q_std: {dist: uniform, low: 0.0, high: 0.0002}
    noise.qdot_std: {dist: uniform, low: 0.0, high: 0.02}
    disturbances[0].profile.start: {dist: uniform, low: 0.5, high: 2.5}
    disturbances[0].magnitude[*]: {dist: uniform, low: 0.0, high: 1.5}
