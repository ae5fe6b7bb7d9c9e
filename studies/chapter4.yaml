# Chapter 4 of the thesis: normalized LSED studies (Figs 4.1-4.3).
# Run with:  ballplate study studies/chapter4.yaml --out results/chapter4
# Thesis gains and per-kind smoothing time constants (tau unset: integral 1 s, sliding mode 2 s,
# feed forward 1 s); coupled nonlinear plant; 4 periods simulated, the first 2 discarded.
name: chapter4
title: "Chapter 4: normalized LSED studies"
description: >
  Normalized lock-step Euclidean distance (2.4) of the three controllers of Chapter 3 on rose
  curves with r = 0.15 m, for T_r from 3 to 10 s, on the coupled nonlinear plant.
base:
  plant: {model: coupled}
  controller: {tau: null}
  setpoint: {kind: rose, r: 0.15}
periods: "3:10:0.25"
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1, figure: "Fig 4.1"}
  - {label: "Dürer folium", n: 1, d: 2, figure: "Fig 4.2"}
  - {label: "Trifolium", n: 3, d: 1, figure: "Fig 4.3"}
setpoint_panels: false
claims: true
refine_edges: 0.02   # resample each stability edge at 0.02 s (the thesis: "a higher density of periods may be necessary")
