# Figures 3.12 (output vs state), 3.13 (ball path), 3.14 (s_1) and 3.15 (T_beta, beta) -
# Quadrifolium Response, r = 0.15 m, T_r = 6 s, SISO Sliding Mode.
# Thesis Section 3.2.2, parameters of Table 3.2 (tau = 2 s, lambda_1 = 2, k_BL = 100,
# BL_size = 0.001, so BL_sat = 0.1). Outputs measured as the ball's global position from the
# coupled geometry (ERRATA clarification).
name: fig3_12_sliding_mode_quadrifolium_6s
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
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
duration: null          # default: 4 setpoint periods (follows setpoint.period in a sweep)
