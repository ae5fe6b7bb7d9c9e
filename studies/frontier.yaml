# Past the thesis: the torque-aware optimal_tracking controller against the thesis's
# three, on all seven rose curves of Chapter 4 and Appendix A, T_r from 2 to 10 s.
# Run with:  ballplate study studies/frontier.yaml --out results/frontier
# The first run solves one offline optimal reference (and transition) per curve and period
# (CasADi/IPOPT, cached in ~/.cache/ballplate/optimal); reruns solve nothing.
name: frontier
title: "Frontier: tracking at the torque limit"
description: >
  Normalized LSED of the integral, sliding-mode, feed-forward and optimal_tracking controllers on
  rose curves with r = 0.15 m for T_r from 2 to 10 s, coupled nonlinear plant. The report
  states the goals of the torque-aware controller with a verdict each.
base:
  plant: {model: coupled}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
periods: "2:10:0.5"
controllers: [integral, sliding_mode, feedforward, optimal_tracking]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
  - {label: "Dürer folium", n: 1, d: 2}
  - {label: "Trifolium", n: 3, d: 1}
  - {label: "Circle", n: 1, d: 1}
  - {label: "Limaçon trisectrix", n: 1, d: 3}
  - {label: "Rose n=2 d=3", n: 2, d: 3}
  - {label: "Rose n=3 d=5", n: 3, d: 5}
setpoint_panels: false
claims: true
