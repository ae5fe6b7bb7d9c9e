"""Hardware components of the closed loop: sensors, estimators, disturbances, plate edges and
angle stops, actuators, model mismatch and per-run seeds (the recovery measures of a disturbed
run are in :mod:`ballplate_cli.analysis.recovery`).

Each module holds one concept: a Python ``design_*`` function that turns a config section into a
flat float64 parameter vector, and numba-compiled hot functions that the loop kernel calls with
that vector (no allocation, no slicing). See ``README.md`` in this folder for the config fields.
"""
