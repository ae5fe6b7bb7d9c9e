# Figure 3.27 - Step Response, x_s = -0.15 m, FSFB With Feed Forward.
# Thesis Section 3.3.2: gains (3.53), (3.54), tau = 1 s; T_beta approaches the nonzero
# feed-forward torque (3.51, sign corrected by ERRATA item 2) while the error goes to zero.
name: fig3_27_feedforward_step
plant:
  model: coupled
controller:
  kind: feedforward
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
setpoint:
  kind: step
  x: -0.15
  y: 0.0
initial_state: {x: 0.075, y: 0.075}
duration: 20.0
