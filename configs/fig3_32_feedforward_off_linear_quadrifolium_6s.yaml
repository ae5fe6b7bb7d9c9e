# Figures 3.32, 3.34 (e_x zoomed), 3.36 and 3.37 (T_beta - T_hat_beta) - Quadrifolium Response,
# Linear Plant Model, r = 0.15 m, T_r = 6 s, Feed Forward Turned Off.
# Thesis Section 3.3.3: the feed-forward controller's consistent setpoint vector and gains
# (3.53), (3.54), tau = 1 s, without the feed-forward torque, on the linear plant (1.19).
name: fig3_32_feedforward_off_linear_quadrifolium_6s
plant:
  model: linear
controller:
  kind: feedforward_off
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
duration: null          # default: 4 setpoint periods (follows setpoint.period in a sweep)
