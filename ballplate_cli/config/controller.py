"""The ``controller`` section: kind, setpoint smoothing, LQR weights or gains, and the sections
each controller declares for itself (``sliding``, ``optimal``, a plugin's own)."""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from ballplate_cli.config.errors import _ROOT, _convert, _fail, _num, _suggest, shown_name
from ballplate_cli.config.fields import (
    THESIS_Q_DIAG,
    THESIS_R,
    ControllerKind,
    NonNegFloat,
    PosFloat,
    Smoothing,
    _as_number,
    _number_list,
    _Section,
)
from ballplate_cli.config.hardware import Delay, Recovery

#: Range of the LQR weights: R and every nonzero entry of Q (|entry|), wide enough for any
#: tuning (the thesis uses 0.11 .. 1e8) and narrow enough for the Riccati solve to stay finite.
LQR_WEIGHT_RANGE = (1e-12, 1e15)


def _weight_error(x: float) -> str | None:
    lo, hi = LQR_WEIGHT_RANGE
    if x == 0 or lo <= abs(x) <= hi:
        return None
    return f"must be 0 or between {lo:g} and {hi:g} in magnitude, got {x:g}"


def _check_R(v: Any) -> Any:
    if v is None:
        return None
    lo, hi = LQR_WEIGHT_RANGE
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) \
            and v > 0 and not lo <= v <= hi:
        raise _fail(f"must be between {lo:g} and {hi:g}, got {v:g}")
    return v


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
            if _weight_error(x):
                raise _fail(_weight_error(x), f"[{i}]")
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
            if _weight_error(out[-1]):
                raise _fail(_weight_error(out[-1]), f"[{i}][{j}]")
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


class GainsConfig(_Section):
    """Full-state feedback gains of the linear-gain controllers (Sections 3.1.2, 3.3.2).

    The gain rows act on the augmented per-axis state (3.4)
    [integral of e_x, e_x, e_x_dot, beta, beta_dot]; units follow from torque [N m].

    Parameters
    ----------
    Q : list of float or list of list of float or None
        LQR state weight: 5 diagonal entries or a symmetric 5x5 matrix; ``None`` = (3.14).
    R : float or None
        LQR input weight, 1e-12..1e15; ``None`` = (3.15). Nonzero entries of ``Q`` lie within
        the same range in magnitude (:data:`LQR_WEIGHT_RANGE`).
    K1, K2 : list of float or None
        Explicit gain rows for axis 1 (T_beta) and axis 2 (T_gamma), 5 entries each. When both
        are given they replace the LQR design; giving only one is an error. The sign convention
        is the controller's (compare (3.12) with (3.53)).
    """

    Q: Annotated[Any, BeforeValidator(_check_Q)] = None
    R: Annotated[PosFloat | None, BeforeValidator(_check_R)] = None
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


class OwnSection:
    """Marks a field as the settings section ``controller.<key>`` that a controller's registry
    entry declares (:class:`~ballplate_cli.control.base.Settings`): its fields, types and
    defaults are the entry's, not this module's."""

    def __init__(self, key: str) -> None:
        self.key = key

    def section_model(self) -> type[BaseModel] | None:
        """The section's model class (None for a free mapping), for the key walkers of
        :mod:`ballplate_cli.config.errors`."""
        settings = section_settings(self.key)
        return settings.model if settings is not None else None


def section_settings(key: str) -> Any:
    """The :class:`~ballplate_cli.control.base.Settings` a registered controller declares for
    ``controller.<key>``, or None."""
    from ballplate_cli.control import registry

    found = registry.settings_sections().get(key)
    return found[0] if found is not None else None


def validate_section(key: str, value: Any) -> Any:
    """``controller.<key>`` checked against the declaring entry's model (an instance of it), or
    as a free mapping (a dict, or None) when the entry has no model."""
    settings = section_settings(key)
    model = settings.model if settings is not None else None
    if model is None:
        if value is None:
            return None
        if not isinstance(value, Mapping):
            raise _fail(f"must be a mapping, got {_num(value)}")
        for k in value:
            if not isinstance(k, str):
                raise _fail(f"must be a text, got {_num(k)}", f"{_num(k)}")
        return dict(value)
    if isinstance(value, model):
        return value
    try:
        return model.model_validate(value)
    except ValidationError as exc:
        err = _convert(exc, "", model)
        raise _fail(err.message, "" if err.field == _ROOT else err.field) from None


def section_default(key: str) -> Any:
    """The default of ``controller.<key>``: the declaring entry's model with its defaults, or
    None for a free mapping."""
    settings = section_settings(key)
    return settings.model() if settings is not None and settings.model is not None else None


def _own_section(key: str) -> Any:
    return Annotated[Any, OwnSection(key), BeforeValidator(functools.partial(validate_section, key))]


class ControllerConfig(_Section):
    """Controller (Sections 3.1-3.3).

    Parameters
    ----------
    kind : str
        A kind of the controller registry (:mod:`ballplate_cli.control.registry`): FSFB with
        integral action ``integral`` (3.1), SISO sliding mode ``sliding_mode`` (3.2), FSFB with
        feed forward ``feedforward`` (3.3), the same with the feed-forward torque turned off
        ``feedforward_off`` (3.3.3), or the torque-aware ``optimal_tracking``.
    tau : float or None
        Time constant of the setpoint smoothing (3.3) [s]; ``None`` = the kind's own value
        (``default_tau`` in the controller registry: the thesis's 1 s, 2 s for sliding mode,
        :data:`THESIS_TAU`).
    smoothing : {'componentwise', 'consistent', 'none'}
        How (3.3) is applied: to every setpoint component from its initial value (ERRATA
        clarification), in a dynamically consistent way, or not at all.
    gains : GainsConfig
        Feedback gains for the linear-gain controllers.
    sliding : SlidingSettings
        Sliding-mode parameters, the section the ``sliding_mode`` entry declares
        (:class:`ballplate_cli.control.sliding_mode.SlidingSettings`).
    sample_rate : float or None
        Discrete-time controller [Hz]: sample the state and hold the torques (zero-order hold)
        every 1/sample_rate s; ``None`` = continuous time, as in the thesis.
    delay : int
        Computation delay [samples] between sampling and applying the torques (0..16).
    recovery : {'none', 'resmooth', 'replan'}
        ``resmooth`` re-applies the smoothing (3.3) from the disturbed state when the tracking
        error e = |e_p + h e_v| (position error e_p extrapolated ``recovery_horizon`` h ahead by
        the velocity error e_v) exceeds its own running mean by ``recovery_threshold``.
        ``replan`` (``orbit_mpc``, which also runs it for ``resmooth``: it tracks its own plan,
        not the smoothed setpoint) plans a new torque-feasible way back onto its orbit from the
        state it sees whenever e, measured against the plan it follows, exceeds
        ``recovery_threshold`` (``controller.mpc.replan_*``). Outputs name the law that ran.
    recovery_threshold : float
        How far [m] that error must exceed its running mean to start a recovery (default 0.02).
    recovery_window : float
        Time constant [s] of that running mean of the position error (default 0.25): the
        controller's normal tracking error (3.7 cm for the integral controller) and its start-up
        transient do not trigger the recovery, a sudden deviation does. The mean is frozen while
        a recovery is in progress.
    recovery_horizon : float
        h [s] of that error (default 0.2; 0 = the position error alone): a poke changes the
        velocity at once, so the velocity term detects it before the ball has moved.
    model_params : dict or None
        The plant parameters the controller is designed on (gains, feed-forward, Kalman model);
        ``None`` = ``plant.params``. Keys as ``plant.params``.
    optimal : dict or None
        ``optimal_tracking`` design options: model (coupled | linear), margin (0.1),
        n_intervals (100), torque_rate_weight, tol, max_iter, transition (planned | blend).

    Notes
    -----
    ``sliding`` and ``optimal`` are the sections of the package's own controllers; a controller
    registered later (a plugin) may declare its own section ``controller.<key>``, which is
    accepted and checked against its model here (read it with :meth:`section`).
    """

    model_config = ConfigDict(extra="allow", frozen=True)

    kind: ControllerKind = "feedforward"
    sample_rate: PosFloat | None = None
    delay: Delay = 0
    recovery: Recovery = "none"
    recovery_threshold: PosFloat = 0.02
    recovery_window: PosFloat = 0.25
    recovery_horizon: NonNegFloat = 0.2
    model_params: dict[str, float] | None = None
    optimal: _own_section("optimal") = None
    tau: PosFloat | None = None
    smoothing: Smoothing = "componentwise"
    gains: GainsConfig = Field(default_factory=GainsConfig)
    sliding: _own_section("sliding") = Field(default_factory=lambda: section_default("sliding"))

    @classmethod
    def extra_sections(cls) -> dict[str, type[BaseModel] | None]:
        """Sections declared by registered controllers beyond this class's own fields (their
        model class, or None for a free mapping), for the key walkers of
        :mod:`ballplate_cli.config.errors`."""
        from ballplate_cli.control import registry

        return {key: settings.model for key, (settings, _) in registry.settings_sections().items()
                if key not in cls.model_fields}

    @model_validator(mode="after")
    def _declared_sections(self) -> "ControllerConfig":
        extra = self.__pydantic_extra__ or {}
        if extra:
            declared = self.extra_sections()
            for key in list(extra):
                if key not in declared:
                    allowed = [*type(self).model_fields, *declared]
                    name = shown_name(key)
                    if name is None:
                        raise _fail("unknown field: a key that is not a field name; allowed: "
                                    + ", ".join(allowed), key)
                    raise _fail(f"unknown field {name}; allowed: {', '.join(allowed)}"
                                + _suggest(key, allowed), key)
                try:
                    extra[key] = validate_section(key, extra[key])
                except PydanticCustomError as exc:
                    ctx = exc.context or {}
                    sub = ctx.get("subpath")
                    raise _fail(ctx.get("message", str(exc)),
                                f"{key}.{sub}" if sub not in (None, "") else key) from None
        return self

    @model_validator(mode="after")
    def _recovery_of_kind(self) -> "ControllerConfig":
        from ballplate_cli.control import registry

        try:
            registry.get(self.kind).recovery_law(self.recovery)
        except ValueError as exc:
            raise _fail(str(exc).removeprefix("controller.recovery: "), "recovery") from None
        return self

    def section(self, key: str) -> Any:
        """``controller.<key>``: a section declared by a controller's entry (its model instance,
        a dict, or None when not given)."""
        if key in type(self).model_fields:
            return getattr(self, key)
        extra = self.__pydantic_extra__ or {}
        return extra[key] if key in extra else section_default(key)

    def section_given(self, key: str) -> bool:
        """Whether ``controller.<key>`` was given (and not null) in the config."""
        if key in type(self).model_fields:
            return key in self.model_fields_set and getattr(self, key) is not None
        return (self.__pydantic_extra__ or {}).get(key) is not None

    def own_settings(self) -> Any:
        """The section of this config's own controller kind (None when it declares none)."""
        from ballplate_cli.control import registry

        settings = registry.get(self.kind).settings
        return None if settings is None else self.section(settings.key)

    @property
    def tau_value(self) -> float:
        """Smoothing time constant actually used [s]."""
        from ballplate_cli.control import registry

        return registry.get(self.kind).default_tau if self.tau is None else float(self.tau)
