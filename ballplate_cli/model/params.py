"""Physical parameters of the ball-and-plate plant (thesis Table 1.1 and Section 2.4).

All values are SI. ``PlantParameters`` is a frozen dataclass so a parameter set can be hashed,
compared and passed unchanged through a sweep; use :meth:`PlantParameters.replace` (or the YAML
``plant.params`` overrides) to change a value.
"""

from __future__ import annotations

import dataclasses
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
            if not np.isfinite(v) or v <= 0:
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
        vals = {**dataclasses.asdict(self), "I_pzz": self.I_pzz_value}
        return np.array([float(vals[k]) for k in PARAM_ORDER], dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """Every parameter by name, in SI units, with ``I_pzz`` resolved."""
        d = dataclasses.asdict(self)
        d["I_pzz"] = self.I_pzz_value
        return d

    def replace(self, **changes: float) -> "PlantParameters":
        return dataclasses.replace(self, **changes)


UNITS = {
    "r_b": "m", "m_b": "kg", "z_b": "m", "z_p": "m", "m_p": "kg", "I_p": "kg m^2",
    "I_pzz": "kg m^2", "g": "m/s^2", "torque_max": "N m", "motor_torque": "N m",
    "crank_length": "m", "half_width": "m",
}
