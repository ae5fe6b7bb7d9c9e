# Quick end-to-end check of the study pipeline: the quadrifolium at T_r = 5 and 6 s,
# all three controllers, with a coarser fixed-step integrator (RK4, 4 ms; the default adaptive
# dopri5 would ignore dt).
# Run with:  ballplate study studies/smoke.yaml --out results/smoke
name: smoke
title: "Smoke study: quadrifolium at T_r = 5 and 6 s"
base:
  plant: {model: coupled}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
  integrator: {method: rk4, dt: 0.004}
periods: "5,6"
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1, figure: "Fig 4.1"}
claims: true
