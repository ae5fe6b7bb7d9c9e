# Hardware realism, all together: the feed-forward controller on the rig the hardware studies point to -
# sampled with one sample of computation delay, a noisy camera, the Kalman filter, the resmooth
# recovery law - poked with 0.2 m/s along x at t = 7 s. Loop rate x camera noise, three noise
# seeds each.
# Run with:  ballplate study studies/hardware_combined.yaml --out results/hardware_combined
name: hardware_combined
title: "Hardware realism: feed forward with delay, camera noise, Kalman filter and a poke"
description: >
  Feed forward, quadrifolium T_r = 6 s (24 s simulated), one sample of delay, steady-state
  Kalman filter on the camera's noisy ball positions (exact plate angles), recovery resmooth,
  a 0.2 m/s poke along x at t = 7 s; seeds 0-2.
base:
  plant: {model: coupled}
  controller: {tau: null, delay: 1, recovery: resmooth}
  setpoint: {kind: rose, r: 0.15}
  estimator: {kind: kalman}
  disturbances:
    - {kind: poke, time: 7.0, velocity: [0.2, 0.0]}
periods: [6]
controllers: [feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.sample_rate: [200, 500, 1000]
  sensors.position.noise: [0.0005, 0.001, 0.002]
  seed: [0, 1, 2]
