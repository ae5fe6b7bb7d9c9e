"""Fit plant parameters to a rig's log by multiple shooting.

The log (:class:`~ballplate_cli.analysis.rig_log.RigLog`) is cut into short windows (0.5 s by
default; a gap in the log ends a window). Each window replays the logged torques through the
plant (:func:`~ballplate_cli.identify.replay.replay_windows`) from its own start state, so a long
log never diverges: the unstable open-loop plant only has one window's time to drift. The
unknowns are the named parameters and every window's full start state, positions, angles *and
velocities*; :func:`scipy.optimize.least_squares` minimises the weighted difference between the
replayed and the logged x, y, beta, gamma over all windows.

Why the start velocities are free parameters: the log has no velocities, and differencing a
camera position with 1 mm noise at 200 Hz gives rates with 0.3 m/s of noise, while smoothing
lags and biases them. Left free, each window's velocities are set by its own samples through the
plant's dynamics, and their uncertainty enters the parameters' confidence intervals through the
Jacobian. A local straight-line fit over the window's first samples only seeds them.

The confidence intervals come from the Jacobian J at the optimum: the covariance of the
parameters is s^2 (J^T J)^-1 restricted to them (the window states eliminated exactly, by the
Schur complement of their blocks), s^2 the residual variance (weighted sum of squares over the
degrees of freedom), and the 95 % interval is the Student-t quantile times the standard error.
Each measured channel is weighted by its own noise level: first estimated from the log's second
differences, then re-estimated from the first fit's residuals and fitted again.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ballplate_cli.analysis.rig_log import (
    MEASURED_COLUMNS,
    MEASURED_STATE_INDEX,
    MEASURED_UNITS,
    VOLTAGE_COLUMNS,
    RigLog,
)
from ballplate_cli.fieldtypes import close_match
from ballplate_cli.hardware.actuators import AP_SIZE, DC_MOTOR_FIELDS, design_actuator
from ballplate_cli.model.params import (
    PARAM_BOUNDS,
    PARAM_ORDER,
    UNITS,
    FrictionParameters,
    PlantParameters,
)
from ballplate_cli.model.plant import AXLE_CODES, PLANT_MODELS, friction_plant_vector

#: Default window length [s].
DEFAULT_WINDOW = 0.5
#: Default largest integration step of the replay [s].
DEFAULT_STEP = 2e-3
#: A gap is an interval longer than this many times the log's median interval (default).
GAP_FACTOR = 5.0
#: Least time between two progress lines of a fit [s].
PROGRESS_SECONDS = 5.0
#: Fewest rows a window needs (its 8 start states are unknowns).
MIN_WINDOW_ROWS = 10

#: Friction parameters that can be fitted: name -> (FrictionParameters field, axle or None).
FRICTION_NAMES = {"viscous_beta": ("viscous", 0), "viscous_gamma": ("viscous", 1),
                  "coulomb_beta": ("coulomb", 0), "coulomb_gamma": ("coulomb", 1),
                  "rolling": ("rolling", None)}
#: Torque gain k and offset b per axis: the axle gets k T + b for the logged T.
INPUT_NAMES = ("torque_gain_beta", "torque_gain_gamma", "torque_offset_beta", "torque_offset_gamma")
#: Sensor offsets: the log reads the true value plus the offset (x, y [m], beta, gamma [rad]).
OFFSET_NAMES = ("offset_x", "offset_y", "offset_beta", "offset_gamma")
#: The DC motor's constants that can be fitted from a voltage log: name -> ``actuator.dc_motor``
#: field. Only two combinations of them act on the axle, eta N K_t / R and eta N^2 K_t K_e / R
#: (the quasi-static motor), so fit two at most (e.g. the torque and back-EMF constants).
MOTOR_NAMES = {"motor_resistance": "resistance", "motor_torque_constant": "torque_constant",
               "motor_back_emf_constant": "back_emf_constant", "motor_gear_ratio": "gear_ratio",
               "motor_efficiency": "efficiency"}

#: Every name ``fit`` accepts: Table 1.1's parameters that enter the plant's right-hand side,
#: the friction constants, the torque gains and offsets, the sensor offsets, the motor constants.
FIT_NAMES = (*PARAM_ORDER, *FRICTION_NAMES, *INPUT_NAMES, *OFFSET_NAMES, *MOTOR_NAMES)

_FRICTION_UNITS = {"viscous_beta": "N m s/rad", "viscous_gamma": "N m s/rad", "coulomb_beta": "N m",
                   "coulomb_gamma": "N m", "rolling": "-"}
_INPUT_UNITS = {"torque_gain_beta": "-", "torque_gain_gamma": "-", "torque_offset_beta": "N m",
                "torque_offset_gamma": "N m"}
_OFFSET_UNITS = dict(zip(OFFSET_NAMES, MEASURED_UNITS))
_MOTOR_UNITS = {k: DC_MOTOR_FIELDS[f][0] for k, f in MOTOR_NAMES.items()}
#: Unit of every fittable parameter.
FIT_UNITS = {**{k: UNITS[k] for k in PARAM_ORDER}, **_FRICTION_UNITS, **_INPUT_UNITS, **_OFFSET_UNITS,
             **_MOTOR_UNITS}

#: Typical size of each start-state component (x_scale of the solver) [m, m/s, rad, rad/s].
_STATE_SCALE = np.array([0.1, 0.1, 0.05, 0.2, 0.1, 0.1, 0.05, 0.2])


class FitInputError(ValueError):
    """A fit request that cannot be carried out; ``field`` names the input (``fit``,
    ``window``, ``rows``, ...), the message is one line saying what is allowed."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class Plant:
    """The plant the fit starts from (and the fixed values of every parameter not fitted).

    Parameters
    ----------
    model : {'coupled', 'decoupled', 'linear'}
        Plant model (``plant.model``).
    axle_order : {'beta_outer', 'gamma_outer'}
        U-joint axle fixed to the base.
    params : PlantParameters
        Table 1.1 parameters [SI].
    friction : FrictionParameters
        Axle friction and rolling resistance (zero: none).
    torque_gain : tuple of float
        Gain of the (beta, gamma) torque [-]: the axle gets gain * logged + offset.
    torque_offset : tuple of float
        Offset of the (beta, gamma) torque [N m].
    sensor_offset : tuple of float
        What the log reads above the true x [m], y [m], beta [rad], gamma [rad].
    motor : dict or None
        The ``actuator.dc_motor`` section of a rig whose motors take voltages (field -> value,
        SI units): a log with voltage columns is then replayed through this motor. None: the
        log's torques act on the axles.
    """

    model: str = "coupled"
    axle_order: str = "beta_outer"
    params: PlantParameters = field(default_factory=PlantParameters)
    friction: FrictionParameters = field(default_factory=FrictionParameters)
    torque_gain: tuple[float, float] = (1.0, 1.0)
    torque_offset: tuple[float, float] = (0.0, 0.0)
    sensor_offset: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    motor: dict | None = None

    def value(self, name: str) -> float:
        """The current value of fittable parameter ``name`` (SI units)."""
        if name in MOTOR_NAMES:
            return float(self.motor_values()[MOTOR_NAMES[name]])
        if name in PARAM_ORDER:
            return float(self.params.as_dict()[name])
        if name in FRICTION_NAMES:
            attr, axle = FRICTION_NAMES[name]
            v = getattr(self.friction, attr)
            return float(v if axle is None else v[axle])
        if name in INPUT_NAMES:
            i = INPUT_NAMES.index(name)
            return float((self.torque_gain + self.torque_offset)[i])
        return float(self.sensor_offset[OFFSET_NAMES.index(name)])

    def with_values(self, values: dict[str, float]) -> "Plant":
        """A copy with the named parameters set (names of :data:`FIT_NAMES`)."""
        plant = {k: float(v) for k, v in values.items() if k in PARAM_ORDER}
        params = self.params.replace(**plant) if plant else self.params
        fr = {"viscous": list(self.friction.viscous), "coulomb": list(self.friction.coulomb),
              "rolling": self.friction.rolling}
        for k, v in values.items():
            if k in FRICTION_NAMES:
                attr, axle = FRICTION_NAMES[k]
                if axle is None:
                    fr[attr] = float(v)
                else:
                    fr[attr][axle] = float(v)
        friction = dataclasses.replace(self.friction, viscous=tuple(fr["viscous"]),
                                       coulomb=tuple(fr["coulomb"]), rolling=fr["rolling"])
        inp = list(self.torque_gain + self.torque_offset)
        off = list(self.sensor_offset)
        motor = self.motor
        for k, v in values.items():
            if k in INPUT_NAMES:
                inp[INPUT_NAMES.index(k)] = float(v)
            elif k in OFFSET_NAMES:
                off[OFFSET_NAMES.index(k)] = float(v)
            elif k in MOTOR_NAMES:
                motor = dict(motor if motor is not None else self.motor or {})
                if motor.get("back_emf_constant") is None and "torque_constant" in motor:
                    motor["back_emf_constant"] = motor["torque_constant"]  # fitted apart from now on
                motor[MOTOR_NAMES[k]] = float(v)
        return dataclasses.replace(self, params=params, friction=friction,
                                   torque_gain=(inp[0], inp[1]), torque_offset=(inp[2], inp[3]),
                                   sensor_offset=tuple(off), motor=motor)

    def motor_values(self) -> dict:
        """The motor's constants with their defaults filled in (K_e = K_t when not given).

        Raises
        ------
        FitInputError
            ``field`` ``plant``: the plant has no motor.
        """
        if self.motor is None:
            raise FitInputError("plant", "the plant has no DC motor: give a config with "
                                "actuator.model dc_motor")
        out = {k: d for k, (_, _, _, d) in DC_MOTOR_FIELDS.items() if d is not None}
        out.update({k: v for k, v in self.motor.items() if v is not None})
        out.setdefault("back_emf_constant", out["torque_constant"])
        return out

    def actuator_vector(self) -> np.ndarray:
        """The motor's actuator vector (:func:`~ballplate_cli.hardware.actuators.design_actuator`);
        zeros when the plant has no motor."""
        if self.motor is None:
            return np.zeros(AP_SIZE)
        return design_actuator({"model": "dc_motor", "dc_motor": dict(self.motor)}, self.params)

    def vector(self) -> np.ndarray:
        """The friction plant slot's parameter vector."""
        return friction_plant_vector(self.model, self.params, self.friction, self.axle_order)



@dataclass
class FitResult:
    """The outcome of :func:`fit_log`.

    Attributes
    ----------
    names : list of str
        The fitted parameters, in the order given.
    values, nominal, stderr, ci95 : dict of str to float
        Fitted value, starting value, standard error and half-width of the 95 % confidence
        interval (value +- ci95) of each, SI units (:data:`FIT_UNITS`); ``ci95`` is inf for a
        parameter the log does not determine.
    correlation : ndarray (P, P)
        Correlation matrix of the fitted parameters (NaN when not determined).
    plant : Plant
        The starting plant with the fitted values.
    t : ndarray (N,)
        The log's instants [s].
    measured, predicted : ndarray (N, 4)
        Logged and replayed x, y [m], beta, gamma [rad] (NaN outside the windows).
    windows : ndarray (W, 2) of int
        First and last row of each window.
    window_states : ndarray (W, 8)
        Fitted start state of each window, state order (1.2).
    noise_std : ndarray (4,)
        Residual RMS of each channel at the optimum (the weights' scale) [m, m, rad, rad].
    residual_scale : float
        s, the RMS of the weighted residuals over the degrees of freedom [-].
    n_residuals, n_unknowns : int
        Residuals used and unknowns fitted (parameters + 8 per window).
    nfev : int
        Replays of the log (residual evaluations, finite-difference Jacobians included; both
        stages).
    success : bool
        Whether the solver reports convergence.
    message : str
        The solver's message.
    warnings : list of str
        What limits the result: confounded parameters, values at a bound, windows dropped.
    window : float
        Window length used [s].
    replayed_input : {'torque', 'voltage'}
        What drove the replay: the logged axle torques, or the logged motor voltages through
        the plant's DC motor.
    """

    names: list[str]
    values: dict[str, float]
    nominal: dict[str, float]
    stderr: dict[str, float]
    ci95: dict[str, float]
    correlation: np.ndarray
    plant: Plant
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    windows: np.ndarray
    window_states: np.ndarray
    noise_std: np.ndarray
    residual_scale: float
    n_residuals: int
    n_unknowns: int
    nfev: int
    success: bool
    message: str
    warnings: list[str]
    window: float
    replayed_input: str = "torque"

    def as_dict(self) -> dict:
        """``{"params": name -> value, "ci95": name -> half-width}`` (SI units; a parameter
        the log does not determine has ``ci95`` None)."""
        return {"params": dict(self.values),
                "ci95": {k: (v if math.isfinite(v) else None) for k, v in self.ci95.items()}}


def check_fit_names(names: Sequence[str]) -> list[str]:
    """The names, checked against :data:`FIT_NAMES` (duplicates dropped, order kept).

    Raises
    ------
    FitInputError
        ``field`` ``fit``: an unknown name (with "did you mean" and the allowed names), or none.
    """
    out = list(dict.fromkeys(n.strip() for n in names if n.strip()))
    if not out:
        raise FitInputError("fit", f"name at least one parameter; allowed: {', '.join(FIT_NAMES)}")
    for name in out:
        if name not in FIT_NAMES:
            close = close_match(name, FIT_NAMES)
            hint = f" (did you mean '{close}'?)" if close else ""
            raise FitInputError("fit", f"unknown parameter {name!r}{hint}; allowed: {', '.join(FIT_NAMES)}")
    return out


def uses_voltages(log: RigLog, plant: Plant) -> bool:
    """Whether the replay is driven by the log's voltages through the plant's motor (the log has
    voltage columns and the plant a DC motor) rather than by its torques."""
    return log.voltage is not None and plant.motor is not None


def make_windows(t: np.ndarray, window: float, max_gap: float | None = None,
                 unknown_input: np.ndarray | None = None) -> np.ndarray:
    """Consecutive, non-overlapping windows of at most ``window`` seconds, none across a gap.

    Parameters
    ----------
    t : ndarray (N,)
        Strictly increasing instants [s].
    window : float
        Largest window length [s].
    max_gap : float or None
        An interval longer than this [s] is a gap (the torque in it is not known); default
        :data:`GAP_FACTOR` times the median interval.
    unknown_input : ndarray (N,) of bool or None
        Rows whose input (the voltage) is not known: the interval after such a row is a gap.

    Returns
    -------
    ndarray (W, 2) of int64
        First and last row of each window with at least :data:`MIN_WINDOW_ROWS` rows.
    """
    dt = np.diff(t)
    gap = GAP_FACTOR * float(np.median(dt)) if max_gap is None else float(max_gap)
    cut = dt > gap
    if unknown_input is not None:
        cut |= np.asarray(unknown_input, dtype=bool)[:-1]
    breaks = np.flatnonzero(cut)  # a gap follows row b
    seg_starts = np.concatenate([[0], breaks + 1])
    seg_ends = np.concatenate([breaks, [t.size - 1]])
    out = []
    for s0, s1 in zip(seg_starts, seg_ends):
        i = int(s0)
        while i <= s1:
            j = int(np.searchsorted(t, t[i] + window * (1.0 + 1e-9), side="right") - 1)
            j = min(max(j, i), int(s1))
            if j - i + 1 >= MIN_WINDOW_ROWS:
                out.append((i, j))
            i = j + 1
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def _bounds(name: str, nominal: float) -> tuple[float, float]:
    if name in PARAM_BOUNDS:
        lo, hi, _ = PARAM_BOUNDS[name]
        return lo, hi
    if name in FRICTION_NAMES:
        return 0.0, np.inf
    if name.startswith("torque_gain"):
        return 1e-3, 1e3
    if name in MOTOR_NAMES:  # > 0 (efficiency <= 1); a factor of 1000 either way
        return 1e-3 * nominal, (1.0 if name == "motor_efficiency" else 1e3 * nominal)
    return -np.inf, np.inf


def _scale(name: str, nominal: float) -> float:
    if name in PARAM_ORDER or name in MOTOR_NAMES:
        return abs(nominal)
    return {"viscous_beta": 0.01, "viscous_gamma": 0.01, "coulomb_beta": 0.01, "coulomb_gamma": 0.01,
            "rolling": 0.01, "torque_gain_beta": 1.0, "torque_gain_gamma": 1.0,
            "torque_offset_beta": 0.01, "torque_offset_gamma": 0.01, "offset_x": 0.01,
            "offset_y": 0.01, "offset_beta": 0.01, "offset_gamma": 0.01}[name]


def _noise_from_differences(t, measured, windows) -> np.ndarray:
    """A first estimate of each channel's noise std: the RMS of the second differences of
    consecutive finite samples within the windows over sqrt(6) (white noise), floored."""
    out = np.empty(4)
    for c in range(4):
        d2 = []
        for i0, i1 in windows:
            y = measured[i0:i1 + 1, c]
            d = y[2:] - 2.0 * y[1:-1] + y[:-2]
            d2.append(d[np.isfinite(d)])
        d = np.concatenate(d2) if d2 else np.zeros(0)
        out[c] = math.sqrt(float(np.mean(d * d)) / 6.0) if d.size else 0.0
    return np.maximum(out, 1e-9)


def _start_states(t, measured, windows, plant: Plant) -> np.ndarray:
    """Seed of each window's start state: a straight line fitted to the first (up to 10)
    finite samples of each channel gives its value and rate at the window's start."""
    x0 = np.zeros((len(windows), 8))
    off = np.array(plant.sensor_offset)
    for w, (i0, i1) in enumerate(windows):
        for c, s in enumerate(MEASURED_STATE_INDEX):
            rows = np.arange(i0, i1 + 1)
            y = measured[rows, c]
            ok = np.isfinite(y)
            rows, y = rows[ok][:10], y[ok][:10] - off[c]
            if rows.size == 0:
                continue
            if rows.size == 1:
                x0[w, s] = y[0]
                continue
            slope, icpt = np.polyfit(t[rows] - t[i0], y, 1)
            x0[w, s], x0[w, s + 1] = icpt, slope
    return x0


class _Problem:
    """The residuals of a fit: parameters and window start states -> weighted errors."""

    def __init__(self, log: RigLog, names, plant: Plant, windows, h_max):
        self.log, self.names, self.plant, self.windows, self.h_max = log, names, plant, windows, h_max
        self.voltage_mode = uses_voltages(log, plant)
        self.inputs = np.ascontiguousarray(log.voltage if self.voltage_mode else log.torque, dtype=np.float64)
        self.t = np.ascontiguousarray(log.t, dtype=np.float64)
        self.first = np.ascontiguousarray(windows[:, 0])
        self.last = np.ascontiguousarray(windows[:, 1])
        rows, chans, wins = [], [], []
        for w, (i0, i1) in enumerate(windows):
            r = np.arange(i0, i1 + 1)
            ok = np.isfinite(log.measured[r])
            rr, cc = np.nonzero(ok)
            rows.append(r[rr])
            chans.append(cc)
            wins.append(np.full(rr.size, w))
        self.rows = np.concatenate(rows)
        self.chans = np.concatenate(chans)
        self.wins = np.concatenate(wins)
        self.meas = log.measured[self.rows, self.chans]
        self.state_col = np.array(MEASURED_STATE_INDEX)[self.chans]
        self.P = len(names)
        self.W = len(windows)
        self.weights = np.ones(4)
        self.replays = 0
        self._last = None
        self.progress: Callable[[str], None] | None = None
        self.stage = 1
        self._t0 = self._said = time.monotonic()

    def set_weights(self, weights: np.ndarray) -> None:
        """Weigh each channel's errors by 1 / weights[channel] from now on."""
        self.weights = np.asarray(weights, dtype=np.float64)
        self._last = None

    def unpack(self, theta):
        plant = self.plant.with_values(dict(zip(self.names, theta[:self.P])))
        return plant, theta[self.P:].reshape(self.W, 8)

    def predict(self, theta) -> tuple[Plant, np.ndarray]:
        """(plant, replayed states (N, 8); NaN outside the windows)."""
        from ballplate_cli.identify.replay import replay_windows

        key = tuple(float(v) for v in theta[:self.P])
        if getattr(self, "_key", None) != key:  # the Jacobian's state columns keep the plant
            plant = self.plant.with_values(dict(zip(self.names, key)))
            ap = plant.actuator_vector() if self.voltage_mode else np.zeros(AP_SIZE)
            self._key, self._cached = key, (plant, plant.vector(), ap, np.array(plant.torque_gain),
                                            np.array(plant.torque_offset))
        plant, pp, ap, gain, offset = self._cached
        x0s = np.ascontiguousarray(theta[self.P:].reshape(self.W, 8))
        pred = np.full((self.t.size, 8), np.nan)
        replay_windows(pp, x0s, self.t, self.inputs, gain, offset, ap, self.voltage_mode, self.first,
                       self.last, self.h_max, pred)
        return plant, pred

    def errors(self, theta) -> np.ndarray:
        """Unweighted replayed-minus-logged values of every residual [m or rad]."""
        plant, pred = self.predict(theta)
        model = pred[self.rows, self.state_col] + np.array(plant.sensor_offset)[self.chans]
        return model - self.meas

    def __call__(self, theta) -> np.ndarray:
        r = self.errors(theta) / self.weights[self.chans]
        self.replays += 1
        if self.progress is not None and time.monotonic() - self._said >= PROGRESS_SECONDS:
            self._said = time.monotonic()
            self.progress(f"fit: stage {self.stage}/2, {self.replays} replays, weighted cost "
                          f"{0.5 * float(r @ r):.6g}, {self._said - self._t0:.0f} s")
        self._last = (np.array(theta, dtype=np.float64), r)
        return r

    def jacobian(self, theta, ub) -> np.ndarray:
        """Dense forward-difference Jacobian of :meth:`__call__` (m, P + 8 W), in P + 8 replays.

        The windows are independent, so component j of every window's start state is stepped in
        one replay (a group), and each residual row takes its own window's column; each parameter
        is a group of its own. Steps are sqrt(eps) times max(1, |value|), taken backwards where a
        forward step would cross an upper bound.
        """
        theta = np.asarray(theta, dtype=np.float64)
        last = self._last
        f0 = last[1] if last is not None and np.array_equal(last[0], theta) else self(theta)
        n = self.P + 8 * self.W
        J = np.zeros((f0.size, n))
        base = math.sqrt(np.finfo(float).eps)
        h = base * np.maximum(1.0, np.abs(theta))
        h = np.where(theta + h > ub, -h, h)
        row_col = self.P + 8 * self.wins
        rows = np.arange(f0.size)
        for k in range(self.P + 8):
            x = theta.copy()
            if k < self.P:
                x[k] += h[k]
                J[:, k] = (self(x) - f0) / (x[k] - theta[k])
            else:
                cols = self.P + 8 * np.arange(self.W) + (k - self.P)
                x[cols] += h[cols]
                step = x[cols] - theta[cols]
                J[rows, row_col + (k - self.P)] = (self(x) - f0) / step[self.wins]
        self._last = (theta.copy(), f0)
        return J

    def sparsity(self):
        from scipy.sparse import lil_matrix

        m, n = self.rows.size, self.P + 8 * self.W
        S = lil_matrix((m, n), dtype=np.int8)
        S[:, :self.P] = 1
        for w in range(self.W):
            idx = np.flatnonzero(self.wins == w)
            S[idx[0]:idx[-1] + 1, self.P + 8 * w:self.P + 8 * w + 8] = 1
        return S.tocsr()


def fit_log(log: RigLog, fit: Sequence[str], plant: Plant | None = None, *,
            window: float = DEFAULT_WINDOW, max_gap: float | None = None,
            step: float = DEFAULT_STEP, max_nfev: int | None = None,
            progress: Callable[[str], None] | None = None) -> FitResult:
    """Fit the named parameters to a log (see the module docstring for the method).

    Parameters
    ----------
    log : RigLog
        The rig's log: instants [s], measured x, y [m], beta, gamma [rad], applied torques [N m].
    fit : sequence of str
        Names of :data:`FIT_NAMES` to fit.
    plant : Plant or None
        The starting plant and the fixed values of everything not fitted (default: the thesis's
        coupled plant, Table 1.1, no friction, unit torque gains, no offsets).
    window : float
        Window length [s] (> 0); each window's start state is fitted.
    max_gap : float or None
        Longest interval that is not a gap [s] (default: 5 times the median interval).
    step : float
        Largest integration step of the replay [s] (> 0).
    max_nfev : int or None
        Residual evaluations allowed per solver stage (None: the solver's default).
    progress : callable or None
        Called with a one-line status (stage, replays, weighted cost, elapsed time) at most
        every :data:`PROGRESS_SECONDS` while the fit runs; None: silent.

    Returns
    -------
    FitResult

    Raises
    ------
    FitInputError
        Unknown names (``fit``), a bad window or step (``window``, ``step``, ``max_gap``), or a log
        too short to fit (``rows``: fewer residuals than unknowns, or no window with
        :data:`MIN_WINDOW_ROWS` rows).
    """
    from scipy import stats

    names = check_fit_names(fit)
    plant = plant or Plant()
    if plant.model not in PLANT_MODELS or plant.axle_order not in AXLE_CODES:
        raise FitInputError("plant", f"unknown plant model/axle order {plant.model!r}/{plant.axle_order!r}")
    for what, v in (("window", window), ("step", step)) + ((("max_gap", max_gap),) if max_gap is not None else ()):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise FitInputError(what, f"must be a number of seconds > 0, got {v!r}")
    motor_names = [k for k in names if k in MOTOR_NAMES]
    if motor_names and plant.motor is None:
        raise FitInputError("fit", f"{motor_names[0]} is a constant of the DC motor: give a config "
                            "with actuator.model dc_motor (--config) to start from")
    if motor_names and log.voltage is None:
        raise FitInputError("fit", f"{motor_names[0]}: fitting the motor's constants needs the motor "
                            f"voltages, the log's columns {', '.join(VOLTAGE_COLUMNS)} [V]; the log has "
                            "torques only, which the motor's constants leave no trace in")
    windows = _windows(log, plant, window, max_gap)
    if len(windows) == 0:
        raise FitInputError("rows", f"no window of {window:g} s holds {MIN_WINDOW_ROWS} rows between "
                            "gaps; the log is too short or too sparse (use a longer --window)")
    prob = _Problem(log, names, plant, windows, step)
    prob.progress = progress
    n_unknowns = prob.P + 8 * prob.W
    if prob.rows.size <= n_unknowns + 1:
        raise FitInputError("rows", f"{prob.rows.size} measurements for {n_unknowns} unknowns "
                            f"({prob.P} parameters + 8 start states in each of {prob.W} windows); the "
                            "log is too short")
    nominal = {k: plant.value(k) for k in names}
    theta0 = np.concatenate([[nominal[k] for k in names],
                             _start_states(log.t, log.measured, windows, plant).ravel()])
    lb = np.concatenate([[_bounds(k, nominal[k])[0] for k in names], np.full(8 * prob.W, -np.inf)])
    ub = np.concatenate([[_bounds(k, nominal[k])[1] for k in names], np.full(8 * prob.W, np.inf)])
    theta0 = np.clip(theta0, lb, ub)
    scale = np.concatenate([[_scale(k, nominal[k]) for k in names], np.tile(_STATE_SCALE, prob.W)])
    prob.set_weights(_noise_from_differences(log.t, log.measured, windows))
    res = None
    for stage in range(2):  # the second stage weighs each channel by the first one's residuals
        prob.stage = stage + 1
        res = _least_squares(prob, theta0, lb, ub, scale, max_nfev)
        theta0 = res.x
        if stage == 0:
            prob.set_weights(_channel_rms(prob, prob.errors(res.x)))
    nfev = prob.replays
    # the covariance at the optimum: the solver's Jacobian there, with the weights it used
    r = res.fun
    J = res.jac.tocsr() if hasattr(res.jac, "tocsr") else _csr(res.jac)
    m = r.size
    dof = m - n_unknowns
    s2 = float(r @ r) / dof
    cov = _parameter_covariance(J, prob)
    t975 = float(stats.t.ppf(0.975, dof))
    values = dict(zip(names, map(float, res.x[:prob.P])))
    stderr, ci95, warnings = {}, {}, []
    determined = np.all(np.isfinite(cov))
    for i, k in enumerate(names):
        var = s2 * cov[i, i] if determined else math.inf
        stderr[k] = math.sqrt(var) if var >= 0 else math.inf
        ci95[k] = t975 * stderr[k]
    if not determined:
        warnings.append("the log does not determine the fitted parameters together (their "
                        "information matrix is singular): fit fewer of them")
        corr = np.full((prob.P, prob.P), np.nan)
    else:
        d = np.sqrt(np.diag(cov))
        corr = cov / np.outer(d, d)
        for i in range(prob.P):
            for j in range(i + 1, prob.P):
                if abs(corr[i, j]) > 0.99:
                    warnings.append(f"{names[i]} and {names[j]} are nearly confounded in this log "
                                    f"(correlation {corr[i, j]:+.4f}): their intervals are wide")
    for i, k in enumerate(names):
        lo, hi = lb[i], ub[i]
        if (math.isfinite(lo) and values[k] <= lo + 1e-9 * max(1.0, abs(lo))) or \
                (math.isfinite(hi) and values[k] >= hi - 1e-9 * max(1.0, abs(hi))):
            warnings.append(f"{k} ends at its bound {values[k]:g} {FIT_UNITS[k]}: its interval "
                            "assumes an interior optimum")
    fitted, pred = prob.predict(res.x)
    predicted = pred[:, list(MEASURED_STATE_INDEX)] + np.array(fitted.sensor_offset)
    inside = np.zeros(log.t.size, dtype=bool)
    for i0, i1 in windows:
        inside[i0:i1 + 1] = True
    predicted[~inside] = np.nan
    if log.voltage is not None and plant.motor is None:
        warnings.append(f"the log's voltages ({', '.join(VOLTAGE_COLUMNS)}) were not used: the plant has "
                        "no DC motor (give a config with actuator.model dc_motor to replay them)")
    unused = int((~inside).sum())
    if unused:
        warnings.append(f"{unused} of {log.n_rows} rows lie in no window (gaps or windows with "
                        f"fewer than {MIN_WINDOW_ROWS} rows) and were not used")
    return FitResult(names=names, values=values, nominal=nominal, stderr=stderr, ci95=ci95,
                     correlation=corr, plant=fitted, t=log.t, measured=log.measured,
                     predicted=predicted, windows=windows,
                     window_states=res.x[prob.P:].reshape(prob.W, 8).copy(),
                     noise_std=_channel_rms(prob, prob.errors(res.x)), residual_scale=math.sqrt(s2), n_residuals=m,
                     n_unknowns=n_unknowns, nfev=nfev, success=bool(res.success),
                     message=str(res.message), warnings=warnings, window=float(window),
                     replayed_input="voltage" if prob.voltage_mode else "torque")


#: Largest Jacobian (rows x unknowns) solved exactly, densely (128 MB); a larger fit uses the
#: sparse iterative trust-region solver, which is far slower to converge when parameters correlate.
EXACT_SOLVE_MAX_ENTRIES = 16_000_000


def uses_exact_solver(n_residuals: int, n_unknowns: int) -> bool:
    """Whether a fit of this size is solved with the dense exact trust-region step."""
    return n_residuals * n_unknowns <= EXACT_SOLVE_MAX_ENTRIES


def _least_squares(prob: _Problem, theta0, lb, ub, scale, max_nfev):
    """One solver stage: SciPy's trust-region reflective least squares.

    The trust-region step is solved exactly (SVD of the dense Jacobian, from
    :meth:`_Problem.jacobian`) whenever the Jacobian fits :data:`EXACT_SOLVE_MAX_ENTRIES`. The
    sparse alternative solves each step iteratively (LSMR); with correlated parameters (the
    friction constants of one axle) its inexact steps creep along the valley for thousands of
    replays, where the exact step converges in a dozen.
    """
    from scipy.optimize import least_squares

    common = dict(bounds=(lb, ub), x_scale=scale, method="trf", ftol=1e-10, xtol=1e-10, gtol=1e-10,
                  max_nfev=max_nfev)
    if uses_exact_solver(prob.rows.size, prob.P + 8 * prob.W):
        return least_squares(prob, theta0, jac=lambda th: prob.jacobian(th, ub), tr_solver="exact",
                             **common)
    return least_squares(prob, theta0, jac_sparsity=prob.sparsity(), tr_solver="lsmr",
                         tr_options={"regularize": False}, **common)


def _windows(log: RigLog, plant: Plant, window: float, max_gap: float | None) -> np.ndarray:
    """:func:`make_windows` of the log, a row with an unknown voltage ending a window when the
    replay is driven by the voltages."""
    unknown = np.any(~np.isfinite(log.voltage), axis=1) if uses_voltages(log, plant) else None
    return make_windows(log.t, window, max_gap, unknown)


def _channel_rms(prob: _Problem, err: np.ndarray) -> np.ndarray:
    """RMS of the unweighted errors of each channel (x, y, beta, gamma), floored at 1e-12."""
    out = np.ones(4)
    for c in range(4):
        e = err[prob.chans == c]
        if e.size:
            out[c] = max(math.sqrt(float(np.mean(e * e))), 1e-12)
    return out


def _csr(a):
    from scipy.sparse import csr_matrix

    return csr_matrix(a)


def _parameter_covariance(J, prob: _Problem) -> np.ndarray:
    """(J^T J)^-1 restricted to the P parameters, the window states eliminated block by block
    (Schur complement); all-inf when the reduced information matrix is singular."""
    P = prob.P
    G = J[:, :P].toarray()
    S = G.T @ G
    for w in range(prob.W):
        idx = np.flatnonzero(prob.wins == w)
        Gw = G[idx]
        Lw = J[idx[0]:idx[-1] + 1, P + 8 * w:P + 8 * w + 8].toarray()
        H = Lw.T @ Lw
        C = Gw.T @ Lw
        S -= C @ np.linalg.pinv(H, rcond=1e-12) @ C.T
    d = np.sqrt(np.abs(np.diag(S)))
    if np.any(d == 0) or not np.all(np.isfinite(S)):
        return np.full((P, P), np.inf)
    Sn = S / np.outer(d, d)
    if np.linalg.cond(Sn) > 1e12:
        return np.full((P, P), np.inf)
    return np.linalg.inv(Sn) / np.outer(d, d)


def measured_names() -> tuple[str, ...]:
    """The logged channels the fit compares: x, y, beta, gamma."""
    return MEASURED_COLUMNS


def predict_log(log: RigLog, plant: Plant, *, window: float = DEFAULT_WINDOW,
                max_gap: float | None = None, step: float = DEFAULT_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Replay a log through a fixed plant: only each window's start state is fitted.

    The check of a fit on a log it was not fitted to: with the plant's parameters held, how
    closely does the replay follow the log within each window?

    Parameters
    ----------
    log : RigLog
    plant : Plant
        The plant to replay (e.g. :attr:`FitResult.plant`).
    window, max_gap, step : float
        As for :func:`fit_log` [s].

    Returns
    -------
    predicted : ndarray (N, 4)
        Replayed x, y [m], beta, gamma [rad] (NaN outside the windows).
    rms : ndarray (4,)
        RMS of replayed minus logged, per channel [m, m, rad, rad].
    """
    windows = _windows(log, plant, window, max_gap)
    if len(windows) == 0:
        raise FitInputError("rows", f"no window of {window:g} s holds {MIN_WINDOW_ROWS} rows")
    prob = _Problem(log, [], plant, windows, step)
    prob.set_weights(_noise_from_differences(log.t, log.measured, windows))
    theta0 = _start_states(log.t, log.measured, windows, plant).ravel()
    inf = np.full(theta0.size, np.inf)
    res = _least_squares(prob, theta0, -inf, inf, np.tile(_STATE_SCALE, prob.W), None)
    _, pred = prob.predict(res.x)
    predicted = pred[:, list(MEASURED_STATE_INDEX)] + np.array(plant.sensor_offset)
    inside = np.zeros(log.t.size, dtype=bool)
    for i0, i1 in windows:
        inside[i0:i1 + 1] = True
    predicted[~inside] = np.nan
    return predicted, _channel_rms(prob, prob.errors(res.x))
