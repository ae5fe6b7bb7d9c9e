# Hardware study: orbit_mpc on the lab's noisy rig with 10 % parameter mismatch. The rig of
# hardware_combined.yaml (200 Hz, one sample of delay, 1 mm camera noise, the Kalman filter) at
# the fast periods T_r = 3.5 and 3 s; each run draws the simulated plant's r_b, m_b, z_b, z_p, m_p
# and I_p with a 10 % relative standard deviation (plant.randomize, seeded by seed), the
# controller keeps the nominal model. The planning margin is the grid: it is the torque the orbit
# leaves for the model's error. hardware_mismatch_mpc_nominal.yaml runs the same rig on the
# nominal plant, the reference of each margin's median LSED.
# Run with:  ballplate study studies/hardware_mismatch_mpc.yaml studies/hardware_mismatch_mpc_nominal.yaml --out results
name: hardware_mismatch_mpc
title: "Orbit MPC on the noisy rig with 10 % parameter mismatch: the planning margin"
description: >
  orbit_mpc (noise-aware tuning), 200 Hz, one sample of delay, 1 mm camera noise, Kalman
  filter; r_b, m_b, z_b, z_p, m_p, I_p drawn with 10 % relative std, 20 draws; quadrifolium
  T_r = 3.5 and 3 s; planning margin 0.05 / 0.2 / 0.3 / 0.4.
base:
  plant:
    model: coupled
    randomize: {r_b: 0.1, m_b: 0.1, z_b: 0.1, z_p: 0.1, m_p: 0.1, I_p: 0.1}
  controller: {tau: null, delay: 1, sample_rate: 200}
  setpoint: {kind: rose, r: 0.15}
  estimator: {kind: kalman}
  sensors: {position: {noise: 0.001}}
periods: [3.5, 3]
controllers: [orbit_mpc]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.mpc.margin: [0.05, 0.2, 0.3, 0.4]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
