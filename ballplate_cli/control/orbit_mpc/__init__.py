"""Orbit MPC: the optimal periodic orbit planned near the torque limit, tracked by a linear
time-varying MPC around it.

* :mod:`.periodic` - the coupled model linearised and discretised along the orbit, the periodic
  Riccati solution and the closed loop's Floquet multipliers.
* :mod:`.qp` - the condensed box-constrained QP of each sample phase and its compiled
  active-set solver.
* :mod:`.controller` - the settings (``controller.mpc``), the design and the compiled law.
"""
