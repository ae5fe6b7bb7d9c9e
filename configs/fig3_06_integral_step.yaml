# Figure 3.6 - Step Response, x_s = -0.15 m, FSFB With Integral Action.
# Thesis Section 3.1.2: the integrator supplies the steady torque that holds the ball at x_s.
# Only x_s is given in the text; y_s = 0 (the y response is "qualitatively equivalent" and not
# shown). Gains (3.12)-(3.15), tau = 1 s, start at x0 = y0 = 0.075 m.
name: fig3_06_integral_step
plant:
  model: coupled
controller:
  kind: integral
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
setpoint:
  kind: step
  x: -0.15
  y: 0.0
initial_state: {x: 0.075, y: 0.075}
duration: 20.0
