"""The setpoint as the compiled loop evaluates it: a packed exponential sum, cheap per call.

Every setpoint is f(t) = Re sum_k c_k exp(s_k t) (:mod:`ballplate_cli.setpoints.setpoint`), with
few distinct complex frequencies s_k = sigma_k + i omega_k: sigma is 0 or -1/tau (smoothing
(3.3)) and, for a rose curve, every omega_k is an integer multiple m_k of one base frequency
omega_0 (the rose's frequencies are (k +- 1) w with k = n/d rational). :func:`pack_setpoint`
finds omega_0 and the m_k; :func:`setpoint_eval` then needs one exp per distinct sigma and one
sin/cos pair per call, the harmonics following from the angle-addition (Chebyshev) recurrence
cos((m+1)x) = 2 cos x cos(mx) - cos((m-1)x). Setpoints whose frequencies are not commensurate
fall back to one exp and one sin/cos per term. Either way the result equals the direct sum to
rounding (a test checks 1e-13).

Packed layout (1D float64): ``[n_terms, omega_0, m_max, then per term sigma, omega, m, Re c[12],
Im c[12]]``; ``m_max < 0`` marks the direct (non-harmonic) form. The 12 components are axis i,
component j at index 6 i + j (``COMPONENTS``: pos, vel, acc, ang, ang_rate, torque_ff).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

HEADER = 3
TERM = 27
#: Highest harmonic the recurrence form accepts (beyond it: the direct form).
M_MAX = 64


def _harmonics(omega: np.ndarray) -> tuple[float, np.ndarray] | None:
    """(omega_0, m_k) with omega_k = m_k omega_0 for integer |m_k| <= M_MAX, or None."""
    nz = np.abs(omega[np.abs(omega) > 1e-12])
    if nz.size == 0:
        return 1.0, np.zeros(omega.size, dtype=np.int64)
    base = nz.min()
    for div in range(1, M_MAX + 1):  # omega_0 = base / div covers every rational ratio p/q, q <= M_MAX
        w0 = base / div
        m = np.round(omega / w0)
        if np.all(np.abs(m * w0 - omega) <= 1e-9 * max(1.0, np.abs(omega).max())) and np.abs(m).max() <= M_MAX:
            return float(w0), m.astype(np.int64)
    return None


def pack_setpoint(s: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """Pack ``Setpoint.coefficients()`` (s_k, coef[k, 12]) for :func:`setpoint_eval`."""
    s = np.asarray(s, dtype=complex)
    coef = np.asarray(coef, dtype=complex).reshape(s.size, 12)
    order = np.lexsort((s.imag, s.real))  # group equal sigma, so exp(sigma t) is computed once each
    s, coef = s[order], coef[order]
    harm = _harmonics(s.imag)
    if harm is None:
        w0, m, m_max = 1.0, np.zeros(s.size), -1.0
    else:
        w0, m = harm
        m_max = float(np.abs(m).max()) if m.size else 0.0
    out = np.empty(HEADER + TERM * s.size)
    out[0], out[1], out[2] = s.size, w0, m_max
    for k in range(s.size):
        o = HEADER + TERM * k
        out[o] = s[k].real
        out[o + 1] = s[k].imag
        out[o + 2] = m[k]
        out[o + 3:o + 15] = coef[k].real
        out[o + 15:o + 27] = coef[k].imag
    return out


#: Scratch floats :func:`setpoint_eval` needs in ``ws`` (cos and sin of m omega_0 t, m <= M_MAX).
SCRATCH = 2 * (M_MAX + 1)


@njit(cache=True)
def setpoint_eval(t, sp, ref, ws):
    """Write the 12 setpoint components at time t [s] into ``ref`` (see module docstring)."""
    n = int(sp[0])
    m_max = int(sp[2])
    for j in range(12):
        ref[j] = 0.0
    if m_max >= 0:
        th = sp[1] * t
        c1 = math.cos(th)
        s1 = math.sin(th)
        ws[0] = 1.0
        ws[M_MAX + 1] = 0.0
        if m_max >= 1:
            ws[1] = c1
            ws[M_MAX + 2] = s1
        for m in range(2, m_max + 1):
            ws[m] = 2.0 * c1 * ws[m - 1] - ws[m - 2]
            ws[M_MAX + 1 + m] = 2.0 * c1 * ws[M_MAX + m] - ws[M_MAX + m - 1]
    last_sigma = math.nan
    e = 0.0
    for k in range(n):
        o = HEADER + TERM * k
        sigma = sp[o]
        if sigma != last_sigma:
            e = math.exp(sigma * t) if sigma != 0.0 else 1.0
            last_sigma = sigma
        if m_max >= 0:
            m = int(sp[o + 2])
            if m >= 0:
                cw = ws[m]
                sw = ws[M_MAX + 1 + m]
            else:
                cw = ws[-m]
                sw = -ws[M_MAX + 1 - m]
        else:
            cw = math.cos(sp[o + 1] * t)
            sw = math.sin(sp[o + 1] * t)
        a = e * cw
        b = e * sw
        for j in range(12):
            ref[j] += sp[o + 3 + j] * a - sp[o + 15 + j] * b


@njit(cache=True)
def _evaluate_many(t, sp, out):
    ws = np.empty(SCRATCH)
    ref = np.empty(12)
    for i in range(t.shape[0]):
        setpoint_eval(t[i], sp, ref, ws)
        for j in range(12):
            out[i, j] = ref[j]


def evaluate(sp: np.ndarray, t) -> np.ndarray:
    """The packed setpoint at times ``t`` [s] as an array (len(t), 2, 6)."""
    t = np.ascontiguousarray(np.atleast_1d(np.asarray(t, dtype=float)))
    out = np.empty((t.size, 12))
    _evaluate_many(t, sp, out)
    return out.reshape(t.size, 2, 6)


def pack_pair(x, y) -> np.ndarray:
    """Pack two exponential sums (e.g. the desired x(t), y(t)) as components 0 and 6."""
    s = np.concatenate([x.s, y.s]).astype(complex)
    coef = np.zeros((s.size, 12), dtype=complex)
    coef[:x.s.size, 0] = x.c
    coef[x.s.size:, 6] = y.c
    return pack_setpoint(s, coef)
