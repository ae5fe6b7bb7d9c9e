# Figure 3.28's scenario (feed-forward quadrifolium, r = 0.15 m, T_r = 6 s, coupled plant) on
# a rig with what the thesis's model leaves out: brushed DC motors behind a voltage limit,
# friction in the u-joint axles and rolling resistance of the ball. The controller still designs
# on the frictionless model and commands axle torques; the motor's firmware turns them into
# voltages. The motor and friction values are illustrative, not measured on the lab's rig.
name: rig_dc_motor_friction
plant:
  model: coupled
  friction:
    viscous: 0.01            # N m s/rad per axle
    coulomb: 0.02            # N m per axle
    axle_smoothing: 0.01     # rad/s: T_c tanh(rate / 0.01)
    rolling: 0.005           # rolling-resistance coefficient (force / m_b g)
    rolling_smoothing: 0.001 # m/s
controller:
  kind: feedforward
setpoint:
  kind: rose
  n: 2
  d: 1
  r: 0.15
  period: 6.0
actuator:
  model: dc_motor
  dc_motor:
    resistance: 2.0          # ohm
    inductance: 0.001        # H: L/R = 0.5 ms, neglected (quasi-static current)
    torque_constant: 0.025   # N m/A
    back_emf_constant: 0.025 # V s/rad
    gear_ratio: 17.68        # armature -> axle: gearbox 8 x crank lever 2.21
    voltage_max: 12.0        # V: at the axle stall 2.25 N m, no load 27 rad/s
    efficiency: 0.85
    current_max: 3.5         # A: the drive's limit, 1.315 N m at the axle (the thesis's 1.33)
