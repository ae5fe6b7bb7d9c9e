"""Torque-aware tracking: the offline periodic optimal reference and its compiled lookup.

* :mod:`.design` - the design inputs (:class:`TrackingDesign`) and the result
  (:class:`OptimalReference`).
* :mod:`.solver` - the CasADi/IPOPT multiple-shooting problem, warm starts and the disk cache.
* :mod:`.table` - packing the reference into a float64 parameter vector and the numba
  interpolation the compiled control law calls.
"""

from ballplate_cli.control.optimal_tracking.design import OptimalReference, TrackingDesign
from ballplate_cli.control.optimal_tracking.solver import solve_periods, solve_reference
from ballplate_cli.control.optimal_tracking.table import reference_at, reference_table

__all__ = ["OptimalReference", "TrackingDesign", "reference_at", "reference_table",
           "solve_periods", "solve_reference"]
