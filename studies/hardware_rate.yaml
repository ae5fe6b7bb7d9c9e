# Hardware study 1: loop rate. Fastest stable T_r and normalized LSED at 6 s of each controller
# on the quadrifolium against the controller's sample rate, with one sample of computation
# delay (torques computed at sample k act from sample k + 1). Ideal sensors otherwise.
# Run with:  ballplate study studies/hardware_rate.yaml --out results/hardware_rate
name: hardware_rate
title: "Hardware realism: loop rate with one sample of delay"
description: >
  Sampled controllers (zero-order hold) at 25 to 1000 Hz, one sample of computation delay,
  thesis gains, coupled nonlinear plant, quadrifolium r = 0.15 m, T_r from 3 to 10 s.
base:
  plant: {model: coupled}
  controller: {tau: null, delay: 1}
  setpoint: {kind: rose, r: 0.15}
periods: "3:10:0.5"
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.sample_rate: [25, 50, 100, 200, 500, 1000]
