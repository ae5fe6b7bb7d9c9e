"""The physical limit of exact tracking: the torque and plate angle a periodic setpoint needs.

For a rose setpoint x_d(t), y_d(t) of period T_r the ball follows the curve exactly only if the
plate angles and u-joint torques take one particular periodic course (the dynamically
consistent trajectory). Two models give it:

* **linear** (thesis (3.47)-(3.50)): the setpoint is an exponential sum, so the consistent angle
  is the particular solution of (3.49), its transfer function evaluated at each complex
  frequency, and the torque follows from (3.47) (ERRATA item 2's sign). This is exactly how
  :mod:`ballplate_cli.setpoints.setpoint` builds the ``ang`` and ``torque_ff`` components.
* **nonlinear** (coupled model (1.1), exact inverse dynamics): with x(t), y(t) and their
  derivatives prescribed, the ball's two equations of motion (rows x and y of
  M(q) q_dd = F(q, q_dot, u), which do not contain the torques) are two second-order ODEs for
  beta(t), gamma(t). Their periodic solution is found by Fourier (spectral) collocation over one
  period and Newton's method, started from the linear solution (the linearized ODE (3.49) has
  real roots +-8.69 1/s, so the periodic solution is unique and the Newton system is regular).
  The plate's two equations then give the torques T_beta, T_gamma explicitly.

The *limit period* is the T_r below which the peak torque exceeds ``torque_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import brentq

from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import AXLE_CODES, _mf_beta, _mf_gamma, axis_matrices
from ballplate_cli.setpoints.setpoint import AxisFilters, rose_curve

#: Default number of collocation points per period of the nonlinear inverse.
DEFAULT_POINTS = 256


@dataclass(frozen=True)
class ExactTracking:
    """One period of the exactly tracking trajectory.

    Attributes
    ----------
    t : ndarray (N,)
        Time grid over one period [s], ``t[i] = i T_r / N``.
    state : ndarray (N, 8)
        [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot] [m, m/s, rad, rad/s, ...].
    torque : ndarray (N, 2)
        [T_beta, T_gamma] [N m].
    model : str
        ``"linear"`` or ``"coupled"``.
    residual : float
        Largest residual of the ball's equations after Newton [m/s^2] (0 for the linear model).
    """

    t: np.ndarray
    state: np.ndarray
    torque: np.ndarray
    model: str
    residual: float = 0.0

    @property
    def peak_torque(self) -> float:
        """max |T| over both axes and the period [N m]."""
        return float(np.max(np.abs(self.torque)))

    @property
    def peak_angle(self) -> float:
        """max |beta|, |gamma| over the period [rad]."""
        return float(np.max(np.abs(self.state[:, [2, 6]])))


def _curve_signals(n: int, d: int, r: float, period: float, t: np.ndarray):
    x, y = rose_curve(n, d, r, period)
    return x, y, np.stack([[s(t) for s in (c, c.derivative(1), c.derivative(2))] for c in (x, y)])


def linear_exact(n: int, d: int, r: float, period: float, params: PlantParameters | None = None,
                 axle_order: str = "beta_outer", n_points: int = DEFAULT_POINTS) -> ExactTracking:
    """Consistent trajectory of the linear model, (3.47)-(3.50), sampled on one period.

    Parameters
    ----------
    n, d, r, period
        Rose curve (ERRATA item 1): n, d, radius [m], T_r [s].
    params : PlantParameters, optional
        Plant parameters (Table 1.1 defaults).
    axle_order : str
        Geometry of the linearization (the linear model is the same for both orders).
    n_points : int
        Samples per period.
    """
    params = params or PlantParameters()
    A1, B1, A2, B2 = axis_matrices(params, axle_order)
    t = np.arange(n_points) * (period / n_points)
    x, y = rose_curve(n, d, r, period)
    state = np.zeros((n_points, 8))
    torque = np.zeros((n_points, 2))
    for i, (pos, A, B) in enumerate(((x, A1, B1), (y, A2, B2))):
        f = AxisFilters.from_axis(A, B)
        ang = f.angle(pos)
        state[:, 4 * i:4 * i + 4] = np.column_stack([pos(t), pos.derivative(1)(t), ang(t),
                                                     ang.derivative(1)(t)])
        torque[:, i] = f.torque(pos, ang)(t)
    return ExactTracking(t, state, torque, "linear")


@njit(cache=True)
def _mass_forcing_batch(S, U, p, axle, Ms, Fs):
    """M(q), F(q, q_dot, u) of (1.1) at every row of S (N, 8) and U (N, 2)."""
    for i in range(S.shape[0]):
        if axle == 0:
            _mf_beta(S[i], U[i], p, Ms[i], Fs[i])
        else:
            _mf_gamma(S[i], U[i], p, Ms[i], Fs[i])


def _spectral_derivatives(N: int, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Fourier differentiation matrices D1, D2 on N equispaced points of one period."""
    k = np.fft.fftfreq(N, d=1.0 / N)
    w = 2 * np.pi / period
    ik = 1j * k * w
    ik1 = ik.copy()
    if N % 2 == 0:
        ik1[N // 2] = 0.0  # the Nyquist mode has no well-defined first derivative
    eye = np.eye(N)
    F = np.fft.fft(eye, axis=0)
    D1 = np.real(np.fft.ifft(ik1[:, None] * F, axis=0))
    D2 = np.real(np.fft.ifft((ik**2)[:, None] * F, axis=0))
    return D1, D2


class _CoupledInverse:
    """Residual of the ball's equations and torques of the plate's, vectorized over a grid."""

    def __init__(self, params: PlantParameters, axle_order: str, pos: np.ndarray):
        self.p = params.vector()
        self.axle = AXLE_CODES[axle_order]
        self.pos = pos  # (2, 3, N): x/y, derivative order 0..2

    def _eval(self, ang: np.ndarray, torque: np.ndarray | None = None):
        """ang: (2, 3, N) beta/gamma and their derivatives -> M (N,4,4), F (N,4), q_dd (N,4)."""
        N = ang.shape[2]
        S = np.empty((N, 8))
        S[:, 0], S[:, 1] = self.pos[0, 0], self.pos[0, 1]
        S[:, 2], S[:, 3] = ang[0, 0], ang[0, 1]
        S[:, 4], S[:, 5] = self.pos[1, 0], self.pos[1, 1]
        S[:, 6], S[:, 7] = ang[1, 0], ang[1, 1]
        U = np.zeros((N, 2)) if torque is None else torque
        Ms = np.empty((N, 4, 4))
        Fs = np.empty((N, 4))
        _mass_forcing_batch(S, U, self.p, self.axle, Ms, Fs)
        qdd = np.column_stack([self.pos[0, 2], ang[0, 2], self.pos[1, 2], ang[1, 2]])
        return S, Ms, Fs, qdd

    def residual(self, ang: np.ndarray) -> np.ndarray:
        """Ball rows (x, y) of M q_dd - F [m/s^2 scale], shape (2, N)."""
        _, Ms, Fs, qdd = self._eval(ang)
        r = np.einsum("nij,nj->ni", Ms, qdd) - Fs
        return np.stack([r[:, 0], r[:, 2]])

    def torques(self, ang: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State (N, 8) and torques (N, 2) from the plate rows (the torques enter F additively)."""
        S, Ms, Fs, qdd = self._eval(ang)
        r = np.einsum("nij,nj->ni", Ms, qdd) - Fs  # F was evaluated with u = 0
        return S, np.column_stack([r[:, 1], r[:, 3]])


def coupled_exact(n: int, d: int, r: float, period: float, params: PlantParameters | None = None,
                  axle_order: str = "beta_outer", n_points: int = DEFAULT_POINTS,
                  tol: float = 1e-10, max_iter: int = 30) -> ExactTracking:
    """Exact inverse dynamics of the coupled model (1.1) over one period (see module docstring).

    Raises
    ------
    RuntimeError
        If Newton's method does not converge (the curve is too fast for a periodic solution
        near the linear one).
    """
    params = params or PlantParameters()
    lin = linear_exact(n, d, r, period, params, axle_order, n_points)
    t = lin.t
    _, _, pos = _curve_signals(n, d, r, period, t)
    inv = _CoupledInverse(params, axle_order, pos)
    D1, D2 = _spectral_derivatives(n_points, period)
    ops = (np.eye(n_points), D1, D2)
    a = np.stack([lin.state[:, 2], lin.state[:, 6]])  # (2, N) initial guess

    def expand(a):
        return np.stack([[op @ a[i] for op in ops] for i in range(2)])

    h = 1e-7
    res = inv.residual(expand(a))
    for _ in range(max_iter):
        # pointwise partials of both residuals w.r.t. (angle_j, derivative order m)
        J = np.zeros((2 * n_points, 2 * n_points))
        base = expand(a)
        for j in range(2):
            for m in range(3):
                pert = base.copy()
                pert[j, m] += h
                dr = (inv.residual(pert) - res) / h  # (2, N)
                for i in range(2):
                    J[i * n_points:(i + 1) * n_points, j * n_points:(j + 1) * n_points] += \
                        dr[i][:, None] * ops[m]
        step = np.linalg.solve(J, -res.ravel()).reshape(2, n_points)
        a = a + step
        res = inv.residual(expand(a))
        if np.max(np.abs(step)) < tol:
            break
    else:
        raise RuntimeError(f"coupled inverse dynamics did not converge for T_r = {period:g} s")
    S, torque = inv.torques(expand(a))
    return ExactTracking(t, S, torque, "coupled", float(np.max(np.abs(res))))


# ------------------------------------------------------------------------------------------
# Peaks over a range of periods and the limit period
# ------------------------------------------------------------------------------------------

def peaks(n: int, d: int, r: float, period: float, params: PlantParameters | None = None,
          axle_order: str = "beta_outer", n_points: int = DEFAULT_POINTS) -> dict:
    """Peak torque [N m] and plate angle [rad] of exact tracking, linear and nonlinear model.

    The nonlinear entries are NaN when no periodic solution was found.
    """
    lin = linear_exact(n, d, r, period, params, axle_order, n_points)
    try:
        nl = coupled_exact(n, d, r, period, params, axle_order, n_points)
        pt_nl, pa_nl = nl.peak_torque, nl.peak_angle
    except (RuntimeError, np.linalg.LinAlgError):
        pt_nl = pa_nl = math.nan
    return {"period": float(period), "peak_torque_linear": lin.peak_torque,
            "peak_torque_nonlinear": pt_nl, "peak_angle_linear": lin.peak_angle,
            "peak_angle_nonlinear": pa_nl}


def limit_period(fun, periods: np.ndarray, values: np.ndarray, torque_max: float,
                 xtol: float = 1e-4) -> float:
    """Largest T_r in the range where ``fun(T) = torque_max`` (peak crossing), by bisection.

    ``values`` are ``fun`` on the sorted grid ``periods``; the result is refined by Brent's
    method in the last grid interval where the peak crosses ``torque_max``. Returns the lower
    end of the range if the peak is below the limit everywhere, NaN if it is above everywhere.
    """
    over = np.asarray(values) > torque_max
    if not over.any():
        return float(periods[0])
    if over.all():
        return math.nan
    idx = np.flatnonzero(over[:-1] & ~over[1:])
    if idx.size == 0:  # NaN values (no nonlinear solution) at the fast end
        return float(periods[np.flatnonzero(over)[-1]])
    k = int(idx[-1])
    try:
        return float(brentq(lambda T: fun(T) - torque_max, periods[k], periods[k + 1], xtol=xtol))
    except (ValueError, RuntimeError):
        return float(periods[k + 1])


#: Name of each model in the ``limits`` result keys and text.
MODEL_NAMES = {"linear": "linear", "nonlinear": "coupled"}


def limit_reason(periods, values, torque_max: float, model: str = "linear") -> str | None:
    """Why :func:`limit_period` found no crossing of ``torque_max`` in the range, in one sentence.

    Parameters
    ----------
    periods : array_like
        Sorted T_r grid [s].
    values : array_like
        Peak torque of exact tracking at each period [N m] (NaN: no periodic solution).
    torque_max : float
        Torque limit [N m].
    model : str
        ``"linear"`` or ``"coupled"`` (for the sentence).

    Returns
    -------
    str or None
        ``None`` when the peak torque crosses ``torque_max`` inside the range (the limit
        period is that crossing). Otherwise the sentence says that the torque needed stays above
        the limit at every period (the limit period is ``NaN``), with the least torque needed
        and where, or below it at every period (the limit period is the range's lower end), or
        that there is no periodic solution.
    """
    p = np.asarray(periods, dtype=float)
    v = np.asarray(values, dtype=float)
    solved = ~np.isnan(v)
    span = f"T_r = {p[0]:g} to {p[-1]:g} s"
    if not solved.any():
        return f"the {model} model has no periodic exact-tracking solution at any period of {span}"
    over = v[solved] > torque_max
    missing = "" if solved.all() else (f"; no periodic solution at {int((~solved).sum())} "
                                       "of the periods")
    if over.all():
        k = int(np.nanargmin(v))
        return (f"the torque that exact tracking needs ({model} model) is above torque_max = "
                f"{torque_max:g} N m at every period of {span} (least needed: {v[k]:.4g} N m, at "
                f"T_r = {p[k]:g} s){missing}; the limit period lies above {p[-1]:g} s")
    if not over.any() and solved[0]:
        k = int(np.nanargmax(v))
        return (f"the torque that exact tracking needs ({model} model) is below torque_max = "
                f"{torque_max:g} N m at every period of {span} (most needed: {v[k]:.4g} N m, at "
                f"T_r = {p[k]:g} s){missing}; the limit period lies at or below {p[0]:g} s")
    return None


def limits_table(n: int, d: int, r: float, periods, params: PlantParameters | None = None,
                 axle_order: str = "beta_outer", n_points: int = DEFAULT_POINTS) -> dict:
    """The ``ballplate limits`` result.

    Returns
    -------
    dict
        ``rows`` (:func:`peaks` per period), ``limit_period_linear`` and
        ``limit_period_nonlinear`` [s] (see :func:`limit_period`), ``torque_max`` (the limit
        compared against [N m]), ``min_peak_torque_linear`` and ``min_peak_torque_nonlinear``
        (the least peak torque needed over the range [N m], NaN without a solution) and
        ``limit_reason_linear`` / ``limit_reason_nonlinear`` (:func:`limit_reason`: ``None``
        when the limit period is a crossing inside the range).
    """
    params = params or PlantParameters()
    periods = np.array(sorted(float(p) for p in periods))
    rows = [peaks(n, d, r, T, params, axle_order, n_points) for T in periods]
    tm = params.torque_max

    def lin_fun(T):
        return linear_exact(n, d, r, T, params, axle_order, n_points).peak_torque

    def nl_fun(T):
        return coupled_exact(n, d, r, T, params, axle_order, n_points).peak_torque

    lim_lin = limit_period(lin_fun, periods, [row["peak_torque_linear"] for row in rows], tm)
    nl_vals = np.array([row["peak_torque_nonlinear"] for row in rows])
    lim_nl = limit_period(nl_fun, periods, np.where(np.isnan(nl_vals), np.inf, nl_vals), tm)
    out = {"rows": rows, "limit_period_linear": lim_lin, "limit_period_nonlinear": lim_nl,
           "torque_max": tm}
    for key, model in MODEL_NAMES.items():
        vals = np.array([row[f"peak_torque_{key}"] for row in rows])
        out[f"min_peak_torque_{key}"] = (float(np.nanmin(vals)) if not np.isnan(vals).all()
                                         else math.nan)
        out[f"limit_reason_{key}"] = limit_reason(periods, vals, tm, model)
    return out


def limits_figure(result: dict, title: str = ""):
    """Peak torque and plate angle vs T_r, linear and nonlinear, with the limit marked."""
    import matplotlib.pyplot as plt

    rows = result["rows"]
    T = [row["period"] for row in rows]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(T, [row["peak_torque_linear"] for row in rows], "o-", label="linear (3.47)-(3.50)")
    a1.plot(T, [row["peak_torque_nonlinear"] for row in rows], "s--", label="coupled, exact inverse")
    a1.axhline(result["torque_max"], color="k", lw=0.8, label="torque_max")
    for key, style in (("limit_period_linear", ":"), ("limit_period_nonlinear", "-.")):
        v = result[key]
        if v is not None and math.isfinite(v):
            a1.axvline(v, color="gray", ls=style, lw=0.8)
    a1.set_xlabel("T_r [s]")
    a1.set_ylabel("peak |T| of exact tracking [N m]")
    a1.set_yscale("log")
    a1.legend()
    a2.plot(T, np.degrees([row["peak_angle_linear"] for row in rows]), "o-", label="linear")
    a2.plot(T, np.degrees([row["peak_angle_nonlinear"] for row in rows]), "s--", label="coupled")
    a2.set_xlabel("T_r [s]")
    a2.set_ylabel("peak plate angle [deg]")
    a2.legend()
    fig.suptitle(title)
    fig.tight_layout()
    return fig
