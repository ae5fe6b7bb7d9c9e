# Figure 3.26 - Regulation Response, FSFB With Feed Forward.
# Thesis Section 3.3.2: gains (3.53), (3.54) from the same Q (3.14), R (3.15) as Section 3.1.2,
# tau = 1 s. beta_s and the feed-forward torque are zero, so the response equals Figure 3.5.
name: fig3_26_feedforward_regulation
plant:
  model: coupled
controller:
  kind: feedforward
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
setpoint:
  kind: regulation
initial_state: {x: 0.075, y: 0.075}
duration: 20.0
