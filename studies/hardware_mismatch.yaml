# Hardware study 4: model mismatch. Each run draws the simulated plant's r_b, m_b, z_b, z_p,
# m_p and I_p with a 10 % relative standard deviation (plant.randomize, seeded by seed and the
# run); the controllers keep the nominal (thesis) model. 50 seeds per controller, quadrifolium
# T_r = 6 s: the spread of the normalized LSED and the share of stable runs.
# Run with:  ballplate study studies/hardware_mismatch.yaml --out results/hardware_mismatch
name: hardware_mismatch
title: "Hardware realism: 10 % parameter mismatch, 50 draws per controller"
description: >
  Continuous-time controllers designed on the nominal parameters; the simulated plant's
  r_b, m_b, z_b, z_p, m_p, I_p perturbed by 10 % (relative std), one draw per seed.
base:
  plant:
    model: coupled
    randomize: {r_b: 0.1, m_b: 0.1, z_b: 0.1, z_p: 0.1, m_p: 0.1, I_p: 0.1}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
periods: [6]
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49]
