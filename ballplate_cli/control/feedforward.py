"""FSFB with feed-forward (thesis Section 3.3, (3.33)-(3.55)) and its ``_off`` variant (3.3.3).

Per axis T_i = T_hat_i + K_i e_i with e_i = [int e_p, e_p, e_p_dot, e_theta, e_theta_dot] (3.51),
the consistent angle setpoint theta_s from (3.49) and T_hat from (3.47) with the corrected sign
(ERRATA item 2), all carried by the setpoint's exponential sum. Gains by LQR on (3.39)-(3.40);
they reproduce (3.53)-(3.54). ``feedforward_off`` keeps the consistent setpoint and drops T_hat
(3.59).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballplate_cli.control.base import Design, DesignInputs
from ballplate_cli.control.base import position_error_integral as state_rate  # noqa: F401
from ballplate_cli.control.lqr import design_gains


def _design(inputs: DesignInputs, use_ff: bool) -> Design:
    g = inputs.gains
    gains = design_gains("feedforward", inputs.params, Q=g.get("Q"), R=g.get("R"), K1=g.get("K1"),
                         K2=g.get("K2"), axle_order=inputs.axle_order)
    cp = np.concatenate([gains.K1, gains.K2, [1.0 if use_ff else 0.0]]).astype(np.float64)
    return Design(cp=cp, K1=gains.K1, K2=gains.K2, source=gains.source)


def design(inputs: DesignInputs) -> Design:
    """cp = [K1 (5), K2 (5), 1.0] (feed-forward on)."""
    return _design(inputs, True)


def design_off(inputs: DesignInputs) -> Design:
    """cp = [K1 (5), K2 (5), 0.0] (feed-forward torque off, Section 3.3.3)."""
    return _design(inputs, False)


#: The law keeps no state between calls (:func:`ballplate_cli.control.base.law_is_stateless`).
STATELESS_LAW = True


@njit(cache=True)
def law(t, z, ref, cp, u, aux, ws):
    """(3.51): aux = [T_hat (2), -K e (2), 0, 0]."""
    use_ff = cp[10]
    for i in range(2):
        o = 4 * i
        k = 5 * i
        r = 6 * i
        e_p = ref[r] - z[o]
        e_v = ref[r + 1] - z[o + 1]
        e_a = ref[r + 3] - z[o + 2]
        e_r = ref[r + 4] - z[o + 3]
        kv = cp[k] * z[8 + i] + cp[k + 1] * e_p + cp[k + 2] * e_v + cp[k + 3] * e_a + cp[k + 4] * e_r
        t_hat = ref[r + 5] * use_ff
        u[i] = t_hat + kv
        aux[i] = t_hat
        aux[2 + i] = -kv
        aux[4 + i] = 0.0
