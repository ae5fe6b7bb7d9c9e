"""Simulation configuration: YAML schema, validation, ``--set`` overrides (thesis Chapter 3).

A configuration file describes one simulated scenario: plant model, controller, setpoint,
initial state, integration and metrics settings. Every field is optional; the defaults reproduce
the thesis set-up (quadrifolium, r = 0.15 m, T_r = 6 s, FSFB with feed forward on the coupled
plant, ball released at rest from x0 = y0 = 0.075 m). All quantities are SI.

Errors of any kind (missing file, YAML syntax, unknown field, bad value, inconsistent fields) are
raised as :class:`ConfigError`, whose ``str()`` is one line ``"{file}: {field}: {message}"``.

Public API
----------
ConfigError
    The one exception type of this module.
load_config(path, overrides=())
    Read a YAML file, apply ``--set path=value`` overrides, validate.
config_from_dict(data, source="<dict>")
    Validate an already-parsed mapping.
parse_override(text)
    Split ``"controller.tau=2"`` into ``(("controller", "tau"), 2)``.
apply_overrides(data, overrides, source)
    Apply ``--set`` strings to a raw (unvalidated) mapping, returning a new mapping.
SimulationConfig
    The validated configuration; :meth:`SimulationConfig.resolved` gives the fully resolved,
    JSON-serialisable plain dict used for run ids and written next to results.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, get_args, get_origin

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ballplate_cli.model.params import PlantParameters

__all__ = [
    "ConfigError",
    "ControllerConfig",
    "GainsConfig",
    "IntegratorConfig",
    "MetricsConfig",
    "OutputConfig",
    "PlantConfig",
    "PlantParamsConfig",
    "SetpointConfig",
    "SimulationConfig",
    "SlidingConfig",
    "STATE_NAMES",
    "THESIS_Q_DIAG",
    "THESIS_R",
    "THESIS_TAU",
    "apply_overrides",
    "config_from_dict",
    "load_config",
    "parse_override",
]

#: Names of the plant state components, in the order (1.2) used by :mod:`ballplate_cli.model.plant`.
STATE_NAMES = ("x", "x_dot", "beta", "beta_dot", "y", "y_dot", "gamma", "gamma_dot")

#: Default initial state (Chapter 3 intro): ball at rest at x0 = y0 = 0.075 m, plate level.
DEFAULT_INITIAL_STATE = {"x": 0.075, "y": 0.075}

#: Diagonal of the LQR state weight Q (3.14), shared by the integral (3.1.2) and feed-forward
#: (3.3.2) controllers. A tuning choice of the thesis, not a derived constant.
THESIS_Q_DIAG = (2.5e7, 1.0e8, 1.0e6, 0.5836, 0.1111)

#: LQR input weight R (3.15) [1/(N m)^2 relative to Q].
THESIS_R = 93.8262

#: Smoothing time constant tau of (3.3) per controller kind [s]: 1 s for the integral controller
#: (Section 3.1.2), 2 s for sliding mode (Table 3.2), 1 s for feed forward (Section 3.3.2), and
#: the same 1 s with the feed-forward torque turned off (Section 3.3.3).
THESIS_TAU = {"integral": 1.0, "sliding_mode": 2.0, "feedforward": 1.0, "feedforward_off": 1.0}

#: Default duration of a rose-curve run, in setpoint periods T_r.
DEFAULT_ROSE_PERIODS = 4

#: Default duration of a step or regulation run [s].
DEFAULT_FIXED_DURATION = 20.0

#: Controller kinds whose feedback is a linear gain row per axis (K1, K2).
LINEAR_GAIN_KINDS = ("integral", "feedforward", "feedforward_off")

#: Names of the :class:`~ballplate_cli.model.params.PlantParameters` fields (the ``plant.params`` keys).
PLANT_PARAM_NAMES = tuple(f.name for f in dataclasses.fields(PlantParameters))

_ROOT = "<root>"
_CLI = "<command line>"


# ------------------------------------------------------------------------------------------
# Errors
# ------------------------------------------------------------------------------------------


class ConfigError(Exception):
    """Invalid or unreadable configuration.

    Parameters
    ----------
    file : str
        The configuration file (or ``"<dict>"``, ``"<command line>"``) the error is in.
    field : str
        Dotted path of the offending field, e.g. ``"controller.kind"`` or
        ``"controller.gains.K1[2]"``; ``"<root>"`` for the document as a whole, ``"<yaml>"``
        for syntax errors, ``"<file>"`` for I/O problems and ``"--set"`` for malformed
        overrides.
    message : str
        What is wrong and what is allowed, e.g. ``"must be > 0, got -1"``.
    line : int or None
        1-based line number, for YAML syntax errors.

    Notes
    -----
    ``str(error)`` is always a single line ``"{file}: {field}: {message}"``.
    """

    def __init__(self, file: str, field: str, message: str, line: int | None = None) -> None:
        self.file = str(file)
        self.field = str(field)
        self.message = " ".join(str(message).split())
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.message}"

    def __reduce__(self) -> tuple[Any, ...]:
        # keep the error picklable (parallel sweeps ship exceptions between processes)
        return (type(self), (self.file, self.field, self.message, self.line))

    def with_file(self, file: str) -> "ConfigError":
        """Return a copy of this error attributed to ``file``."""
        return ConfigError(file, self.field, self.message, self.line)


def _fail(message: str, subpath: str = "") -> PydanticCustomError:
    """A validation error with our own message; ``subpath`` is appended to pydantic's location."""
    return PydanticCustomError("ballplate", "{message}", {"message": message, "subpath": subpath})


def _num(v: Any) -> str:
    """Short text for a value in a message: ``-1`` rather than ``-1.0``, strings quoted."""
    if isinstance(v, bool) or v is None:
        return {True: "true", False: "false", None: "null"}[v]
    if isinstance(v, float) and math.isfinite(v) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (dict, list, tuple)):
        text = repr(v)
        return text if len(text) <= 60 else text[:57] + "..."
    return repr(v)


def _suggest(word: Any, allowed: Sequence[str]) -> str:
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(allowed), n=1, cutoff=0.7)
    return f" (did you mean '{close[0]}'?)" if close else ""


# ------------------------------------------------------------------------------------------
# Field types
# ------------------------------------------------------------------------------------------


def _choice(lit: Any) -> Any:
    """Annotated Literal whose error says which values are allowed."""
    allowed = get_args(lit)

    def check(v: Any) -> Any:
        if not isinstance(v, str) or v not in allowed:
            raise _fail(f"unknown value {_num(v)}; allowed: {', '.join(allowed)}" + _suggest(v, allowed))
        return v

    return Annotated[lit, BeforeValidator(check)]


PlantModel = _choice(Literal["coupled", "decoupled", "linear"])
AxleOrder = _choice(Literal["beta_outer", "gamma_outer"])
ControllerKind = _choice(Literal["integral", "sliding_mode", "feedforward", "feedforward_off"])
Smoothing = _choice(Literal["componentwise", "consistent", "none"])
Measurement = _choice(Literal["global", "plate"])
SetpointKind = _choice(Literal["rose", "step", "regulation"])
Method = _choice(Literal["rk4", "rk2", "euler", "dopri5"])
Reference = _choice(Literal["desired", "smoothed"])

#: A positive finite number (ints accepted, bools and strings rejected).
PosFloat = Annotated[float, Field(gt=0, strict=True, allow_inf_nan=False)]
#: A finite number.
FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
#: A positive integer.
PosInt = Annotated[int, Field(gt=0, strict=True)]


def _as_number(v: Any, what: str = "a finite number") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"must be {what}, got {_num(v)}")
    return float(v)


class _Section(BaseModel):
    """Base of every config model: unknown fields are errors, ``null`` means all defaults."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _null_is_empty(cls, data: Any) -> Any:
        return {} if data is None else data


# ------------------------------------------------------------------------------------------
# Sections
# ------------------------------------------------------------------------------------------


class PlantParamsConfig(_Section):
    """Overrides of :class:`~ballplate_cli.model.params.PlantParameters` (only given fields are used).

    Parameters
    ----------
    r_b : float, optional
        Ball radius [m].
    m_b : float, optional
        Ball mass [kg].
    z_b : float, optional
        U-joint centre to ball centre along the plate normal [m].
    z_p : float, optional
        U-joint centre to plate centre of gravity [m].
    m_p : float, optional
        Plate mass [kg].
    I_p : float, optional
        Plate inertia about its x and y axes [kg m^2].
    I_pzz : float or None, optional
        Plate inertia about its normal [kg m^2]; ``null`` = thin plate, 2 I_p (ERRATA item 7).
    g : float, optional
        Gravitational acceleration [m/s^2].
    torque_max : float, optional
        Saturation of each u-joint torque [N m] (1.33 by default, ERRATA item 5).
    motor_torque : float, optional
        Continuous motor torque [N m].
    crank_length : float, optional
        Crank arm length [m].
    half_width : float, optional
        Half the plate width [m]; the ball is off the plate beyond it.
    """

    r_b: PosFloat | None = None
    m_b: PosFloat | None = None
    z_b: PosFloat | None = None
    z_p: PosFloat | None = None
    m_p: PosFloat | None = None
    I_p: PosFloat | None = None
    I_pzz: PosFloat | None = None
    g: PosFloat | None = None
    torque_max: PosFloat | None = None
    motor_torque: PosFloat | None = None
    crank_length: PosFloat | None = None
    half_width: PosFloat | None = None

    @field_validator(
        "r_b", "m_b", "z_b", "z_p", "m_p", "I_p", "g", "torque_max", "motor_torque",
        "crank_length", "half_width", mode="before",
    )
    @classmethod
    def _not_null(cls, v: Any) -> Any:
        if v is None:
            raise _fail("must be a positive number, got null (only I_pzz may be null)")
        return v

    def overrides(self) -> dict[str, float | None]:
        """The parameters given explicitly, by name."""
        return {k: getattr(self, k) for k in type(self).model_fields if k in self.model_fields_set}


class PlantConfig(_Section):
    """Plant model (Chapter 1).

    Parameters
    ----------
    model : {'coupled', 'decoupled', 'linear'}
        Coupled nonlinear (1.1)/(1.4), decoupled nonlinear (1.15)-(1.16) or linear (1.19) model.
    axle_order : {'beta_outer', 'gamma_outer'}
        Which u-joint axle is fixed to the base (the coupled model's geometry).
    params : PlantParamsConfig
        Overrides of the Table 1.1 parameters.
    plate_edge : bool
        Classify the run as ``off_plate`` when |x| or |y| exceeds ``half_width`` [m].
    """

    model: PlantModel = "coupled"
    axle_order: AxleOrder = "beta_outer"
    params: PlantParamsConfig = Field(default_factory=PlantParamsConfig)
    plate_edge: Annotated[bool, Field(strict=True)] = True


def _check_Q(v: Any) -> Any:
    """Q as 5 non-negative diagonal entries or a symmetric finite 5x5 matrix (loose PSD check)."""
    if v is None:
        return None
    if not isinstance(v, (list, tuple)):
        raise _fail(f"must be a list of 5 diagonal entries or a 5x5 matrix, got {_num(v)}")
    if len(v) != 5:
        raise _fail(f"must have 5 entries (diagonal) or 5 rows (matrix), got {len(v)}")
    if all(not isinstance(row, (list, tuple)) for row in v):
        diag = []
        for i, e in enumerate(v):
            try:
                x = _as_number(e)
            except ValueError as exc:
                raise _fail(str(exc), f"[{i}]") from None
            if x < 0:
                raise _fail(f"diagonal entries must be >= 0, got {_num(e)}", f"[{i}]")
            diag.append(x)
        return diag
    matrix = []
    for i, row in enumerate(v):
        if not isinstance(row, (list, tuple)) or len(row) != 5:
            raise _fail("a matrix Q must have 5 rows of 5 numbers", f"[{i}]")
        out = []
        for j, e in enumerate(row):
            try:
                out.append(_as_number(e))
            except ValueError as exc:
                raise _fail(str(exc), f"[{i}][{j}]") from None
        matrix.append(out)
    for i in range(5):
        if matrix[i][i] < 0:
            raise _fail(f"diagonal entries must be >= 0, got {_num(matrix[i][i])}", f"[{i}][{i}]")
        for j in range(i + 1, 5):
            a, b = matrix[i][j], matrix[j][i]
            if abs(a - b) > 1e-9 * max(1.0, abs(a), abs(b)):
                raise _fail(f"must be symmetric, but Q[{i}][{j}] = {_num(a)} and "
                            f"Q[{j}][{i}] = {_num(b)}")
    return matrix


def _check_gain_row(v: Any) -> Any:
    if v is None:
        return None
    if not isinstance(v, (list, tuple)) or len(v) != 5:
        got = f"{len(v)} entries" if isinstance(v, (list, tuple)) else _num(v)
        raise _fail(f"must be a list of 5 gains, got {got}")
    return _number_list(v)


def _number_list(v) -> list[float]:
    """Each entry of ``v`` as a float; a bad entry is reported at its index."""
    out = []
    for i, e in enumerate(v):
        try:
            out.append(_as_number(e))
        except ValueError as exc:
            raise _fail(str(exc), f"[{i}]") from None
    return out


class GainsConfig(_Section):
    """Full-state feedback gains of the linear-gain controllers (Sections 3.1.2, 3.3.2).

    The gain rows act on the augmented per-axis state (3.4)
    [integral of e_x, e_x, e_x_dot, beta, beta_dot]; units follow from torque [N m].

    Parameters
    ----------
    Q : list of float or list of list of float or None
        LQR state weight: 5 diagonal entries or a symmetric 5x5 matrix; ``None`` = (3.14).
    R : float or None
        LQR input weight (> 0); ``None`` = (3.15).
    K1, K2 : list of float or None
        Explicit gain rows for axis 1 (T_beta) and axis 2 (T_gamma), 5 entries each. When both
        are given they replace the LQR design; giving only one is an error. The sign convention
        is the controller's (compare (3.12) with (3.53)).
    """

    Q: Annotated[Any, BeforeValidator(_check_Q)] = None
    R: PosFloat | None = None
    K1: Annotated[Any, BeforeValidator(_check_gain_row)] = None
    K2: Annotated[Any, BeforeValidator(_check_gain_row)] = None

    @model_validator(mode="after")
    def _both_rows(self) -> "GainsConfig":
        if (self.K1 is None) != (self.K2 is None):
            given, missing = ("K1", "K2") if self.K2 is None else ("K2", "K1")
            raise _fail(f"required when {given} is given (explicit gains need both K1 and K2)",
                        missing)
        return self

    @property
    def explicit(self) -> bool:
        """True when explicit K1 and K2 replace the LQR design."""
        return self.K1 is not None

    def Q_matrix(self) -> list[list[float]]:
        """Q as a 5x5 matrix (the thesis Q (3.14) when unset)."""
        q = list(THESIS_Q_DIAG) if self.Q is None else self.Q
        if q and not isinstance(q[0], list):
            return [[float(q[i]) if i == j else 0.0 for j in range(5)] for i in range(5)]
        return [[float(e) for e in row] for row in q]

    @property
    def R_value(self) -> float:
        """R actually used (the thesis R (3.15) when unset)."""
        return THESIS_R if self.R is None else float(self.R)

    def Q_canonical(self) -> list[float] | list[list[float]]:
        """Q as its diagonal when it is diagonal, else the full matrix (for :meth:`resolved`)."""
        m = self.Q_matrix()
        if all(m[i][j] == 0.0 for i in range(5) for j in range(5) if i != j):
            return [m[i][i] for i in range(5)]
        return m


class SlidingConfig(_Section):
    """SISO sliding-mode parameters (Section 3.2, Table 3.2).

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


class ControllerConfig(_Section):
    """Controller (Sections 3.1-3.3).

    Parameters
    ----------
    kind : {'integral', 'sliding_mode', 'feedforward', 'feedforward_off'}
        FSFB with integral action (3.1), SISO sliding mode (3.2), FSFB with feed forward (3.3)
        or the same with the feed-forward torque turned off (3.3.3).
    tau : float or None
        Time constant of the setpoint smoothing (3.3) [s]; ``None`` = :data:`THESIS_TAU`.
    smoothing : {'componentwise', 'consistent', 'none'}
        How (3.3) is applied: to every setpoint component from its initial value (ERRATA
        clarification), in a dynamically consistent way, or not at all.
    gains : GainsConfig
        Feedback gains for the linear-gain controllers.
    sliding : SlidingConfig
        Sliding-mode parameters.
    sample_rate : float or None
        Discrete-time controller [Hz]: sample the state and hold the torques (zero-order hold)
        every 1/sample_rate s; ``None`` = continuous time, as in the thesis.
    """

    kind: ControllerKind = "feedforward"
    sample_rate: PosFloat | None = None
    tau: PosFloat | None = None
    smoothing: Smoothing = "componentwise"
    gains: GainsConfig = Field(default_factory=GainsConfig)
    sliding: SlidingConfig = Field(default_factory=SlidingConfig)

    @property
    def tau_value(self) -> float:
        """Smoothing time constant actually used [s]."""
        return THESIS_TAU[self.kind] if self.tau is None else float(self.tau)


class SetpointConfig(_Section):
    """Desired ball trajectory in the plate frame (Chapter 3 intro, ERRATA item 1).

    Parameters
    ----------
    kind : {'rose', 'step', 'regulation'}
        Rose curve r(theta) = r cos(n/d theta); constant target (x, y); or the origin.
    n, d : int
        Rose-curve selectors (quadrifolium: n = 2, d = 1).
    r : float
        Rose-curve radius [m].
    period : float
        T_r, the time to trace the whole closed curve once [s].
    x, y : float
        Step target x_s, y_s [m] (used only when ``kind`` is ``'step'``).
    """

    kind: SetpointKind = "rose"
    n: PosInt = 2
    d: PosInt = 1
    r: PosFloat = 0.15
    period: PosFloat = 6.0
    x: FiniteFloat = 0.0
    y: FiniteFloat = 0.0


class IntegratorConfig(_Section):
    """Fixed-step integration of the closed loop.

    Parameters
    ----------
    method : {'rk4', 'rk2', 'euler', 'dopri5'}
        Fixed-step scheme, or ``dopri5``: adaptive Dormand-Prince 5(4) with error control.
    dt : float
        Step size of the fixed-step schemes [s], 0 < dt <= 0.05.
    rtol, atol : float
        Relative and absolute error tolerances of ``dopri5``.
    max_step : float
        Largest step ``dopri5`` may take [s].
    """

    method: Method = "dopri5"
    dt: Annotated[float, Field(gt=0, le=0.05, strict=True, allow_inf_nan=False)] = 0.002
    rtol: Annotated[float, Field(gt=0, lt=1, strict=True, allow_inf_nan=False)] = 1e-5
    atol: Annotated[float, Field(gt=0, lt=1, strict=True, allow_inf_nan=False)] = 1e-8
    max_step: Annotated[float, Field(gt=0, le=1, strict=True, allow_inf_nan=False)] = 0.05


class MetricsConfig(_Section):
    """Tracking metrics (lock-step Euclidean distance, Section 2.2).

    Parameters
    ----------
    sample_rate : float
        Rate at which the response is sampled for metrics [Hz].
    discard_periods : int
        Setpoint periods discarded at the start of a rose run (transient) before measuring;
        ignored for step and regulation runs.
    reference : {'desired', 'smoothed'}
        Compare against the un-smoothed desired setpoint or the smoothed one (3.3).
    """

    sample_rate: PosFloat = 30.0
    discard_periods: Annotated[int, Field(ge=0, strict=True)] = 2
    reference: Reference = "desired"


class OutputConfig(_Section):
    """Where results go.

    Parameters
    ----------
    dir : str or None
        Output directory (relative paths are relative to the working directory);
        ``None`` = ``results/<name>``.
    """

    dir: Annotated[str, Field(strict=True, min_length=1)] | None = None


def _check_initial_state(v: Any) -> Any:
    if v is None:
        v = {}
    if isinstance(v, Mapping):
        state = {name: 0.0 for name in STATE_NAMES}
        state.update(DEFAULT_INITIAL_STATE)
        for key, value in v.items():
            if key not in STATE_NAMES:
                raise _fail(f"unknown state {_num(key)}; allowed: {', '.join(STATE_NAMES)}"
                            + _suggest(key, STATE_NAMES), str(key))
            try:
                state[key] = _as_number(value)
            except ValueError as exc:
                raise _fail(str(exc), str(key)) from None
        return [state[name] for name in STATE_NAMES]
    if isinstance(v, (list, tuple)):
        if len(v) != len(STATE_NAMES):
            raise _fail(f"a list initial state must have {len(STATE_NAMES)} entries "
                        f"[{', '.join(STATE_NAMES)}], got {len(v)}")
        return _number_list(v)
    raise _fail(f"must be a mapping by state name or a list of {len(STATE_NAMES)} numbers, "
                f"got {_num(v)}")


def _default_initial_state() -> list[float]:
    return _check_initial_state(None)


class SimulationConfig(_Section):
    """One simulated scenario.

    Parameters
    ----------
    name : str or None
        Free-text name; defaults to the config file's stem (set by :func:`load_config`).
    plant : PlantConfig
    controller : ControllerConfig
    setpoint : SetpointConfig
    initial_state : list of float
        The 8 initial states [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot]
        in [m, m/s, rad, rad/s, m, m/s, rad, rad/s]. Given in YAML either as a mapping by
        state name (missing names are 0, except x and y which default to 0.075 m) or as a list
        of 8 numbers.
    duration : float or None
        Simulated time [s]; ``None`` = 4 setpoint periods for a rose, 20 s otherwise.
    integrator : IntegratorConfig
    metrics : MetricsConfig
    output : OutputConfig
    """

    name: str | None = None
    plant: PlantConfig = Field(default_factory=PlantConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    setpoint: SetpointConfig = Field(default_factory=SetpointConfig)
    initial_state: Annotated[list[float], BeforeValidator(_check_initial_state)] = Field(
        default_factory=_default_initial_state)
    duration: PosFloat | None = None
    integrator: IntegratorConfig = Field(default_factory=IntegratorConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    _source: str = PrivateAttr(default="<dict>")

    @field_validator("name", mode="before")
    @classmethod
    def _name_text(cls, v: Any) -> Any:
        if v is None or isinstance(v, str):
            if isinstance(v, str) and not v.strip():
                raise _fail("must not be empty")
            return v
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return str(v)
        raise _fail(f"must be a text, got {_num(v)}")

    @model_validator(mode="after")
    def _cross_checks(self) -> "SimulationConfig":
        params = self._build_parameters()
        hw = params.half_width
        sp = self.setpoint
        if sp.kind == "step":
            for axis in ("x", "y"):
                value = getattr(sp, axis)
                if not abs(value) < hw:
                    raise _fail(f"step target must be on the plate, |{axis}_s| < half_width = "
                                f"{_num(hw)} m, got {_num(value)}", f"setpoint.{axis}")
        if self.controller.kind == "sliding_mode" and self.controller.gains.explicit:
            raise _fail("explicit gains are only used by the linear-gain controllers ("
                        f"{', '.join(LINEAR_GAIN_KINDS)}), not by sliding_mode",
                        "controller.gains.K1")
        if self.plant.plate_edge:
            for axis, idx in (("x", 0), ("y", 4)):
                value = self.initial_state[idx]
                if abs(value) > hw:
                    raise _fail(f"initial ball position is off the plate, |{axis}| > half_width "
                                f"= {_num(hw)} m, got {_num(value)} (set plant.plate_edge: "
                                "false to allow it)", f"initial_state.{axis}")
        duration = self.duration_value
        if duration < self.integrator.dt:
            raise _fail(f"must be at least one integrator step (dt = {_num(self.integrator.dt)} "
                        f"s), got {_num(duration)}", "duration")
        if sp.kind == "rose":
            k = self.metrics.discard_periods
            if not duration > k * sp.period:
                if self.duration is not None:
                    raise _fail(f"must exceed metrics.discard_periods x setpoint.period = {k} x "
                                f"{_num(sp.period)} s = {_num(k * sp.period)} s, got "
                                f"{_num(duration)}", "duration")
                raise _fail(f"must be < the number of simulated periods (duration "
                            f"{_num(duration)} s / period {_num(sp.period)} s = "
                            f"{duration / sp.period:.6g}), got {k}", "metrics.discard_periods")
        return self

    def _build_parameters(self) -> PlantParameters:
        overrides = self.plant.params.overrides()
        try:
            return PlantParameters(**overrides)
        except ValueError as exc:
            text = str(exc)
            name = next((k for k in overrides if re.search(rf"\b{k}\b", text)), None)
            raise _fail(text, f"plant.params.{name}" if name else "plant.params") from None

    # --------------------------------------------------------------------------------------
    # Resolved values
    # --------------------------------------------------------------------------------------

    def plant_parameters(self) -> PlantParameters:
        """The plant parameters, Table 1.1 defaults with ``plant.params`` overrides applied.

        Raises
        ------
        ConfigError
            With field ``plant.params.<name>`` if :class:`PlantParameters` rejects a value.
        """
        try:
            return self._build_parameters()
        except PydanticCustomError as exc:
            ctx = exc.context or {}
            raise ConfigError(self.source, ctx.get("subpath", "plant.params"),
                              ctx.get("message", str(exc))) from None

    @property
    def source(self) -> str:
        """The file this configuration was read from (``"<dict>"`` when built from a dict)."""
        return self._source

    @property
    def tau_value(self) -> float:
        """Smoothing time constant of (3.3) actually used [s]."""
        return self.controller.tau_value

    @property
    def duration_value(self) -> float:
        """Simulated time actually used [s]."""
        if self.duration is not None:
            return float(self.duration)
        if self.setpoint.kind == "rose":
            return DEFAULT_ROSE_PERIODS * float(self.setpoint.period)
        return DEFAULT_FIXED_DURATION

    @property
    def discard_time(self) -> float:
        """Start of the metrics window [s]: discard_periods * T_r for a rose, else 0."""
        if self.setpoint.kind == "rose":
            return self.metrics.discard_periods * float(self.setpoint.period)
        return 0.0

    @property
    def name_value(self) -> str:
        """The run name (``"unnamed"`` if none was given or derived)."""
        return self.name if self.name is not None else "unnamed"

    @property
    def output_dir(self) -> Path:
        """Output directory: ``output.dir`` or ``results/<name>``."""
        return Path(self.output.dir) if self.output.dir is not None else Path("results") / self.name_value

    def initial_state_vector(self) -> list[float]:
        """Initial state [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot] (SI), 8 floats."""
        return [float(v) for v in self.initial_state]

    def resolved(self) -> dict[str, Any]:
        """The fully resolved configuration as a plain, JSON-serialisable dict.

        Every default is filled in: ``tau`` per controller kind, ``duration`` per setpoint
        kind, all plant parameters (``I_pzz`` resolved), the LQR weights (Q as its diagonal
        when diagonal, else the 5x5 matrix), ``initial_state`` as the 8-list and
        ``output.dir``. Derived quantities that are not inputs (``bl_sat``) are not included,
        so the result is itself a valid configuration that resolves to the same dict. Key
        order and values are deterministic; floats are Python floats.

        Returns
        -------
        dict
            Plain dicts, lists, str, int, float, bool and None only.
        """
        c = self.controller
        sp = self.setpoint
        return {
            "name": self.name_value,
            "plant": {
                "model": self.plant.model,
                "axle_order": self.plant.axle_order,
                "params": {k: float(v) for k, v in self.plant_parameters().as_dict().items()},
                "plate_edge": bool(self.plant.plate_edge),
            },
            "controller": {
                "kind": c.kind,
                "tau": float(c.tau_value),
                "smoothing": c.smoothing,
                "sample_rate": None if c.sample_rate is None else float(c.sample_rate),
                "gains": {
                    "Q": c.gains.Q_canonical(),
                    "R": float(c.gains.R_value),
                    "K1": None if c.gains.K1 is None else [float(v) for v in c.gains.K1],
                    "K2": None if c.gains.K2 is None else [float(v) for v in c.gains.K2],
                },
                "sliding": {
                    "lam": float(c.sliding.lam),
                    "k_bl": float(c.sliding.k_bl),
                    "bl_size": float(c.sliding.bl_size),
                    "measurement": c.sliding.measurement,
                },
            },
            "setpoint": {
                "kind": sp.kind,
                "n": int(sp.n),
                "d": int(sp.d),
                "r": float(sp.r),
                "period": float(sp.period),
                "x": float(sp.x),
                "y": float(sp.y),
            },
            "initial_state": self.initial_state_vector(),
            "duration": float(self.duration_value),
            "integrator": {"method": self.integrator.method, "dt": float(self.integrator.dt),
                           "rtol": float(self.integrator.rtol), "atol": float(self.integrator.atol),
                           "max_step": float(self.integrator.max_step)},
            "metrics": {
                "sample_rate": float(self.metrics.sample_rate),
                "discard_periods": int(self.metrics.discard_periods),
                "reference": self.metrics.reference,
            },
            "output": {"dir": self.output_dir.as_posix()},
        }


# ------------------------------------------------------------------------------------------
# Converting pydantic errors
# ------------------------------------------------------------------------------------------


def _model_class(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation) if get_origin(annotation) is not None else ():
        found = _model_class(arg)
        if found is not None:
            return found
    return None


def _model_at(loc: Sequence[Any]) -> type[BaseModel] | None:
    cls: type[BaseModel] | None = SimulationConfig
    for part in loc:
        if cls is None or not isinstance(part, str) or part not in cls.model_fields:
            return None
        cls = _model_class(cls.model_fields[part].annotation)
    return cls


def _join(parts: Sequence[Any]) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif out and not str(p).startswith("["):
            out += f".{p}"
        else:
            out += str(p)
    return out


_MESSAGES = {
    "greater_than": lambda e: f"must be > {_num(e['ctx']['gt'])}, got {_num(e['input'])}",
    "greater_than_equal": lambda e: f"must be >= {_num(e['ctx']['ge'])}, got {_num(e['input'])}",
    "less_than": lambda e: f"must be < {_num(e['ctx']['lt'])}, got {_num(e['input'])}",
    "less_than_equal": lambda e: f"must be <= {_num(e['ctx']['le'])}, got {_num(e['input'])}",
    "float_type": lambda e: f"must be a number, got {_num(e['input'])}",
    "float_parsing": lambda e: f"must be a number, got {_num(e['input'])}",
    "finite_number": lambda e: f"must be a finite number, got {_num(e['input'])}",
    "int_type": lambda e: f"must be an integer, got {_num(e['input'])}",
    "int_parsing": lambda e: f"must be an integer, got {_num(e['input'])}",
    "int_from_float": lambda e: f"must be an integer, got {_num(e['input'])}",
    "bool_type": lambda e: f"must be true or false, got {_num(e['input'])}",
    "bool_parsing": lambda e: f"must be true or false, got {_num(e['input'])}",
    "string_type": lambda e: f"must be a text, got {_num(e['input'])}",
    "string_too_short": lambda e: "must not be empty",
    "model_type": lambda e: f"must be a mapping, got {_num(e['input'])}",
    "dict_type": lambda e: f"must be a mapping, got {_num(e['input'])}",
    "list_type": lambda e: f"must be a list, got {_num(e['input'])}",
}


def _convert(exc: ValidationError, source: str) -> ConfigError:
    err = exc.errors(include_url=False)[0]
    loc = list(err.get("loc", ()))
    etype = err.get("type", "")
    ctx = err.get("ctx") or {}
    if etype == "ballplate":
        field = _join(loc + ([ctx["subpath"]] if ctx.get("subpath") else []))
        return ConfigError(source, field or _ROOT, ctx.get("message", err.get("msg", "")))
    if etype == "extra_forbidden":
        key = loc[-1] if loc else "?"
        parent = _model_at(loc[:-1])
        allowed = list(parent.model_fields) if parent is not None else []
        msg = f"unknown field {_num(key)}"
        if allowed:
            msg += f"; allowed: {', '.join(allowed)}" + _suggest(key, allowed)
        return ConfigError(source, _join(loc) or _ROOT, msg)
    if etype == "value_error":
        msg = str(err.get("msg", "")).removeprefix("Value error, ")
    elif etype in _MESSAGES:
        try:
            msg = _MESSAGES[etype](err)
        except (KeyError, TypeError):
            msg = str(err.get("msg", ""))
    else:
        msg = str(err.get("msg", ""))
    return ConfigError(source, _join(loc) or _ROOT, msg)


# ------------------------------------------------------------------------------------------
# YAML and overrides
# ------------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that reads ``1e-3`` as a float (YAML 1.2) and rejects duplicate keys."""

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:
                duplicate = False
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"found duplicate key {key!r}", key_node.start_mark)
            try:
                seen[key] = True
            except TypeError:
                pass
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _yaml_error(exc: yaml.YAMLError, source: str) -> ConfigError:
    """ConfigError for a YAML syntax error, naming the 1-based line (and column)."""
    mark = getattr(exc, "problem_mark", None)
    context_mark = getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    context = getattr(exc, "context", None)
    mark = mark or context_mark
    if mark is None:
        return ConfigError(source, "<yaml>", f"YAML syntax error: {problem}")
    line = mark.line + 1
    msg = f"YAML syntax error at line {line}, column {mark.column + 1}: {problem}"
    if context and context_mark is not None and context_mark is not mark:
        msg += f" ({context} at line {context_mark.line + 1}, column {context_mark.column + 1})"
    return ConfigError(source, "<yaml>", msg, line=line)


def _yaml_load(text: str) -> Any:
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader


_PATH_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*$")


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Parse one ``--set`` override.

    Parameters
    ----------
    text : str
        ``"dotted.path=value"``; the value is parsed as a YAML scalar or flow collection, so
        ``controller.tau=2``, ``setpoint.kind=step``, ``initial_state=[0,0,0,0,0,0,0,0]``,
        ``initial_state={x: 0.1}`` and ``controller.tau=null`` all work.

    Returns
    -------
    path : tuple of str
        The keys, e.g. ``("controller", "tau")``.
    value : object
        The parsed value.

    Raises
    ------
    ConfigError
        With field ``"--set"`` when the text is not ``path=value`` or the value is not YAML.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ConfigError(_CLI, "--set", f"expected path=value (e.g. controller.tau=2), got {text!r}")
    path_text, value_text = text.split("=", 1)
    path_text = path_text.strip()
    if not _PATH_RE.match(path_text):
        raise ConfigError(_CLI, "--set", f"bad field path {path_text!r} in {text!r}; expected "
                          "dotted names like controller.gains.R")
    try:
        value = _yaml_load(value_text.strip()) if value_text.strip() else None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(_CLI, "--set", f"cannot parse the value of {text!r} as YAML: "
                          f"{problem}") from None
    return tuple(path_text.split(".")), value


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str] = (),
                    source: str = "<dict>") -> dict[str, Any]:
    """Apply ``--set`` overrides to a raw configuration mapping.

    Parameters
    ----------
    data : mapping
        The raw (unvalidated) configuration; it is not modified.
    overrides : sequence of str
        ``"path=value"`` strings, applied in order (a later one wins). Missing or ``null``
        intermediate sections are created; a value replaces what was there (mappings are not
        merged).
    source : str
        The file name used in errors.

    Returns
    -------
    dict
        A deep copy of ``data`` with the overrides applied.

    Raises
    ------
    ConfigError
        For malformed overrides, or when a path goes through a value that is not a mapping.
    """
    out = copy.deepcopy(dict(data))
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for i, key in enumerate(path[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            elif not isinstance(child, dict):
                where = ".".join(path[: i + 1])
                raise ConfigError(source, where, f"cannot apply --set {text}: {where} is "
                                  f"{_num(child)}, not a mapping")
            node = child
        node[path[-1]] = value
    return out


def _default_name(source: str) -> str:
    if source.startswith("<"):
        return "unnamed"
    return Path(source).stem or "unnamed"


def config_from_dict(data: Any, source: str = "<dict>") -> SimulationConfig:
    """Validate a parsed configuration mapping.

    Parameters
    ----------
    data : mapping or None
        The configuration; ``None`` means all defaults.
    source : str
        File name used in error messages; its stem is the default ``name``.

    Returns
    -------
    SimulationConfig

    Raises
    ------
    ConfigError
        On the first problem found.
    """
    source = str(source)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(source, _ROOT, "the top level must be a mapping of sections "
                          f"(name, plant, controller, ...), got {type(data).__name__}")
    data = dict(data)
    if data.get("name") is None:
        data["name"] = _default_name(source)
    try:
        cfg = SimulationConfig.model_validate(data)
    except ValidationError as exc:
        raise _convert(exc, source) from None
    except ConfigError as exc:
        raise exc.with_file(source) from None
    cfg._source = source
    return cfg


def load_raw_config(path: str | Path, overrides: Sequence[str] = ()) -> dict:
    """Read a YAML configuration file and apply ``--set`` overrides, without validating.

    A sweep expands this raw mapping (not the resolved one), so defaults that depend on other
    fields - such as the per-controller smoothing time constant - follow the swept values.
    Raises :class:`ConfigError` for unreadable files, YAML errors and malformed overrides.
    """
    source = str(path)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(source, "<file>", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(source, "<file>", "is a directory, not a YAML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(source, "<file>", f"not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise ConfigError(source, "<file>", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = _yaml_load(text)
    except yaml.YAMLError as exc:
        raise _yaml_error(exc, source) from None
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(source, _ROOT, "the top level must be a mapping of sections "
                          f"(name, plant, controller, ...), got {type(data).__name__}")
    data = apply_overrides(data, overrides, source)
    return data


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> SimulationConfig:
    """Read, override and validate a YAML configuration file.

    Parameters
    ----------
    path : str or path-like
        The YAML file. Its stem is the default ``name``.
    overrides : sequence of str
        ``--set`` overrides ``"dotted.path=value"`` (see :func:`parse_override`).

    Returns
    -------
    SimulationConfig

    Raises
    ------
    ConfigError
        When the file is missing or unreadable, is not valid YAML (the message gives the line),
        its top level is not a mapping, an override is malformed, or validation fails. An
        error in a field set by an override says so.
    """
    source = str(path)
    data = load_raw_config(path, overrides)
    try:
        return config_from_dict(data, source)
    except ConfigError as exc:
        for text in reversed(list(overrides)):
            opath = text.split("=", 1)[0].strip()
            if exc.field == opath or exc.field.startswith((opath + ".", opath + "[")) \
                    or opath.startswith(exc.field + "."):
                raise ConfigError(exc.file, exc.field, f"{exc.message} (from --set {text})",
                                  exc.line) from None
        raise


