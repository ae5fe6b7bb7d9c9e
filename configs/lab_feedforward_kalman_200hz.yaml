# Figure 3.28's scenario (feed-forward quadrifolium, r = 0.15 m, T_r = 6 s, coupled plant) as
# the lab's computer would run it: sampled at 200 Hz with one sample of computation delay, a
# camera with 1 mm of white noise on the ball position, encoders with 4096 counts per revolution
# on the plate angles, and the steady-state Kalman filter for the velocities. The example of
# `ballplate export` (docs/export.md); the sensor values are illustrative, not the lab's.
name: lab_feedforward_kalman_200hz
plant:
  model: coupled
controller:
  kind: feedforward
  sample_rate: 200        # Hz
  delay: 1                # samples: torques computed at sample k act from sample k + 1
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
sensors:
  position: {noise: 0.001}          # m (std per axis)
  angle: {counts_per_rev: 4096}
estimator:
  kind: kalman
