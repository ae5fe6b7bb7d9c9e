# Figures 3.20 (regulation response) and 3.21 (T_beta, beta) - Regulation Response,
# SISO Sliding Mode.
# Thesis Section 3.2.2, Table 3.2 parameters: the output y_1 settles but the plate keeps
# oscillating by about two degrees with the motors constantly active.
name: fig3_20_sliding_mode_regulation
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
  kind: regulation
initial_state: {x: 0.075, y: 0.075}
duration: 20.0
