# Figures 3.22 (step response) and 3.23 (T_beta, beta) - Step Response, SISO Sliding Mode.
# Thesis Section 3.2.2, Table 3.2 parameters: the response grows more active and breaks down.
# The caption gives no target; x_s = -0.15 m, y_s = 0 is assumed, the same step as
# Figures 3.6 and 3.27.
name: fig3_22_sliding_mode_step
plant:
  model: coupled
controller:
  kind: sliding_mode
  tau: null              # thesis value for the kind: 2 s (sweeps over controller.kind follow it)
  sliding:
    lam: 2.0
    k_bl: 100.0
    bl_size: 0.001
    measurement: global
setpoint:
  kind: step
  x: -0.15
  y: 0.0
initial_state: {x: 0.075, y: 0.075}
duration: 20.0
