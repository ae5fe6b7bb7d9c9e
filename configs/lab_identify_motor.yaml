# Figure 3.28's scenario (feed-forward quadrifolium, r = 0.15 m) as a rig log for fitting the
# DC motors' constants with `ballplate identify` (docs/identify.md): the lab's loop of
# lab_feedforward_kalman_200hz.yaml (200 Hz, one sample of delay, Kalman filter, 1 mm camera at
# every sample, 4096-count encoders) driving the axles through the brushed motors of
# rig_dc_motor_friction.yaml (without its current limit, so every logged voltage is known, and
# without friction). The drive is a PWM drive set at each sample from the estimated plate rates
# and held (`drive: sampled`). `simulate --export-measured` writes the log with the voltages
# V_beta, V_gamma. The motor constants here are the true ones the fit must find; start the fit
# elsewhere with `identify --set`.
name: lab_identify_motor
seed: 3
duration: 6.0
plant:
  model: coupled
controller:
  kind: feedforward
  sample_rate: 200        # Hz
  delay: 1                # samples
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
initial_state: {x: 0.075, y: 0.075}
sensors:
  position: {noise: 0.001, rate: 200}   # m (std per axis), Hz
  angle: {counts_per_rev: 4096}
estimator:
  kind: kalman
actuator:
  model: dc_motor
  dc_motor:
    resistance: 2.0          # ohm
    inductance: 0.001        # H: L/R = 0.5 ms, neglected (quasi-static current)
    torque_constant: 0.025   # N m/A
    back_emf_constant: 0.025 # V s/rad
    gear_ratio: 17.68        # armature -> axle: gearbox 8 x crank lever 2.21
    voltage_max: 12.0        # V
    efficiency: 0.85
    drive: sampled           # the voltage set at each sample and held
metrics:
  discard_periods: 0
