"""The reference as a flat float64 parameter vector, and its periodic interpolation (numba).

Layout of the vector ``cp`` (what :func:`reference_table` returns and :func:`reference_at` reads):

    cp[0] = N (number of grid points), cp[1] = T_r [s],
    then N rows of 11 floats: t_k [s], s_k (8 states, order (1.2)), u_k (2 torques [N m]).

The grid is uniform, t_k = k T_r / N, and periodic (point N is point 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ballplate_cli.control.optimal_tracking.design import OptimalReference

#: Floats per grid row: t, 8 states, 2 torques.
ROW = 11
HEADER = 2


def reference_table(result: OptimalReference) -> np.ndarray:
    """Pack ``result`` into the 1-D float64 vector described in the module docstring."""
    n = result.t.size
    if n == 0 or not result.ok:
        raise ValueError(f"cannot tabulate a failed optimal reference ({result.message})")
    rows = np.column_stack([result.t, result.state, result.torque])
    return np.concatenate([[float(n), float(result.period)], rows.ravel()]).astype(np.float64)


@njit(cache=True)
def interpolate_rows(src_a, a, src_b, b, s, h, out_x, out_u):
    """Between the table rows at offsets ``a`` (in ``src_a``) and ``b`` (in ``src_b``), at the
    fraction ``s`` of an interval of ``h`` [s]: cubic Hermite positions (x, beta, y, gamma) from
    the stored positions and rates, the rates as its derivative; linear torques."""
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    d00 = (6 * s**2 - 6 * s) / h
    d10 = 3 * s**2 - 4 * s + 1
    d01 = (-6 * s**2 + 6 * s) / h
    d11 = 3 * s**2 - 2 * s
    for j in range(0, 8, 2):
        p0 = src_a[a + 1 + j]
        v0 = src_a[a + 2 + j]
        p1 = src_b[b + 1 + j]
        v1 = src_b[b + 2 + j]
        out_x[j] = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
        out_x[j + 1] = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
    for j in range(2):
        out_u[j] = (1 - s) * src_a[a + 9 + j] + s * src_b[b + 9 + j]


@njit(cache=True)
def reference_at(t, cp, out_x, out_u):
    """Reference state and torque at time ``t`` [s] (periodic in T_r).

    Positions (x, beta, y, gamma) are cubic Hermite interpolants of the stored positions and
    rates; the rates are that interpolant's derivative (so they are consistent with it and
    equal the stored rates at grid points); torques are linear (as in the shooting problem).

    Parameters
    ----------
    t : float
        Time [s].
    cp : ndarray
        Vector from :func:`reference_table`.
    out_x : ndarray (8,)
        Receives the reference state.
    out_u : ndarray (2,)
        Receives the reference torques [N m].
    """
    n = int(cp[0])
    period = cp[1]
    h = period / n
    tau = t - period * math.floor(t / period)
    k = int(tau / h)
    if k >= n:
        k = n - 1
    s = (tau - k * h) / h
    k1 = k + 1 if k + 1 < n else 0
    interpolate_rows(cp, HEADER + ROW * k, cp, HEADER + ROW * k1, s, h, out_x, out_u)
