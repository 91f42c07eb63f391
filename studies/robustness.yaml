# Monte Carlo robustness: the four controllers of disturbance.yaml on 200 realistic plants drawn
# at random, each sample run by all four (same plant, same disturbance, same noise seed), so the
# controllers are compared in pairs. The controllers' model stays the nominal one (Table II, no
# payload, no friction): every deviation below is unknown to them.
#
# payload 0-0.2 kg on the platform; Coulomb friction loss 0-0.05 N.m and rotor armature
# 0-1e-3 kg m^2 at each actuated joint; each of m_p, m_a, m_b within +-10 % of Table II; sensor
# noise up to 2e-4 rad and 2e-2 rad/s (std, seeded per sample); the 1 N.m-class joint torque
# disturbance starting between 0.5 and 2.5 s with a magnitude of 0-1.5 N.m (the same at each
# joint). 4 s runs (one period of Eq. 37's z), 1 kHz control, RK4 at 1 ms.
name: robustness
description: four controllers on 200 random realistic plants, paired comparison
scenario: ../scenarios/disturbance.yaml
set:
  duration: 4.0
  plant.fidelity: realistic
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
