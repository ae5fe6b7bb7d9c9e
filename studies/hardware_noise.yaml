# Hardware study 2: position-sensor noise. Normalized LSED at T_r = 6 s of each controller
# against the camera's white position noise (std per axis), with a finite-difference velocity
# estimate (20 Hz low-pass) or the steady-state Kalman filter, at 200 Hz; with the thesis's LQR
# weight R (3.15) and with R 1000x larger (a slower loop that a noisy camera needs); three noise
# seeds per setting.
# Run with:  ballplate study studies/hardware_noise.yaml --out results/hardware_noise
name: hardware_noise
title: "Hardware realism: position noise and velocity estimation"
description: >
  Controller at 200 Hz, no delay; the controller sees noisy ball positions (0 to 5 mm std) and
  exact plate angles; velocities from finite differences or a Kalman filter; quadrifolium,
  T_r = 6 s, seeds 0-2; LQR weight R = 93.8262 (thesis, 3.15) or 93826.2 (1000x; the
  sliding-mode controller does not use it).
base:
  plant: {model: coupled}
  controller: {tau: null, sample_rate: 200}
  setpoint: {kind: rose, r: 0.15}
periods: [6]
controllers: [integral, sliding_mode, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  sensors.position.noise: [0.0, 0.0005, 0.001, 0.002, 0.005]
  estimator.kind: [finite_difference, kalman]
  controller.gains.R: [93.8262, 93826.2]
  seed: [0, 1, 2]
