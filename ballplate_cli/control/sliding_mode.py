"""SISO sliding-mode control (thesis Section 3.2, (3.16)-(3.32), Table 3.2).

Per axis the output y1 = x cos(beta) + z_b sin(beta) (mirror y2 = y cos(gamma) - z_b sin(gamma))
has relative degree two; with the sliding variable s = e_dot + lam e (3.20) the law is
T = T_hat + T_tilde (3.30): T_hat cancels the known dynamics, T_hat = -(y_s_dd + lam y_s_dot + h +
P f) / (P g) with P, h generated from the symbolic derivation (ERRATA item 3) and f, g the
decoupled model's drift and input vectors (1.15)-(1.16); T_tilde = -sat(k_BL s) / (P g) with the
boundary-layer saturation BL_sat = k_BL BL_size. ``measurement: global`` (default, the thesis's
Simulink model; ERRATA clarification) measures y as the ball's true base-frame position from the
coupled geometry, ``plate`` uses the decoupled formula.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit

from ballplate_cli.control.base import Design, DesignInputs, Settings
from ballplate_cli.control.base import position_error_integral as state_rate  # noqa: F401
from ballplate_cli.fieldtypes import PosFloat, Section, _choice
from ballplate_cli.model.plant import (
    AXLE_CODES,
    ball_global,
    decoupled_axis1,
    decoupled_axis2,
    sliding_terms_axis1,
    sliding_terms_axis2,
)

Measurement = _choice(Literal["global", "plate"])


class SlidingSettings(Section):
    """SISO sliding-mode parameters (Section 3.2, Table 3.2), the ``controller.sliding`` section.

    Parameters
    ----------
    lam : float
        Sliding-surface slope lambda_1 of (3.20) [1/s].
    k_bl : float
        Linear gain on s_1 before the unity-slope saturation [N m s/m].
    bl_size : float
        Boundary-layer size: the value of s_1 at which the saturation starts [m/s].
    measurement : {'global', 'plate'}
        How y_1 and its rate are measured: ``'global'`` = the ball centre's true base-frame
        position from the coupled geometry (the thesis's Simulink model, ERRATA clarification),
        ``'plate'`` = the decoupled formula y_1 = x cos(beta) + z_b sin(beta).
    """

    lam: PosFloat = 2.0
    k_bl: PosFloat = 100.0
    bl_size: PosFloat = 0.001
    measurement: Measurement = "global"

    @property
    def bl_sat(self) -> float:
        """Saturated output BL_sat = k_BL * BL_size of the boundary layer (0.1 in Table 3.2)."""
        return self.k_bl * self.bl_size


#: Table 3.2 defaults.
DEFAULTS = SlidingSettings().model_dump()

#: The entry's ``controller.sliding`` section (:class:`~ballplate_cli.control.base.Settings`):
#: resolved for every kind (run ids); the measurement takes effect, and a global measurement
#: reads the coupled geometry (``plant.axle_order``) on any plant.
SETTINGS = Settings("sliding", SlidingSettings, always=True,
                    effective=lambda s: {"measurement": s.measurement},
                    reads_geometry=lambda s: s.measurement == "global")


def design(inputs: DesignInputs) -> Design:
    """cp = [plant parameters (8), axle code, lam, k_BL, BL_sat, 1.0 if global measurement]."""
    s = {**DEFAULTS, **{k: v for k, v in inputs.sliding.items() if v is not None}}
    cp = np.concatenate([inputs.params.vector(), [AXLE_CODES[inputs.axle_order], s["lam"], s["k_bl"],
                                                  s["k_bl"] * s["bl_size"],
                                                  1.0 if s["measurement"] == "global" else 0.0]])
    return Design(cp=cp.astype(np.float64), source="none",
                  info={"lam": float(s["lam"]), "k_bl": float(s["k_bl"]), "bl_size": float(s["bl_size"]),
                        "measurement": s["measurement"]})


#: The law keeps no state between calls (:func:`ballplate_cli.control.base.law_is_stateless`).
STATELESS_LAW = True


@njit(cache=True)
def law(t, z, ref, cp, u, aux, ws):
    """(3.30) on both axes; aux = [T_hat (2), T_tilde (2), s (2)]. ``ws``: >= 5 scratch floats."""
    lam = cp[9]
    k_bl = cp[10]
    bl_sat = cp[11]
    measure_global = cp[12] > 0.5
    gx = gy = gxd = gyd = 0.0
    if measure_global:
        ball_global(z, cp, int(cp[8]), ws)
        gx, gy, gxd, gyd = ws[0], ws[1], ws[2], ws[3]
    for i in range(2):
        o = 4 * i
        pos, vel, ang, rate = z[o], z[o + 1], z[o + 2], z[o + 3]
        if i == 0:
            sliding_terms_axis1(pos, vel, ang, rate, lam, cp, ws)
        else:
            sliding_terms_axis2(pos, vel, ang, rate, lam, cp, ws)
        P0, P1, h = ws[0], ws[1], ws[2]
        if measure_global:
            y_out = gx if i == 0 else gy
            y_rate = gxd if i == 0 else gyd
        else:
            y_out = ws[3]
            y_rate = ws[4]
        ys, ys_d, ys_dd = ref[6 * i], ref[6 * i + 1], ref[6 * i + 2]
        s = (ys_d - y_rate) + lam * (ys - y_out)
        if i == 0:
            decoupled_axis1(pos, vel, ang, rate, 0.0, cp, ws)
            f0, f1 = ws[0], ws[1]
            decoupled_axis1(pos, vel, ang, rate, 1.0, cp, ws)
        else:
            decoupled_axis2(pos, vel, ang, rate, 0.0, cp, ws)
            f0, f1 = ws[0], ws[1]
            decoupled_axis2(pos, vel, ang, rate, 1.0, cp, ws)
        g0 = ws[0] - f0
        gb = ws[1] - f1
        Pg = P0 * g0 + P1 * gb
        Pf = P0 * f0 + P1 * f1
        t_hat = -(ys_dd + lam * ys_d + h + Pf) / Pg
        ks = k_bl * s
        if ks > bl_sat:
            ks = bl_sat
        elif ks < -bl_sat:
            ks = -bl_sat
        t_tilde = -ks / Pg
        u[i] = t_hat + t_tilde
        aux[i] = t_hat
        aux[2 + i] = t_tilde
        aux[4 + i] = s
