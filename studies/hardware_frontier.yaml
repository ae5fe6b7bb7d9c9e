# Hardware frontier: orbit_mpc, optimal_tracking and feedforward side by side on the quadrifolium
# at T_r = 3.5 s (where the thesis's feed forward is near its limit), over the loop rate, the
# camera noise, one sample of computation delay, a parameter mismatch (the plate's centre-of-mass
# height z_p drawn with a 10 % relative std, seed 0; a grid axis takes one scalar field) and a
# 0.5 m/s poke along x at t = 7 s. Every run uses the steady-state Kalman filter (on exact
# readings when the noise is 0) and the resmooth recovery law (the feed forward's; orbit_mpc,
# which follows its own plan, runs its re-planned recovery for it; optimal_tracking follows its
# own planned reference without recovery). orbit_mpc uses its default tuning: the noise-aware
# one whenever it sees a Kalman estimate.
# Run with:  ballplate study studies/hardware_frontier.yaml --out results/hardware_frontier
name: hardware_frontier
title: "Hardware frontier: orbit MPC, optimal tracking and feed forward on the rig"
description: >
  Quadrifolium r = 0.15 m, T_r = 3.5 s (14 s simulated), coupled plant, Kalman filter,
  recovery resmooth; grid: loop rate 200 / 1000 Hz, camera noise 0 / 1 mm, delay 0 / 1 sample,
  parameter mismatch none / z_p drawn with 10 % relative std (one draw), poke 0 / 0.5 m/s
  at t = 7 s.
base:
  plant: {model: coupled}
  controller: {tau: null, recovery: resmooth}
  setpoint: {kind: rose, r: 0.15}
  estimator: {kind: kalman}
  disturbances:
    - {kind: poke, time: 7.0, velocity: [0.5, 0.0]}
periods: [3.5]
controllers: [feedforward, optimal_tracking, orbit_mpc]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.sample_rate: [200, 1000]
  sensors.position.noise: [0.0, 0.001]
  controller.delay: [0, 1]
  plant.randomize.z_p: [0.0, 0.1]
  disturbances.0.velocity.0: [0.0, 0.5]
