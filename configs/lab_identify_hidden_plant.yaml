# Figure 3.28's scenario (feed-forward quadrifolium, r = 0.15 m) as a rig log for
# `ballplate identify` (docs/identify.md): the lab's loop of lab_feedforward_kalman_200hz.yaml
# (feed-forward, 200 Hz, one sample of delay, Kalman filter) on a plant that differs from Table 1.1: the ball mass and the plate inertia are drawn 10 %
# around their nominal values (seeded, so the hidden plant is the same on every machine; its
# values are in the run's trajectory.npz metadata). The camera takes a frame at every sample
# (200 Hz) with 1 mm of noise, the encoders count 4096 per revolution. One period of the
# quadrifolium, measured from the start. `simulate --export-measured` writes the log.
name: lab_identify_hidden_plant
seed: 7
duration: 6.0
plant:
  model: coupled
  randomize: {m_b: 0.1, I_p: 0.1}
controller:
  kind: feedforward
  sample_rate: 200        # Hz
  delay: 1                # samples
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
sensors:
  position: {noise: 0.001, rate: 200}   # m (std per axis), Hz
  angle: {counts_per_rev: 4096}
estimator:
  kind: kalman
metrics:
  discard_periods: 0
