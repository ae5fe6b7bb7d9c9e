# Appendix A of the thesis: additional normalized LSED studies (Figs A.1-A.4).
# Run with:  ballplate study studies/appendix_a.yaml --out results/appendix_a
# Same set-up as studies/chapter4.yaml; Figs A.3 and A.4 also get their setpoint-curve panel (a).
name: appendix_a
title: "Appendix A: additional normalized LSED studies"
description: >
  Normalized lock-step Euclidean distance (2.4) of the three controllers of Chapter 3 on further
  rose curves with r = 0.15 m, for T_r from 3 to 10 s, on the coupled nonlinear plant.
base:
  plant: {model: coupled}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
periods: "3:10:0.25"
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Circle", n: 1, d: 1, figure: "Fig A.1"}
  - {label: "Limaçon trisectrix", n: 1, d: 3, figure: "Fig A.2"}
  - {label: "Rose n=2 d=3", n: 2, d: 3, figure: "Fig A.3", setpoint_panel: true}
  - {label: "Rose n=3 d=5", n: 3, d: 5, figure: "Fig A.4", setpoint_panel: true}
setpoint_panels: false
claims: true
