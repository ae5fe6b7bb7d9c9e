"""FSFB with integral action (thesis Section 3.1, (3.4)-(3.15)).

Per axis T_i = -K_i [int e_p, e_p, e_p_dot, theta, theta_dot] with e_p = p_s - p (3.10): the
angle is regulated to zero (the controller's implied angular setpoint, Section 3.1.1). Gains
by LQR on the augmented model (3.6)-(3.8) with Q (3.14), R (3.15); they reproduce (3.12)-(3.13).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballplate_cli.control.base import Design, DesignInputs
from ballplate_cli.control.base import position_error_integral as state_rate  # noqa: F401
from ballplate_cli.control.lqr import design_gains


def design(inputs: DesignInputs) -> Design:
    """cp = [K1 (5), K2 (5)]."""
    g = inputs.gains
    gains = design_gains("integral", inputs.params, Q=g.get("Q"), R=g.get("R"), K1=g.get("K1"),
                         K2=g.get("K2"), axle_order=inputs.axle_order)
    return Design(cp=np.concatenate([gains.K1, gains.K2]).astype(np.float64), K1=gains.K1, K2=gains.K2,
                  source=gains.source)


#: The law keeps no state between calls (:func:`ballplate_cli.control.base.law_is_stateless`).
STATELESS_LAW = True


@njit(cache=True)
def law(t, z, ref, cp, u, aux, ws):
    """(3.10) on both axes; aux = [0, 0, T_1, T_2, 0, 0] (no feed-forward, no sliding variable)."""
    for i in range(2):
        o = 4 * i
        k = 5 * i
        e_p = ref[6 * i] - z[o]
        e_v = ref[6 * i + 1] - z[o + 1]
        tq = -(cp[k] * z[8 + i] + cp[k + 1] * e_p + cp[k + 2] * e_v + cp[k + 3] * z[o + 2]
               + cp[k + 4] * z[o + 3])
        u[i] = tq
        aux[i] = 0.0
        aux[2 + i] = tq
        aux[4 + i] = 0.0
