"""Hardware components of the closed loop (issue 9): sensors, estimators, disturbances,
recovery metrics, plate edges and angle stops, actuators, model mismatch and per-run seeds.

Each module holds one concept: a Python ``design_*`` function that turns a config section into a
flat float64 parameter vector, and numba-compiled hot functions that the loop kernel calls with
that vector (no allocation, no slicing). See ``README.md`` in this folder for the config fields.
"""
