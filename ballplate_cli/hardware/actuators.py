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
* ``torque_speed`` (optional, gear_ratio or linkage) - a voltage-limited DC motor given by two
  numbers: at motor speed w the available torque is stall (-1 - w / w0) <= T <= stall (1 - w / w0)
  (w0: no-load speed), within the continuous limit as well; w = n(theta) theta_dot.
* ``dc_motor`` - the motor from its electrical constants (``dc_motor:`` armature resistance R,
  inductance L, torque constant K_t, back-EMF constant K_e, total ratio N from armature to plate
  axle, supply voltage limit V_max, gear efficiency eta, optional drive current limit). The
  firmware turns the axle-torque command T into a voltage by the motor's static inverse,
  V = R T / (eta N K_t) + K_e N w_axle; the voltage saturates at +-V_max; the current is
  i = (V - K_e N w_axle) / R (clipped at the current limit, if any) and the axle torque
  eta N K_t i. Below the limits the axle gets exactly the command. At the voltage limit this is
  the ``torque_speed`` line with stall torque eta N K_t V_max / R and no-load axle speed
  V_max / (K_e N) (:func:`dc_motor_envelope`).
  ``dc_motor.drive`` says when the inverse is evaluated: ``continuous`` (default) at the present
  axle rate, so the axle gets the command exactly between samples too; ``sampled`` (needs
  ``controller.sample_rate``) once per controller sample, at the rate the controller estimated,
  and the voltage is held until the next sample, as a PWM drive whose duty the computer sets at
  each sample (and as the exported C code computes it). Between samples the axle torque then
  falls as the back-EMF rises, eta N K_t (V - K_e N w(t)) / R.
  **Quasi-static: the inductance is neglected.** The loop's state vector is fixed (8 plant + 2
  controller states), so the current is not a state: it is taken at its steady state for the
  present voltage and speed, which is exact as L -> 0. Valid when the electrical time constant
  L / R is much shorter than the electromechanical one, J R / (eta K_t K_e N^2) (J: the plate's
  inertia about the axle), and than the time over which the command changes (the controller's
  sample period, the closed loop's fastest time constant). ``design_actuator`` refuses a motor
  with L / R above a quarter of the electromechanical time constant (there the two poles
  merge and the current lags visibly); ``dc_motor_time_constants`` gives both. The armature's
  inertia is neglected too (massless, as the thesis assumes), and eta is a constant
  (direction-independent) efficiency.

Each axle has its own mechanism, treated in its own plane (the u-joint's other angle is
neglected in the geometry).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import mass_matrix
from ballplate_cli.model.state import HOLD_SIZE, U_CMD_RATE

ACTUATOR_MODELS = ("gear_ratio", "linkage", "dc_motor")
DEFAULT_ROD_LENGTH = 0.15  # m, assumption (not in the thesis)

AP_MODEL, AP_TMAX, AP_GEAR, AP_MOTOR_TMAX, AP_CRANK, AP_ARM, AP_ROD = 0, 1, 2, 3, 4, 5, 6
AP_DIR, AP_COMPENSATE, AP_TS_ON, AP_STALL, AP_NOLOAD, AP_RATIO_MAX = 7, 8, 9, 10, 11, 12
# dc_motor: R [ohm], L [H], K_t [N m/A], K_e [V s/rad], N [-], V_max [V], eta [-], i_max [A] (inf: none)
AP_R, AP_L, AP_KT, AP_KE, AP_N, AP_VMAX, AP_ETA, AP_IMAX = 13, 14, 15, 16, 17, 18, 19, 20
# dc_motor drive: 0 continuous (the inverse at the present rate), 1 sampled (set at each sample)
AP_DRIVE = 21
AP_SIZE = 22

#: ``actuator.dc_motor.drive``: how the firmware sets the motor voltage (index = ap[AP_DRIVE]).
DC_MOTOR_DRIVES = ("continuous", "sampled")

#: The ``actuator.dc_motor`` fields: (unit, lower bound, bound included, default; None: required).
#: ``back_emf_constant`` null means K_e = K_t (equal in SI units for an ideal motor);
#: ``current_max`` null means no current limit.
DC_MOTOR_FIELDS: dict[str, tuple[str, float, bool, float | None]] = {
    "resistance": ("ohm", 0.0, False, None),
    "inductance": ("H", 0.0, True, 0.0),
    "torque_constant": ("N m/A", 0.0, False, None),
    "back_emf_constant": ("V s/rad", 0.0, False, None),
    "gear_ratio": ("-", 0.0, False, None),
    "voltage_max": ("V", 0.0, False, None),
    "efficiency": ("-", 0.0, False, 1.0),
    "current_max": ("A", 0.0, False, None),
}
_DC_OPTIONAL = ("inductance", "back_emf_constant", "efficiency", "current_max")


def _dc_motor_values(cfg: dict | None) -> dict[str, float]:
    """The checked ``actuator.dc_motor`` values (back_emf_constant resolved, current_max inf
    when unlimited)."""
    if not isinstance(cfg, dict):
        raise ValueError("actuator.dc_motor must be a mapping of the motor's constants "
                         f"({', '.join(DC_MOTOR_FIELDS)}), got {cfg!r}")
    unknown = set(cfg) - set(DC_MOTOR_FIELDS) - {"drive"}
    if unknown:
        raise ValueError(f"actuator.dc_motor: unknown field(s) {', '.join(sorted(unknown))}; "
                         f"allowed: {', '.join(DC_MOTOR_FIELDS)}, drive")
    out = {}
    drive = cfg.get("drive", "continuous")
    if drive not in DC_MOTOR_DRIVES:
        raise ValueError(f"actuator.dc_motor.drive must be one of {', '.join(DC_MOTOR_DRIVES)}, got {drive!r}")
    cfg = {k: v for k, v in cfg.items() if k != "drive"}
    for key, (unit, lo, inclusive, default) in DC_MOTOR_FIELDS.items():
        v = cfg.get(key, default)
        if v is None and key in _DC_OPTIONAL:
            continue
        if v is None:
            raise ValueError(f"actuator.dc_motor.{key} [{unit}] is required for model dc_motor")
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and np.isfinite(v)
        if not ok or (v < lo if inclusive else v <= lo):
            raise ValueError(f"actuator.dc_motor.{key} must be a number {'>=' if inclusive else '>'} "
                             f"{lo:g} {unit}, got {v!r}")
        out[key] = float(v)
    if out["efficiency"] > 1.0:
        raise ValueError(f"actuator.dc_motor.efficiency must be <= 1, got {out['efficiency']!r}")
    out.setdefault("back_emf_constant", out["torque_constant"])
    out.setdefault("current_max", math.inf)
    out["drive"] = float(DC_MOTOR_DRIVES.index(drive))
    return out


def dc_motor_envelope(ap) -> tuple[float, float]:
    """(stall torque [N m], no-load speed [rad/s]) of a ``dc_motor`` at the voltage limit, at the
    plate axle: eta N K_t V_max / R and V_max / (K_e N)."""
    return (ap[AP_ETA] * ap[AP_N] * ap[AP_KT] * ap[AP_VMAX] / ap[AP_R],
            ap[AP_VMAX] / (ap[AP_KE] * ap[AP_N]))


def dc_motor_time_constants(ap, axle_inertia: float) -> tuple[float, float]:
    """(electrical L / R, electromechanical J R / (eta K_t K_e N^2)) [s] of a ``dc_motor``
    driving an axle of inertia J [kg m^2]."""
    return (ap[AP_L] / ap[AP_R],
            axle_inertia * ap[AP_R] / (ap[AP_ETA] * ap[AP_KT] * ap[AP_KE] * ap[AP_N] ** 2))


def design_actuator(cfg: dict | None, params: PlantParameters) -> np.ndarray:
    """Build the actuator parameter vector ``ap``.

    Parameters
    ----------
    cfg : dict or None
        The ``actuator`` section: ``model`` (gear_ratio | linkage), ``rod_length`` [m],
        ``crank_direction`` (outward | inward), ``compensate`` (bool), ``ratio_max`` (-),
        ``torque_speed: {stall_torque [N m], no_load_speed [rad/s]}`` or null,
        ``dc_motor: {resistance [ohm], inductance [H], torque_constant [N m/A],
        back_emf_constant [V s/rad], gear_ratio [-], voltage_max [V], efficiency [-],
        current_max [A]}`` (model dc_motor only; see :data:`DC_MOTOR_FIELDS`).
    params : PlantParameters
        ``torque_max`` [N m], ``motor_torque`` [N m], ``crank_length`` [m], ``half_width`` [m];
        the plate's inertia about the axles for the dc_motor's validity check.
    """
    cfg = dict(cfg or {})
    allowed = {"model", "rod_length", "crank_direction", "compensate", "ratio_max", "torque_speed",
               "dc_motor"}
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
    if model == "dc_motor":
        if ts is not None:
            raise ValueError("actuator.torque_speed does not apply to model dc_motor (its voltage limit "
                             "sets the torque-speed line); remove it")
        m = _dc_motor_values(cfg.get("dc_motor"))
        for key, slot in (("resistance", AP_R), ("inductance", AP_L), ("torque_constant", AP_KT),
                          ("back_emf_constant", AP_KE), ("gear_ratio", AP_N), ("voltage_max", AP_VMAX),
                          ("efficiency", AP_ETA), ("current_max", AP_IMAX), ("drive", AP_DRIVE)):
            ap[slot] = m[key]
        J = float(mass_matrix(params)[1, 1])
        tau_e, tau_m = dc_motor_time_constants(ap, J)
        if tau_e > 0.25 * tau_m:
            raise ValueError(f"actuator.dc_motor.inductance: the electrical time constant L/R = {tau_e:.3g} s "
                             f"is not small against the electromechanical one ({tau_m:.3g} s), which the "
                             "quasi-static motor model needs (L/R < a quarter of it)")
    elif cfg.get("dc_motor") is not None:
        raise ValueError(f"actuator.dc_motor applies only to model dc_motor, not {model}")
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
def dc_motor_voltage(torque, rate, ap):
    """The firmware's static inverse of the quasi-static motor: the voltage [V] that gives the axle
    torque [N m] at axle rate [rad/s], V = R T / (eta N K_t) + K_e N rate (before the limit)."""
    n = ap[AP_N]
    return ap[AP_R] * torque / (ap[AP_ETA] * n * ap[AP_KT]) + ap[AP_KE] * n * rate


def dc_motor_terminal_voltage(torque, rate, ap) -> np.ndarray:
    """The voltage [V] across a ``dc_motor`` that delivers the axle ``torque`` [N m] at axle
    ``rate`` [rad/s] (arrays): V = R T / (eta N K_t) + K_e N rate, the inverse of
    :func:`dc_motor_voltage_torque`; NaN where the current is at the drive's limit (the voltage
    is then not determined by the torque)."""
    torque = np.asarray(torque, dtype=np.float64)
    rate = np.asarray(rate, dtype=np.float64)
    n, kt, eta = ap[AP_N], ap[AP_KT], ap[AP_ETA]
    v = ap[AP_R] * torque / (eta * n * kt) + ap[AP_KE] * n * rate
    limited = np.abs(torque) >= eta * n * kt * ap[AP_IMAX] * (1.0 - 1e-9)
    return np.where(limited, np.nan, v)


@njit(cache=True)
def dc_motor_voltage_torque(v, rate, ap):
    """Axle torque [N m] of the quasi-static DC motor (L neglected) at terminal voltage v [V] and
    axle rate [rad/s]: the current i = (v - K_e N rate) / R within +-i_max, the torque eta N K_t i."""
    n = ap[AP_N]
    i_max = ap[AP_IMAX]
    current = min(i_max, max(-i_max, (v - ap[AP_KE] * n * rate) / ap[AP_R]))
    return ap[AP_ETA] * n * ap[AP_KT] * current


@njit(cache=True)
def dc_motor_torque(torque_cmd, inverse_rate, rate, ap):
    """Axle torque [N m] of the quasi-static DC motor for the command [N m]: the voltage of
    :func:`dc_motor_voltage` at ``inverse_rate`` [rad/s] (the rate the firmware set it from)
    saturated at +-V_max, then :func:`dc_motor_voltage_torque` at the axle's present ``rate``."""
    v_max = ap[AP_VMAX]
    v = min(v_max, max(-v_max, dc_motor_voltage(torque_cmd, inverse_rate, ap)))
    return dc_motor_voltage_torque(v, rate, ap)


@njit(cache=True)
def actuate(u_cmd, x, ap, u):
    """Axle torques u (2) [N m] the actuators deliver for the command u_cmd[0:2] [N m] at plant
    state x (8): angles x[2], x[6] and rates x[3], x[7] set the linkage ratio and motor speed.
    A sampled dc_motor drive also reads u_cmd[8:10] (:data:`U_CMD_RATE`): the axle rates
    [rad/s] the controller estimated at the last sample, from which its voltages were set."""
    for i in range(2):
        if ap[AP_MODEL] == 2.0:
            rate = x[3 + 4 * i]
            # a sampled drive set its voltage from the rate estimated at the last sample, carried
            # in u_cmd[U_CMD_RATE + i]; a continuous one follows the present rate
            inverse_rate = u_cmd[U_CMD_RATE + i] if ap[AP_DRIVE] == 1.0 else rate
            u[i] = dc_motor_torque(u_cmd[i], inverse_rate, rate, ap)
            continue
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


@njit(cache=True)
def torque_envelope(direction, X, ap, out):
    """The largest axle torque [N m] the actuators could deliver at each recorded state in the
    commanded direction: out[k, i] = |actuate(+-big, X[k])|[i] with the sign of direction[k, i]
    (direction (n, 2) commands or their signs, X (n, >= 8) plant states, out (n, 2)); +inf where
    the direction is 0 (nothing asked for, nothing to saturate)."""
    cmd = np.zeros(HOLD_SIZE)
    u = np.empty(2)
    x = np.empty(8)
    for k in range(X.shape[0]):
        for j in range(8):
            x[j] = X[k, j]
        for i in range(2):
            d = direction[k, i]
            cmd[i] = 0.0 if d == 0.0 else math.copysign(1e12, d)
            cmd[U_CMD_RATE + i] = x[3 + 4 * i]  # a full command saturates the voltage at any rate
        actuate(cmd, x, ap, u)
        for i in range(2):
            out[k, i] = math.inf if direction[k, i] == 0.0 else abs(u[i])
