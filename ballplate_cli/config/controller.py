"""The ``controller`` section: kind, setpoint smoothing, LQR weights or gains, sliding mode."""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BeforeValidator, Field, model_validator

from ballplate_cli.config.errors import _fail, _num
from ballplate_cli.config.fields import (
    THESIS_Q_DIAG,
    THESIS_R,
    ControllerKind,
    Measurement,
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
    sliding : SlidingConfig
        Sliding-mode parameters.
    sample_rate : float or None
        Discrete-time controller [Hz]: sample the state and hold the torques (zero-order hold)
        every 1/sample_rate s; ``None`` = continuous time, as in the thesis.
    delay : int
        Computation delay [samples] between sampling and applying the torques (0..16).
    recovery : {'none', 'resmooth'}
        ``resmooth`` re-applies the smoothing (3.3) from the disturbed state when the tracking
        error e = |e_p + h e_v| (position error e_p extrapolated ``recovery_horizon`` h ahead by
        the velocity error e_v) exceeds its own running mean by ``recovery_threshold``.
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
    """

    kind: ControllerKind = "feedforward"
    sample_rate: PosFloat | None = None
    delay: Delay = 0
    recovery: Recovery = "none"
    recovery_threshold: PosFloat = 0.02
    recovery_window: PosFloat = 0.25
    recovery_horizon: NonNegFloat = 0.2
    model_params: dict[str, float] | None = None
    optimal: dict[str, Any] | None = None
    tau: PosFloat | None = None
    smoothing: Smoothing = "componentwise"
    gains: GainsConfig = Field(default_factory=GainsConfig)
    sliding: SlidingConfig = Field(default_factory=SlidingConfig)

    @property
    def tau_value(self) -> float:
        """Smoothing time constant actually used [s]."""
        from ballplate_cli.control import registry

        return registry.get(self.kind).default_tau if self.tau is None else float(self.tau)
