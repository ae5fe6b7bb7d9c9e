# Figures 3.29 (time response) and 3.31 (ball path) - Quadrifolium Response, r = 0.15 m,
# T_r = 3.75 s, FSFB With Feed Forward.
# Thesis Section 3.3.2: the most aggressive period shown; nonlinearity error is prominent.
name: fig3_29_feedforward_quadrifolium_3p75s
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
  period: 3.75
initial_state: {x: 0.075, y: 0.075}
duration: null          # default: 4 setpoint periods (follows setpoint.period in a sweep)
