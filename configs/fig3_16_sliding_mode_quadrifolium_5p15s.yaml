# Figures 3.16 (output vs state), 3.17 (T_beta, beta), 3.18 (nullifying torque) and 3.19 (s_1) -
# Quadrifolium Response, r = 0.15 m, T_r = 5.15 s, SISO Sliding Mode.
# Thesis Section 3.2.2: with the Table 3.2 parameters the internal oscillations grow until the
# nullifying torque saturates T_beta and the system leaves the sliding surface (unstable run).
name: fig3_16_sliding_mode_quadrifolium_5p15s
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
  period: 5.15
initial_state: {x: 0.075, y: 0.075}
duration: null          # default: 4 setpoint periods (follows setpoint.period in a sweep)
