"""Frequency responses of the per-axis linear loop: the ball-to-angle dynamics (3.49) and the
closed loop of each linear-gain controller, from the position setpoint to the ball position.

Per axis (1.21)-(1.24) the plant is s X = A X + B U with X = [p, p_dot, theta, theta_dot]. With
R(s) the position setpoint and e = setpoint minus response (Table 3.1):

* ``integral`` (3.4): U = -K [(R - P)/s, R - P, s R - P_dot, Theta, Theta_dot];
* ``feedforward`` (3.33): U = T_hat + K [(R - P)/s, R - P, s R - P_dot, Theta_s - Theta,
  s Theta_s - Theta_dot] with the consistent angle Theta_s = G(s) R of (3.49) and
  T_hat = (s^2 - a21 - a23 G(s)) R / b2 of (3.47) (ERRATA item 2);
* ``feedforward_off``: the same with T_hat = 0.

Both are of the form U = u0(s) R + g(s)^T X, so P(s)/R(s) is one entry of
(s I - A - B g^T)^-1 B u0. For ``feedforward`` the linear plant tracks exactly: P/R = 1.
"""

from __future__ import annotations

import numpy as np

from ballplate_cli.setpoints.setpoint import AxisFilters, Setpoint


def ball_to_angle_response(filters: AxisFilters, w: np.ndarray) -> np.ndarray:
    """G(j w) = Theta_s / P_s of (3.49), (s^2 - alpha) / (gamma0 + kappa s^2) [rad/m]."""
    s = 1j * np.asarray(w, dtype=float)
    return (s * s - filters.alpha) / (filters.gamma0 + filters.kappa * s * s)


def closed_loop_response(kind: str, A: np.ndarray, B: np.ndarray, K: np.ndarray,
                         w: np.ndarray) -> np.ndarray:
    """P(j w) / R(j w) of one axis under ``kind`` with gain row ``K`` (module docstring).

    Parameters
    ----------
    kind : {'integral', 'feedforward', 'feedforward_off'}
    A, B : (4, 4), (4,)
        The axis's linear model.
    K : (5,)
        Its gain row.
    w : array of float
        Angular frequencies [rad/s], > 0.
    """
    filters = AxisFilters.from_axis(A, B)
    K = np.asarray(K, dtype=float)
    out = np.empty(np.size(w), dtype=complex)
    for i, wi in enumerate(np.atleast_1d(np.asarray(w, dtype=float))):
        s = 1j * wi
        if kind == "integral":
            g = np.array([K[0] / s + K[1], K[2], -K[3], -K[4]])
            u0 = -(K[0] / s + K[1] + K[2] * s)
        elif kind in ("feedforward", "feedforward_off"):
            G = ball_to_angle_response(filters, np.array([wi]))[0]
            g = -np.array([K[0] / s + K[1], K[2], K[3], K[4]])
            u0 = K[0] / s + K[1] + K[2] * s + K[3] * G + K[4] * s * G
            if kind == "feedforward":
                u0 += (s * s - filters.a21 - filters.a23 * G) / filters.b2
        else:
            raise ValueError(f"{kind!r} is not a linear-gain controller")
        M = s * np.eye(4) - A - np.outer(B, g)
        out[i] = np.linalg.solve(M, B * u0)[0]
    return out


def setpoint_frequencies(setpoint: Setpoint) -> np.ndarray:
    """Distinct angular frequencies |Im s_k| > 0 of the desired curve [rad/s], sorted."""
    s = np.concatenate([c.s for c in setpoint.desired])
    w = np.unique(np.round(np.abs(s.imag), 12))
    return w[w > 0]
