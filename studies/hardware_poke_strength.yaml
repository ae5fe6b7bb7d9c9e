# Hardware study 3c: how hard a poke each controller survives. The ball's velocity jumps by
# 0.1-0.5 m/s along x at t = 3 s (transient) or 7 s (steady state), with and without the
# re-smoothing recovery law (controller.recovery: resmooth, its default trigger: the error
# |e_p + 0.2 s e_v| 2 cm above its 0.25 s running mean). runs.csv gets peak_deviation [m] and
# recovery_time [s] per run; the grid fields index the base's disturbance list.
# Run with:  ballplate study studies/hardware_poke_strength.yaml --out results/hardware_poke_strength
name: hardware_poke_strength
title: "Hardware realism: poke strength, with and without recovery"
description: >
  Continuous-time controllers, ideal sensors, quadrifolium T_r = 6 s (24 s simulated, the
  steady-state LSED over the last 12 s); one poke along x of 0.1 to 0.5 m/s at t = 3 or 7 s.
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
  disturbances.0.velocity.0: [0.1, 0.2, 0.3, 0.4, 0.5]
  disturbances.0.time: [3.0, 7.0]
  controller.recovery: [none, resmooth]
