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
    desired : (N, 2) un-smoothed desired ball position [m]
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
    setpoint: np.ndarray
    desired: np.ndarray
    sliding: np.ndarray
    status: str = "stable"
    failure_time: float | None = None
    meta: dict = field(default_factory=dict)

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
        integrator samples (the plant state pairs (x, x_dot), (beta, beta_dot), ... of (1.2),
        the smoothed setpoint pairs, and the integrated errors, whose derivative is the
        error); each velocity is the derivative of that cubic, so it stays consistent with its
        position and equals the recorded velocity at the samples. Torques and sliding variables
        (no derivative recorded; the torque may saturate) are interpolated linearly, as are the
        integrated errors of a discrete-time controller (``controller.sample_rate``). At an
        integrator sample instant every value is the recorded one, without interpolation.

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


def _hermite(t, y, ydot, tq):
    """Cubic Hermite interpolant of (y, ydot) on the grid t and its derivative at tq.

    Returns (value, derivative), each of shape (len(tq), y.shape[1]). At a grid instant the
    value is the recorded one exactly (the basis weights are exactly 1 and 0 there).
    """
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, max(t.size - 2, 0))
    if t.size == 1:
        return np.repeat(y[:1], tq.size, axis=0), np.repeat(ydot[:1], tq.size, axis=0)
    h = (t[i + 1] - t[i])[:, None]
    s = ((tq - t[i]) / (t[i + 1] - t[i]))[:, None]
    y0, y1, d0, d1 = y[i], y[i + 1], ydot[i], ydot[i + 1]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    value = h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1
    g00, g10, g01, g11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    deriv = (g00 * y0 + g01 * y1) / h + g10 * d0 + g11 * d1
    exact = s[:, 0] == 0.0
    value[exact], deriv[exact] = y0[exact], d0[exact]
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
