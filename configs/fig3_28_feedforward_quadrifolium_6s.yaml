# Figures 3.28 (time response) and 3.30 (ball path) - Quadrifolium Response, r = 0.15 m,
# T_r = 6 s, FSFB With Feed Forward.
# Thesis Section 3.3.2: gains (3.53), (3.54), tau = 1 s, dynamically consistent beta_s (the
# particular solution of (3.49)) and feed-forward torque (3.51, ERRATA item 2).
name: fig3_28_feedforward_quadrifolium_6s
plant:
  model: coupled
controller:
  kind: feedforward
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
duration: null          # default: 4 setpoint periods (follows setpoint.period in a sweep)
