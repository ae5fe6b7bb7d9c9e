"""The recovery laws a config may ask for (``controller.recovery``); light to import (the config
layer reads it without loading the compiled controllers).

* ``none``: no recovery; the controller keeps tracking as it was;
* ``resmooth``: the loop re-applies the setpoint smoothing (3.3) from the disturbed state
  (thesis Section 5.5), for the controllers that track the setpoint;
* ``replan``: the controller re-plans a dynamically consistent, torque-feasible way back onto
  its own planned orbit (``orbit_mpc``).

Each controller's registry entry says which of them it accepts and which law each one runs
(:attr:`ballplate_cli.control.base.ControllerType.recovery_laws`).
"""

RECOVERY_LAWS = ("none", "resmooth", "replan")
