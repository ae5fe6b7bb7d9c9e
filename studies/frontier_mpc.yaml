# Past the thesis: the orbit MPC (orbit planned at a 1 % torque margin, time-varying MPC with
# |T| <= T_max online) against optimal_tracking (10 % margin, LQR), on all seven rose curves of
# the frontier study, T_r from 2 to 10 s, coupled nonlinear plant.
# Run with:  ballplate study studies/frontier_mpc.yaml --out results/frontier_mpc
# The first run solves one offline reference and transition per curve, period and margin
# (cached in ~/.cache/ballplate/optimal); reruns solve nothing.
name: frontier_mpc
title: "Frontier: orbit MPC against optimal tracking"
description: >
  Normalized LSED of optimal_tracking and orbit_mpc on rose curves with r = 0.15 m for T_r from
  2 to 10 s, coupled nonlinear plant, continuous-time controllers.
base:
  plant: {model: coupled}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
periods: "2:10:0.5"
controllers: [optimal_tracking, orbit_mpc]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
  - {label: "Dürer folium", n: 1, d: 2}
  - {label: "Trifolium", n: 3, d: 1}
  - {label: "Circle", n: 1, d: 1}
  - {label: "Limaçon trisectrix", n: 1, d: 3}
  - {label: "Rose n=2 d=3", n: 2, d: 3}
  - {label: "Rose n=3 d=5", n: 3, d: 5}
setpoint_panels: false
claims: false
