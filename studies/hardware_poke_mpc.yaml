# The orbit MPC poked on the rig: 0.5 m/s along x at t = 3 or 7 s, quadrifolium at T_r = 6, 3.5
# and 3 s, sampled at 200 Hz with one sample of delay and the Kalman filter, on exact readings and
# on a camera with 1 mm of noise; without recovery and with the re-planned recovery (replan), at
# the default planning margin and at the mismatch study's 0.4, with the Kalman filter's default
# ball process noise (0.1 m/s^2) and with 1 m/s^2. runs.csv has peak_deviation [m] and
# recovery_time [s] per run; docs/orbit-mpc.md tabulates them.
# Run with:  ballplate study studies/hardware_poke_mpc.yaml --out results/hardware_poke_mpc --jobs 2
name: hardware_poke_mpc
title: "Orbit MPC: 0.5 m/s pokes with and without the re-planned recovery"
description: >
  orbit_mpc, quadrifolium r = 0.15 m, 14 s simulated, coupled plant, 200 Hz, one sample of
  delay, Kalman filter; grid: recovery none / replan, planning margin 0.01 / 0.4, camera noise
  0 / 1 mm, Kalman ball process noise 0.1 / 1 m/s^2, poke time 3 / 7 s.
base:
  plant: {model: coupled}
  controller: {tau: null, sample_rate: 200, delay: 1}
  setpoint: {kind: rose, r: 0.15}
  estimator: {kind: kalman}
  duration: 14
  disturbances:
    - {kind: poke, time: 7.0, velocity: [0.5, 0.0]}
periods: [6, 3.5, 3]
controllers: [orbit_mpc]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.recovery: [none, replan]
  controller.mpc.margin: [0.01, 0.4]
  sensors.position.noise: [0.0, 0.001]
  estimator.process_noise.ball: [0.1, 1.0]
  disturbances.0.time: [3.0, 7.0]
