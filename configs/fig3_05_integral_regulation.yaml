# Figure 3.5 - Regulation Response, FSFB With Integral Action.
# Thesis Section 3.1.2 (control law 3.1.1): LQR gains from Q (3.14), R (3.15) -> K1 (3.12),
# K2 (3.13); setpoint smoothing (3.3) with tau = 1 s. Ball released at rest from
# x0 = y0 = 0.075 m (Chapter 3 intro) and brought to the origin.
name: fig3_05_integral_regulation
plant:
  model: coupled
controller:
  kind: integral
  tau: null              # thesis value for the kind: 1 s (sweeps over controller.kind follow it)
  gains: {Q: null, R: null}   # null = thesis Q (3.14), R (3.15)
setpoint:
  kind: regulation
initial_state: {x: 0.075, y: 0.075}
duration: 20.0
