# Figures 3.33 and 3.35 (e_x zoomed) - Quadrifolium Response, Linear Plant Model, r = 0.15 m,
# T_r = 6 s, Feed Forward Kept On.
# Thesis Section 3.3.3: on the linear plant (1.19) the error decays like exp(-0.5 t) from the
# smoothed start (slowest closed-loop pole -0.50 1/s, see ERRATA); over the last two of four
# periods it is still about 2e-5 m.
name: fig3_33_feedforward_linear_quadrifolium_6s
plant:
  model: linear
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
