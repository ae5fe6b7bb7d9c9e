# The reference of hardware_mismatch_mpc.yaml: the same rig and margins on the nominal plant
# (no mismatch), three camera-noise seeds.
# Run with:  ballplate study studies/hardware_mismatch_mpc_nominal.yaml --out results/hardware_mismatch_mpc_nominal
name: hardware_mismatch_mpc_nominal
title: "Orbit MPC on the noisy rig, nominal plant: the reference of the mismatch study"
description: >
  orbit_mpc (noise-aware tuning), 200 Hz, one sample of delay, 1 mm camera noise, Kalman
  filter, nominal plant; quadrifolium T_r = 3.5 and 3 s; planning margin 0.05 / 0.2 / 0.3 / 0.4;
  seeds 0-2 (camera noise).
base:
  plant: {model: coupled}
  controller: {tau: null, delay: 1, sample_rate: 200}
  setpoint: {kind: rose, r: 0.15}
  estimator: {kind: kalman}
  sensors: {position: {noise: 0.001}}
periods: [3.5, 3]
controllers: [orbit_mpc]
curves:
  - {label: "Quadrifolium", n: 2, d: 1}
claims: false
grid:
  controller.mpc.margin: [0.05, 0.2, 0.3, 0.4]
  seed: [0, 1, 2]
