"""Physical parameters of the ball-and-plate plant (thesis Table 1.1 and Section 2.4).

All values are SI. ``PlantParameters`` is a frozen dataclass so a parameter set can be hashed,
compared and passed unchanged through a sweep; use :meth:`PlantParameters.replace` (or the YAML
``plant.params`` overrides) to change a value.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

#: Order in which parameters are passed to the generated numeric code.
PARAM_ORDER = ("r_b", "m_b", "z_b", "z_p", "m_p", "I_p", "I_pzz", "g")


#: Physical range ``(lo, hi, unit)`` of each parameter. Generous (a mass from a milligram to a
#: tonne, a length from a micrometre to 100 m), so every real plant fits, while the model, its
#: linearization and the LQR design stay in finite arithmetic (1e308 kg would not).
PARAM_BOUNDS: dict[str, tuple[float, float, str]] = {
    "r_b": (1e-6, 100.0, "m"),
    "m_b": (1e-6, 1e3, "kg"),
    "z_b": (1e-6, 100.0, "m"),
    "z_p": (1e-6, 100.0, "m"),
    "m_p": (1e-6, 1e3, "kg"),
    "I_p": (1e-12, 1e7, "kg m^2"),
    "I_pzz": (1e-12, 1e7, "kg m^2"),
    "g": (1e-3, 1e3, "m/s^2"),
    "torque_max": (1e-6, 1e6, "N m"),
    "motor_torque": (1e-6, 1e6, "N m"),
    "crank_length": (1e-6, 100.0, "m"),
    "half_width": (1e-6, 100.0, "m"),
}


def param_range_error(name: str, value: float) -> str | None:
    """``"must be between 1e-06 and 1000 kg, got 1e+308"`` when ``value`` is outside
    :data:`PARAM_BOUNDS` of parameter ``name``; ``None`` when it is inside (or unbounded)."""
    if name not in PARAM_BOUNDS:
        return None
    lo, hi, unit = PARAM_BOUNDS[name]
    if lo <= value <= hi:
        return None
    return f"must be between {lo:g} and {hi:g} {unit}, got {value:g}"


@dataclass(frozen=True)
class PlantParameters:
    """Ball-and-plate parameters (Table 1.1, Section 2.4, ERRATA items 4, 5, 7).

    Parameters
    ----------
    r_b : float
        Ball radius [m] (0.0195).
    m_b : float
        Ball mass [kg] (0.225). The ball is a solid sphere, inertia 2/5 m_b r_b^2.
    z_b : float
        Distance from the u-joint centre to the ball centre, along the plate normal [m] (0.122).
    z_p : float
        Distance from the u-joint centre to the plate centre of gravity [m] (0.0857).
    m_p : float
        Plate mass [kg] (3.98).
    I_p : float
        Plate moment of inertia about its x and y axes through its CG [kg m^2] (0.079;
        ERRATA item 4: the thesis prints the unit wrongly).
    I_pzz : float or None
        Plate moment of inertia about its normal [kg m^2]. Enters only the coupled model
        (ERRATA item 7). ``None`` means the thin-plate value 2 I_p (perpendicular-axis theorem).
    g : float
        Gravitational acceleration [m/s^2] (9.81).
    torque_max : float
        Saturation of each u-joint torque [N m] (1.33, Section 2.4 / ERRATA item 5).
    motor_torque : float
        Continuous motor torque [N m] (0.6), documentation of where ``torque_max`` comes from.
    crank_length : float
        Crank arm length [m] (0.113).
    half_width : float
        Half the plate width [m] (0.25): the ball is off the plate beyond |x| or |y| of this.
    """

    r_b: float = 0.0195
    m_b: float = 0.225
    z_b: float = 0.122
    z_p: float = 0.0857
    m_p: float = 3.98
    I_p: float = 0.079
    I_pzz: float | None = field(default=None)
    g: float = 9.81
    torque_max: float = 1.33
    motor_torque: float = 0.6
    crank_length: float = 0.113
    half_width: float = 0.25

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"plant parameter {f.name} must be a number, got {v!r}")
            if not math.isfinite(v) or v <= 0:  # (math: np.isfinite on a float costs ~1 us)
                raise ValueError(f"plant parameter {f.name} must be a positive finite number, got {v!r}")
            bad = param_range_error(f.name, v)
            if bad:
                raise ValueError(f"plant parameter {f.name} {bad}")

    @property
    def I_pzz_value(self) -> float:
        """Plate inertia about its normal actually used [kg m^2] (2 I_p when unset)."""
        return 2.0 * self.I_p if self.I_pzz is None else float(self.I_pzz)

    @property
    def gear_ratio(self) -> float:
        """Motor-to-u-joint gear ratio of the crank mechanism, half-width / crank (about 2.21)."""
        return self.half_width / self.crank_length

    def vector(self) -> np.ndarray:
        """Parameters in :data:`PARAM_ORDER`, as the generated numeric code takes them."""
        vals = self.as_dict()
        return np.array([float(vals[k]) for k in PARAM_ORDER], dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """Every parameter by name, in SI units, with ``I_pzz`` resolved."""
        # the fields are plain numbers: no need for dataclasses.asdict's deep copy (it made
        # this a tenth of a millisecond, and a run builds several vectors)
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["I_pzz"] = self.I_pzz_value
        return d

    def replace(self, **changes: float) -> "PlantParameters":
        return dataclasses.replace(self, **changes)


UNITS = {
    "r_b": "m", "m_b": "kg", "z_b": "m", "z_p": "m", "m_p": "kg", "I_p": "kg m^2",
    "I_pzz": "kg m^2", "g": "m/s^2", "torque_max": "N m", "motor_torque": "N m",
    "crank_length": "m", "half_width": "m",
}


#: Default smoothing rate w_s of the axles' Coulomb friction [rad/s]: T_c tanh(rate / w_s).
DEFAULT_AXLE_SMOOTHING = 0.01
#: Default smoothing speed v_s of the ball's rolling resistance [m/s].
DEFAULT_ROLLING_SMOOTHING = 0.001


@dataclass(frozen=True)
class FrictionParameters:
    """Friction the thesis's model leaves out (its Chapter 1 footnote: no damping in the u-joint,
    no rolling friction of the ball). All zero: no friction.

    Each axle (beta, gamma) resists its rate w (beta_dot, gamma_dot: the u-joint's generalized
    rates are the two bearings' relative rates) with the torque ``b w + T_c tanh(w / w_s)``; the
    ball resists its plate-frame velocity v with the force ``c_rr m_b g tanh(|v| / v_s) v / |v|``
    (normal force taken as m_b g: the plate tilts a few degrees, cos 5 deg = 0.996). The tanh
    makes Coulomb friction smooth, so the integrators stay well-posed: below w_s (v_s) it acts as
    viscous damping T_c / w_s (c_rr m_b g / v_s), whose time constant J w_s / T_c
    (1.4 v_s / (c_rr g)) must stay well above a fixed integrator step.

    Parameters
    ----------
    viscous : tuple of float
        Viscous coefficient b of the (beta, gamma) axle [N m s/rad], >= 0.
    coulomb : tuple of float
        Coulomb torque T_c of the (beta, gamma) axle [N m], >= 0.
    axle_smoothing : float
        Smoothing rate w_s of the Coulomb torque [rad/s], > 0.
    rolling : float
        Rolling-resistance coefficient c_rr of the ball [-] (force / normal force), >= 0.
    rolling_smoothing : float
        Smoothing speed v_s of the rolling resistance [m/s], > 0.
    """

    viscous: tuple[float, float] = (0.0, 0.0)
    coulomb: tuple[float, float] = (0.0, 0.0)
    axle_smoothing: float = DEFAULT_AXLE_SMOOTHING
    rolling: float = 0.0
    rolling_smoothing: float = DEFAULT_ROLLING_SMOOTHING

    def __post_init__(self) -> None:
        for name in ("viscous", "coulomb"):
            pair = tuple(float(v) for v in getattr(self, name))
            if len(pair) != 2 or not all(map(math.isfinite, pair)) or min(pair) < 0:
                raise ValueError(f"friction {name} must be two finite numbers >= 0 (beta, gamma axle), "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, pair)
        for name, strict in (("rolling", False), ("axle_smoothing", True), ("rolling_smoothing", True)):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0 or (strict and v == 0):
                raise ValueError(f"friction {name} must be a finite number {'>' if strict else '>='} 0, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)

    @property
    def active(self) -> bool:
        """True when any coefficient is non-zero."""
        return any(self.viscous) or any(self.coulomb) or self.rolling > 0

    def vector(self) -> np.ndarray:
        """[b_beta, b_gamma, Tc_beta, Tc_gamma, w_s, c_rr, v_s] for the friction plant."""
        return np.array([*self.viscous, *self.coulomb, self.axle_smoothing, self.rolling,
                         self.rolling_smoothing], dtype=np.float64)


#: Parameters that can be perturbed (every numeric field of :class:`PlantParameters`).
RANDOMIZABLE = tuple(f.name for f in dataclasses.fields(PlantParameters))

#: A perturbed value is clipped to at least this fraction of its nominal value (stays positive).
MIN_FRACTION = 0.1


def randomize_params(params: PlantParameters, rel_std: dict[str, float],
                     rng: np.random.Generator) -> PlantParameters:
    """Perturb named plant parameters by relative Gaussian factors (``plant.randomize``).

    Each named parameter p becomes ``p * (1 + s * N(0, 1))`` with ``s = rel_std[name]``,
    clipped to at least ``MIN_FRACTION * p`` so it stays positive. The draws are made in the
    order of :data:`RANDOMIZABLE` (not the dict's order), one normal per named parameter, so
    the result depends only on ``params``, ``rel_std`` and the generator state.

    Parameters
    ----------
    params : PlantParameters
        Nominal parameters (SI units).
    rel_std : dict of str to float
        Relative standard deviation per parameter name (dimensionless, >= 0), e.g.
        ``{"m_b": 0.1, "z_b": 0.05}``. ``I_pzz`` perturbs its resolved value (2 I_p if unset).
    rng : numpy.random.Generator
        Generator of this run, e.g. ``run_rng(seed, run_id, "randomize")``.

    Returns
    -------
    PlantParameters
        A new parameter set; ``params`` is unchanged.
    """
    for name, s in rel_std.items():
        if name not in RANDOMIZABLE:
            raise ValueError(f"plant.randomize: unknown parameter {name!r}; allowed: "
                             f"{', '.join(RANDOMIZABLE)}")
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not np.isfinite(s) or s < 0:
            raise ValueError(f"plant.randomize.{name}: relative std must be a number >= 0, got {s!r}")
    nominal = params.as_dict()
    changes = {}
    for name in RANDOMIZABLE:
        if name not in rel_std:
            continue
        p0 = float(nominal[name])
        factor = 1.0 + float(rel_std[name]) * rng.standard_normal()
        changes[name] = max(p0 * factor, MIN_FRACTION * p0)
    return params.replace(**changes)
