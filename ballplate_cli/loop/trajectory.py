"""The result of one closed-loop simulation, its file format (``.npz`` + JSON metadata), a
labelled table view (:meth:`Trajectory.to_pandas`), CSV/Parquet export and fixed-rate
resampling (:meth:`Trajectory.resample`)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ballplate_cli.atomic import atomic_write
from ballplate_cli.model.state import STATE_NAMES

#: Statuses of a simulated run, indexed by the compiled loop's status code (0 ``stable``; 1, 2, 3
#: the failures of :mod:`ballplate_cli.loop.kernel`).
STATUSES = ("stable", "diverged", "off_plate", "solver_failed")
#: Export formats of :meth:`Trajectory.export`.
EXPORT_FORMATS = ("csv", "parquet")
ARRAY_FIELDS = ("t", "state", "integral", "torque", "torque_cmd", "torque_ff", "torque_fb",
                "setpoint", "desired", "sliding")


class _Deferred:
    """A field of :class:`Trajectory` that may be given as a zero-argument function: it is
    called on the first read and its value kept (a sweep's run reads only what its metrics need,
    so it never evaluates the setpoint at every integrator sample)."""

    def __set_name__(self, owner, name: str) -> None:
        self._slot = "_" + name

    def __get__(self, obj, owner=None):
        if obj is None:  # class access: the field has no default
            raise AttributeError(self._slot[1:])
        value = obj.__dict__[self._slot]
        if callable(value):
            value = obj.__dict__[self._slot] = value()
        return value

    def __set__(self, obj, value) -> None:
        obj.__dict__[self._slot] = value


@dataclass
class Trajectory:
    """Time histories of one run (N samples, one per integration step).

    Attributes
    ----------
    t : (N,) s
    state : (N, 8) plant state in order (1.2) [m, m/s, rad, rad/s, ...]
    integral : (N, 2) integrated position errors [m s] (int e_x, int e_y)
    torque : (N, 2) applied torques [T_beta, T_gamma] after saturation [N m]
    torque_cmd : (N, 2) commanded torques before saturation [N m]
    torque_ff : (N, 2) T_hat: feed-forward torque (feedforward) or nullifying torque (sliding mode) [N m]
    torque_fb : (N, 2) T_tilde: error-feedback torque (feedforward: T = T_hat - T_tilde; integral:
        the whole law; sliding mode: switching torque, T = T_hat + T_tilde) [N m]
    setpoint : (N, 8) smoothed setpoint vector in state order [x_s, x_s_dot, beta_s, ...]
        (may be given as a function returning it, evaluated on first read)
    desired : (N, 2) un-smoothed desired ball position [m] (likewise)
    sliding : (N, 2) sliding variables s1, s2 (zeros for other controllers) [m/s]
    status : str, one of ``STATUSES``
    failure_time : float or None [s]
    meta : dict, the resolved configuration and the options used
    """

    t: np.ndarray
    state: np.ndarray
    integral: np.ndarray
    torque: np.ndarray
    torque_cmd: np.ndarray
    torque_ff: np.ndarray
    torque_fb: np.ndarray
    setpoint: np.ndarray = _Deferred()
    desired: np.ndarray = _Deferred()
    sliding: np.ndarray
    status: str = "stable"
    failure_time: float | None = None
    meta: dict = field(default_factory=dict)

    def __getstate__(self) -> dict:
        """Pickled with every deferred field evaluated."""
        return {k: getattr(self, k[1:]) if k in ("_setpoint", "_desired") else v
                for k, v in self.__dict__.items()}

    @property
    def error_xy(self) -> np.ndarray:
        """(N, 2) position errors e_x = x_s - x, e_y = y_s - y (Table 3.1) [m]."""
        return np.column_stack([self.setpoint[:, 0] - self.state[:, 0], self.setpoint[:, 4] - self.state[:, 4]])

    def to_pandas(self):
        """The time histories as a :class:`pandas.DataFrame`, one row per sample, SI units.

        Columns: ``t`` [s]; the state ``x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot``
        [m, m/s, rad, rad/s]; applied torques ``T_beta, T_gamma`` and commanded
        ``T_beta_cmd, T_gamma_cmd`` [N m]; ``T_hat_beta, T_hat_gamma`` and
        ``T_tilde_beta, T_tilde_gamma`` (see the class docstring) [N m]; the smoothed setpoint
        ``x_s, x_s_dot, beta_s, beta_s_dot, y_s, y_s_dot, gamma_s, gamma_s_dot``; the
        un-smoothed desired curve ``x_d, y_d`` [m]; errors against the smoothed setpoint
        ``e_x, e_y`` (Table 3.1: setpoint minus response) and against the desired curve
        ``e_x_d, e_y_d`` (what the LSED measures) [m]; integrated errors ``int_e_x, int_e_y``
        [m s]; sliding variables ``s1, s2`` [m/s]. ``attrs`` holds status, failure_time and
        meta.
        """
        import pandas as pd

        cols: dict[str, np.ndarray] = {"t": self.t}
        for i, name in enumerate(STATE_NAMES):
            cols[name] = self.state[:, i]
        for prefix, arr in (("T", self.torque), ("T", self.torque_cmd), ("T_hat", self.torque_ff),
                            ("T_tilde", self.torque_fb)):
            suffix = "_cmd" if arr is self.torque_cmd else ""
            cols[f"{prefix}_beta{suffix}"] = arr[:, 0]
            cols[f"{prefix}_gamma{suffix}"] = arr[:, 1]
        for i, name in enumerate(STATE_NAMES):
            head, _, tail = name.partition("_")
            cols[f"{head}_s" + (f"_{tail}" if tail else "")] = self.setpoint[:, i]
        cols["x_d"], cols["y_d"] = self.desired[:, 0], self.desired[:, 1]
        e = self.error_xy
        cols["e_x"], cols["e_y"] = e[:, 0], e[:, 1]
        cols["e_x_d"] = self.desired[:, 0] - self.state[:, 0]
        cols["e_y_d"] = self.desired[:, 1] - self.state[:, 4]
        cols["int_e_x"], cols["int_e_y"] = self.integral[:, 0], self.integral[:, 1]
        cols["s1"], cols["s2"] = self.sliding[:, 0], self.sliding[:, 1]
        df = pd.DataFrame(cols)
        df.attrs.update(status=self.status, failure_time=self.failure_time, meta=self.meta)
        return df

    def export(self, path: str | os.PathLike, fmt: str | None = None) -> Path:
        """Write :meth:`to_pandas` as CSV or Parquet (``fmt`` or from the suffix); the path."""
        path = Path(path)
        fmt = fmt or path.suffix.lstrip(".").lower()
        if fmt not in EXPORT_FORMATS:
            raise ValueError(f"unknown export format {fmt!r}; allowed: {', '.join(EXPORT_FORMATS)}")
        df = self.to_pandas()
        df.attrs = {}
        if fmt == "csv":
            atomic_write(path, lambda fh: df.to_csv(fh, index=False),
                         binary=False)
        else:
            atomic_write(path, lambda fh: df.to_parquet(fh, index=False))
        return path

    def resample(self, rate: float, desired=None) -> "Trajectory":
        """The trajectory at the fixed instants t_k = k / ``rate`` within [t_0, t_end].

        Dense output: every position-like signal with a recorded derivative is interpolated by
        the cubic Hermite polynomial of its values and derivatives at the two neighbouring
        integrator samples (the spline of :func:`hermite_resample`: the plant state pairs (x,
        x_dot), (beta, beta_dot), ... of (1.2), the smoothed setpoint pairs, and the integrated
        errors, whose derivative is the error); each velocity is the derivative of that cubic,
        so it stays consistent with its position and equals the recorded velocity at the
        samples. Torques and sliding variables (no derivative recorded; the torque may
        saturate) are interpolated linearly, as are the integrated errors of a discrete-time
        controller (``controller.sample_rate``). At an integrator sample instant every value is
        the recorded one, without interpolation.

        Parameters
        ----------
        rate : float
            Output rate [Hz], > 0.
        desired : callable or None
            ``desired(t) -> (len(t), 2)``, e.g. ``Setpoint.desired_xy``, to evaluate the desired
            curve exactly; ``None`` interpolates the recorded one linearly.
        """
        if not rate > 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate!r}")
        k0 = int(np.ceil(self.t[0] * rate - 1e-9))
        k1 = int(np.floor(self.t[-1] * rate + 1e-9))
        tq = np.arange(k0, k1 + 1, dtype=float) / rate
        tq = np.clip(tq, self.t[0], self.t[-1])
        return self.at(tq, desired)

    def at(self, tq, desired=None) -> "Trajectory":
        """The trajectory at instants ``tq`` [s] within the recorded span (see :meth:`resample`)."""
        tq = np.asarray(tq, dtype=float)
        if tq.size and (tq.min() < self.t[0] or tq.max() > self.t[-1]):
            raise ValueError(f"instants must lie in [{self.t[0]}, {self.t[-1]}] s")
        state = _hermite_pairs(self.t, self.state, tq)
        setpoint = _hermite_pairs(self.t, self.setpoint, tq)
        if self.meta.get("sample_rate"):  # discrete-time controller: Euler accumulators
            integral = np.column_stack([np.interp(tq, self.t, self.integral[:, j]) for j in range(2)])
        else:
            integral, _ = _hermite(self.t, self.integral, self.error_xy, tq)

        def lin(a):
            return np.column_stack([np.interp(tq, self.t, a[:, j]) for j in range(a.shape[1])])

        des = lin(self.desired) if desired is None else np.asarray(desired(tq), dtype=float)
        meta = dict(self.meta, resampled=True)
        return Trajectory(t=tq, state=state, integral=integral, torque=lin(self.torque),
                          torque_cmd=lin(self.torque_cmd), torque_ff=lin(self.torque_ff),
                          torque_fb=lin(self.torque_fb), setpoint=setpoint, desired=des,
                          sliding=lin(self.sliding), status=self.status,
                          failure_time=self.failure_time, meta=meta)

    def save(self, path: str | os.PathLike) -> Path:
        """Write to ``path`` (``.npz``) atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"status": self.status, "failure_time": self.failure_time, "meta": self.meta}
        arrays = {k: getattr(self, k) for k in ARRAY_FIELDS}
        atomic_write(path, lambda fh: np.savez_compressed(
            fh, meta_json=np.array(json.dumps(meta, default=_json_default)), **arrays))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Trajectory":
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta_json"]))
            arrays = {k: z[k] for k in ARRAY_FIELDS}
        return cls(**arrays, status=meta["status"], failure_time=meta["failure_time"], meta=meta["meta"])


def hermite_resample(t, y, ydot, t_new, tol: float = 1e-9) -> np.ndarray:
    """Cubic Hermite interpolation of samples with known derivatives.

    On each interval ``[t_i, t_{i+1}]`` the interpolant is the unique cubic matching ``y`` and
    ``ydot`` at both ends, so it is exact for cubic polynomials and C1 overall. This is the
    natural dense output for ODE solver samples, where ``ydot`` is the state derivative.
    Evaluated as :class:`scipy.interpolate.CubicHermiteSpline` does; the run metrics resample the
    response with it and :meth:`Trajectory.resample` is built on it.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample instants [s], ``N >= 1``.
    y : array_like, shape (N,) or (N, d)
        Sample values (any unit ``U``).
    ydot : array_like, same shape as ``y``
        Time derivatives of ``y`` at ``t`` [U/s].
    t_new : array_like
        Evaluation instants [s], any shape, within ``[t[0], t[-1]]``.
    tol : float, optional
        Instants outside the range by at most ``tol`` are clamped to the end point instead of
        rejected, to absorb solver rounding of the final time [s].

    Returns
    -------
    numpy.ndarray, shape ``t_new.shape + y.shape[1:]``
        Interpolated values [U].

    Raises
    ------
    ValueError
        If shapes disagree, ``t`` is not strictly increasing, or any ``t_new`` is non-finite or
        outside ``[t[0] - tol, t[-1] + tol]``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    ydot = np.asarray(ydot, dtype=float)
    t_new = np.asarray(t_new, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t must be a non-empty 1-D array, got shape {t.shape}")
    if y.ndim not in (1, 2) or y.shape[0] != t.size:
        raise ValueError(f"y must have shape (N,) or (N, d) with N={t.size}, got {y.shape}")
    if ydot.shape != y.shape:
        raise ValueError(f"ydot must have the shape of y {y.shape}, got {ydot.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    if not np.all(np.isfinite(t_new)):
        raise ValueError("t_new must be finite")
    if t_new.size and (t_new.min() < t[0] - tol or t_new.max() > t[-1] + tol):
        raise ValueError(
            f"t_new spans [{t_new.min()!r}, {t_new.max()!r}], outside the sampled range "
            f"[{t[0]!r}, {t[-1]!r}]; extrapolation is not supported"
        )
    tq = np.clip(t_new.reshape(-1), t[0], t[-1])
    value, _ = _spline(t, y.reshape(t.size, -1), ydot.reshape(t.size, -1), tq, derivative=False)
    return value.reshape(t_new.shape + y.shape[1:])


def _spline(t, y, ydot, tq, derivative: bool):
    """The cubic Hermite spline of (y, ydot) (N, k) on the strictly increasing t at tq: its value
    and, with ``derivative``, its derivative (else None).

    The arithmetic is that of :class:`scipy.interpolate.CubicHermiteSpline` (the same piecewise
    coefficients, summed by increasing power of the local coordinate), so its values equal that
    class's to the last bit (``tests/test_metrics.py`` checks it); written in numpy because
    importing scipy.interpolate costs a command ~0.5 s.
    """
    if t.size == 1:
        return np.repeat(y, tq.size, axis=0), np.repeat(ydot, tq.size, axis=0) if derivative else None
    # the interval [t_i, t_i+1) holding each instant; the last instant belongs to the last one.
    # Only those intervals' coefficients are computed (the same operations on the same numbers).
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    t0, y0, y1, d0, d1 = t[i], y[i], y[i + 1], ydot[i], ydot[i + 1]
    dt = (t[i + 1] - t0)[:, None]
    slope = (y1 - y0) / dt
    curv = (d0 + d1 - 2 * slope) / dt
    c3, c2 = curv / dt, (slope - d0) / dt - curv  # coefficients of s**3 and s**2
    s = (tq - t0)[:, None]
    s2 = s * s
    value = y0 + d0 * s + c2 * s2 + c3 * (s2 * s)
    if not derivative:
        return value, None
    return value, d0 + c2 * s * 2 + c3 * s2 * 3


def _hermite(t, y, ydot, tq):
    """The dense output of :meth:`Trajectory.at`: the cubic Hermite interpolant of (y, ydot)
    (N, k) on the record's instants t, and its derivative, at tq (the spline of
    :func:`hermite_resample`).

    At a recorded instant both are the recorded values exactly. A record may repeat its last
    instant (a run that stops there); the last record of an instant counts. The record of a run
    that diverged ends in non-finite values: between a non-finite sample and its neighbour the
    result is NaN, and every other interval is unaffected (each cubic depends only on its two
    ends).
    """
    last = np.append(t[1:] > t[:-1], True)  # the last record of each instant
    t, y, ydot = t[last], y[last], ydot[last]
    bad = ~(np.isfinite(y) & np.isfinite(ydot))
    if bad.any():
        value, deriv = _spline(t, np.where(bad, 0.0, y), np.where(bad, 0.0, ydot), tq, derivative=True)
        i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, max(t.size - 2, 0))
        near = bad[i] | bad[np.minimum(i + 1, t.size - 1)]
        value[near], deriv[near] = np.nan, np.nan
    else:
        value, deriv = _spline(t, y, ydot, tq, derivative=True)
    k = np.minimum(np.searchsorted(t, tq), t.size - 1)
    hit = t[k] == tq
    value[hit], deriv[hit] = y[k[hit]], ydot[k[hit]]
    return value, deriv


def _hermite_pairs(t, arr, tq):
    """Hermite-resample an (N, 8) array whose columns are (position, velocity) pairs."""
    out = np.empty((tq.size, arr.shape[1]))
    pos, vel = arr[:, 0::2], arr[:, 1::2]
    value, deriv = _hermite(t, pos, vel, tq)
    out[:, 0::2], out[:, 1::2] = value, deriv
    return out


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o)}")
