# Hardware study 3: a poke during the transient. The ball's velocity jumps by 0.2 m/s (x) at
# t = 3 s; with and without the re-smoothing recovery law (controller.recovery: resmooth
# re-applies the setpoint smoothing (3.3) from the disturbed state when the error
# |e_p + 0.2 s e_v| is 2 cm above its 0.25 s running mean). runs.csv gets peak_deviation [m] and recovery_time [s] per run.
# Run with:  ballplate study studies/hardware_poke.yaml --out results/hardware_poke
name: hardware_poke
title: "Hardware realism: a 0.2 m/s poke at t = 3 s, with and without recovery"
description: >
  Continuous-time controllers, ideal sensors, quadrifolium T_r = 6 s (24 s simulated, the
  steady-state LSED over the last 12 s); one poke of 0.2 m/s along x at t = 3 s.
base:
  plant: {model: coupled}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
  disturbances:
    - {kind: poke, time: 3.0, velocity: [0.2, 0.0]}
periods: [6]
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.recovery: [none, resmooth]
