"""The state layout the whole package shares: the plant state (1.2) and the loop's extended state.

Names only, no imports: the compiled loop (:mod:`ballplate_cli.loop.kernel`) reads
:data:`N_EXT` as a compile-time constant, so this module is part of the sources the loop's
compiled code depends on.
"""

#: Plant state components, in the order (1.2) every model right-hand side takes them
#: [m, m/s, rad, rad/s, m, m/s, rad, rad/s].
STATE_NAMES = ("x", "x_dot", "beta", "beta_dot", "y", "y_dot", "gamma", "gamma_dot")

#: Length of the loop's extended state ``z``: the plant state (8) in ``z[0:8]`` and the
#: controller's own states (2) in ``z[8:10]``.
N_EXT = len(STATE_NAMES) + 2

#: Length of a sampled loop's held command (what the actuator slot receives as ``u_cmd``): the
#: torque commands (2) in ``[0:2]``, the controller's recorded outputs (6) in ``[2:8]``, and in
#: ``[8:10]`` the axle rates the controller estimated at the sample (a sampled motor drive sets
#: its voltages from them).
HOLD_SIZE = 10
#: Where the held command carries the estimated (beta, gamma) axle rates [rad/s].
U_CMD_RATE = 8
