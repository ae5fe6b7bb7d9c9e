"""Actuators: from the controller's torque command to the torque on the plate axles
(``actuator:``; thesis Section 2.4, Fig 2.2).

* ``gear_ratio`` (default) - the thesis's model: the motor acts through a constant gear ratio
  G = half-width / crank = 0.25 / 0.113 = 2.21, so the axle torque is the command saturated at
  ``torque_max`` (1.33 N m = 0.6 N m x 2.21, ERRATA item 5). Exactly today's saturation.
* ``linkage`` - the crank (length r_c = 0.113 m) and connecting rod (length L) of Fig 2.2, in the
  plane normal to the axle: the rod joins the crank tip C to the plate at distance a (the
  half-width, 0.25 m) from the axle, P = a (cos theta, sin theta). The thesis says only that
  crank and rod are at 90 degrees when the plate is level; we assume the rod is then vertical
  (normal to the level plate) and the crank horizontal, with the motor shaft at
  M = (a - d r_c, -L) (d = +1: the crank points outward, away from the axle; -1: inward).
  The rod length L is not given in the thesis: ``rod_length``, default 0.15 m (an assumption).
  With massless links (thesis's assumption) virtual work gives T_axle = n(theta) T_motor with
  n = d dphi/dtheta = d [(P - C) . dP/dtheta] / [(P - C) . dC/dphi]; at theta = 0,
  n = a / r_c = 2.21 for any L. The motor saturates at its continuous torque (0.6 N m).
  By default the controller's firmware converts its axle-torque command with the constant
  ratio G (as the thesis designs), so n(theta) != G is a model error; ``compensate: true``
  divides by n(theta) instead. Beyond the toggle position (rod and crank aligned) the
  ratio is capped at ``ratio_max`` (default 10 G).
* ``torque_speed`` (optional, either model) - a voltage-limited DC motor: at motor speed w the
  available torque is stall (-1 - w / w0) <= T <= stall (1 - w / w0) (w0: no-load speed),
  within the continuous limit as well; w = n(theta) theta_dot.

Each axle has its own mechanism, treated in its own plane (the u-joint's other angle is
neglected in the geometry).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ballplate_cli.model.params import PlantParameters

ACTUATOR_MODELS = ("gear_ratio", "linkage")
DEFAULT_ROD_LENGTH = 0.15  # m, assumption (not in the thesis)

AP_MODEL, AP_TMAX, AP_GEAR, AP_MOTOR_TMAX, AP_CRANK, AP_ARM, AP_ROD = 0, 1, 2, 3, 4, 5, 6
AP_DIR, AP_COMPENSATE, AP_TS_ON, AP_STALL, AP_NOLOAD, AP_RATIO_MAX = 7, 8, 9, 10, 11, 12
AP_SIZE = 13


def design_actuator(cfg: dict | None, params: PlantParameters) -> np.ndarray:
    """Build the actuator parameter vector ``ap``.

    Parameters
    ----------
    cfg : dict or None
        The ``actuator`` section: ``model`` (gear_ratio | linkage), ``rod_length`` [m],
        ``crank_direction`` (outward | inward), ``compensate`` (bool), ``ratio_max`` (-),
        ``torque_speed: {stall_torque [N m], no_load_speed [rad/s]}`` or null.
    params : PlantParameters
        ``torque_max`` [N m], ``motor_torque`` [N m], ``crank_length`` [m], ``half_width`` [m].
    """
    cfg = dict(cfg or {})
    allowed = {"model", "rod_length", "crank_direction", "compensate", "ratio_max", "torque_speed"}
    unknown = set(cfg) - allowed
    if unknown:
        raise ValueError(f"actuator: unknown field(s) {', '.join(sorted(unknown))}; "
                         f"allowed: {', '.join(sorted(allowed))}")
    model = cfg.get("model", "gear_ratio")
    if model not in ACTUATOR_MODELS:
        raise ValueError(f"actuator.model must be one of {', '.join(ACTUATOR_MODELS)}, got {model!r}")
    direction = cfg.get("crank_direction", "outward")
    if direction not in ("outward", "inward"):
        raise ValueError(f"actuator.crank_direction must be outward or inward, got {direction!r}")
    ap = np.zeros(AP_SIZE)
    ap[AP_MODEL] = ACTUATOR_MODELS.index(model)
    ap[AP_TMAX] = params.torque_max
    ap[AP_GEAR] = params.half_width / params.crank_length
    ap[AP_MOTOR_TMAX] = params.motor_torque
    ap[AP_CRANK] = params.crank_length
    ap[AP_ARM] = params.half_width
    ap[AP_DIR] = 1.0 if direction == "outward" else -1.0
    ap[AP_COMPENSATE] = 1.0 if cfg.get("compensate", False) else 0.0
    for key, slot, default in (("rod_length", AP_ROD, DEFAULT_ROD_LENGTH),
                               ("ratio_max", AP_RATIO_MAX, 10.0 * ap[AP_GEAR])):
        v = cfg.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise ValueError(f"actuator.{key} must be a number > 0, got {v!r}")
        ap[slot] = float(v)
    ts = cfg.get("torque_speed")
    if ts is not None:
        for key, slot in (("stall_torque", AP_STALL), ("no_load_speed", AP_NOLOAD)):
            v = ts.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"actuator.torque_speed.{key} must be a number > 0, got {v!r}")
            ap[slot] = float(v)
        ap[AP_TS_ON] = 1.0
    return ap


@njit(cache=True)
def linkage_motor_angle(theta, ap):
    """Crank angle phi [rad] (0 when the plate is level) that closes the linkage at plate
    angle theta [rad]; beyond the toggle position the toggle angle."""
    a, rc, L, d = ap[AP_ARM], ap[AP_CRANK], ap[AP_ROD], ap[AP_DIR]
    dx = a * math.cos(theta) - (a - d * rc)
    dy = a * math.sin(theta) + L
    dist = math.hypot(dx, dy)
    c = d * (dist * dist + rc * rc - L * L) / (2.0 * rc * dist)
    c = min(1.0, max(-1.0, c))
    phi = math.atan2(dy, dx) - math.acos(c)
    return math.atan2(math.sin(phi), math.cos(phi))


@njit(cache=True)
def linkage_ratio(theta, ap):
    """Effective ratio n(theta) = T_axle / T_motor of the crank-rod linkage (= a / r_c at 0)."""
    a, rc, L, d = ap[AP_ARM], ap[AP_CRANK], ap[AP_ROD], ap[AP_DIR]
    phi = linkage_motor_angle(theta, ap)
    px, py = a * math.cos(theta), a * math.sin(theta)
    cx = a - d * rc + d * rc * math.cos(phi)
    cy = -L + d * rc * math.sin(phi)
    rx, ry = px - cx, py - cy
    num = rx * (-a * math.sin(theta)) + ry * (a * math.cos(theta))
    den = rx * (-d * rc * math.sin(phi)) + ry * (d * rc * math.cos(phi))
    rmax = ap[AP_RATIO_MAX]
    if abs(den) * rmax <= abs(num):
        return rmax
    n = d * num / den
    return min(rmax, max(0.0, n))


@njit(cache=True)
def actuate(u_cmd, x, ap, u):
    """Axle torques u (2) [N m] the actuators deliver for the command u_cmd (2) [N m] at plant
    state x (8): angles x[2], x[6] and rates x[3], x[7] set the linkage ratio and motor speed."""
    for i in range(2):
        if ap[AP_MODEL] == 0 and ap[AP_TS_ON] < 0.5:
            tmax = ap[AP_TMAX]
            u[i] = min(tmax, max(-tmax, u_cmd[i]))
            continue
        if ap[AP_MODEL] == 0:
            n = ap[AP_GEAR]
            assumed = n
            tm_max = ap[AP_TMAX] / n
        else:
            n = linkage_ratio(x[2 + 4 * i], ap)
            assumed = n if ap[AP_COMPENSATE] > 0.5 else ap[AP_GEAR]
            tm_max = ap[AP_MOTOR_TMAX]
        tm = u_cmd[i] / assumed
        tm = min(tm_max, max(-tm_max, tm))
        if ap[AP_TS_ON] > 0.5:
            w = n * x[3 + 4 * i] / ap[AP_NOLOAD]
            tm = min(ap[AP_STALL] * (1.0 - w), max(ap[AP_STALL] * (-1.0 - w), tm))
        u[i] = n * tm
