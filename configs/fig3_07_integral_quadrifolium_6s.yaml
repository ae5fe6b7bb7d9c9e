# Figures 3.7 (time response) and 3.8 (ball path) - Quadrifolium Response, r = 0.15 m,
# T_r = 6 s, FSFB With Integral Action.
# Thesis Section 3.1.2: gains (3.12)-(3.15), tau = 1 s; rose curve (3.1)-(3.2) as corrected by
# ERRATA item 1 (n = 2, d = 1).
name: fig3_07_integral_quadrifolium_6s
plant:
  model: coupled
controller:
  kind: integral
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
duration: null          # default: 4 setpoint periods (follows setpoint.period in a sweep)
metrics:
  discard_periods: 2
