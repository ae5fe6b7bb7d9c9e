"""Tracking and actuation metrics for ball-and-plate runs (thesis Sections 1.5 and 2.4).

Pure functions over numpy arrays; nothing here knows about the simulator. Positions are in
metres, time in seconds, torques in newton metres.

Trajectories are ``(n, d)`` arrays: ``n`` time samples of a ``d``-dimensional point (``d = 2``
for the ball position ``(x, y)`` on the plate). A 1-D array of length ``n`` is accepted where a
trajectory is expected and treated as ``d = 1``.

The effort metrics (:func:`torque_rms`, :func:`torque_tv_per_s` and, given the sample instants,
:func:`saturated_fraction`) are *time* averages over non-uniform samples: a recorded torque is
read either as linear between samples (a continuous-time controller, ``hold=False``) or as held
from its sample to the next one (a sampled controller's zero-order hold, ``hold=True``).

The comparison metrics are *lock-step*: sample ``i`` of one trajectory is compared with sample
``i`` of the other, so both must be sampled at the same instants. :func:`steady_state_times`
builds such a common time grid and :func:`hermite_resample` evaluates a variable-step solver
output on it (the dense output of :mod:`ballplate_cli.loop.trajectory`, re-exported here).
"""

from __future__ import annotations

import math

import numpy as np

from ballplate_cli.loop.trajectory import hermite_resample

__all__ = [
    "lsed",
    "lsed_normalized",
    "max_error",
    "tracking",
    "peak_torque",
    "saturated_fraction",
    "torque_rms",
    "torque_tv_per_s",
    "steady_state_times",
    "hermite_resample",
]


def _as_trajectory(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a (n, d) array, got shape {np.shape(x)}")
    return arr


def _pointwise_errors(a, b) -> np.ndarray:
    """Euclidean distance between corresponding samples, shape ``(n,)`` [m]."""
    a = _as_trajectory(a, "a")
    b = _as_trajectory(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same shape, got {a.shape} and {b.shape}")
    return np.sqrt(np.sum((a - b) ** 2, axis=1))


def _errors_of_samples(a, b, empty: str) -> np.ndarray:
    """:func:`_pointwise_errors` of ``n >= 1`` samples (``empty``: the error's message for none)."""
    e = _pointwise_errors(a, b)
    if e.size == 0:
        raise ValueError(empty)
    return e


def lsed(a, b) -> float:
    """Lock-Step Euclidean Distance between two trajectories (thesis eq. 1.25).

    .. math:: \\mathrm{LSED}(a, b) = \\sqrt{\\sum_{i=1}^{n} \\lVert a_i - b_i \\rVert^2}

    Parameters
    ----------
    a, b : array_like, shape (n, d)
        Trajectories sampled at the same ``n`` instants [m].

    Returns
    -------
    float
        The distance [m]. Grows with the number of samples; use :func:`lsed_normalized` to
        compare runs of different length. ``0.0`` for ``n = 0``. NaN samples propagate.

    Raises
    ------
    ValueError
        If the shapes differ or are not 1-D/2-D.
    """
    e = _pointwise_errors(a, b)
    return float(np.sqrt(np.sum(e**2)))


def lsed_normalized(a, b) -> float:
    """Normalized Lock-Step Euclidean Distance (thesis eq. 2.4): mean pointwise error.

    .. math:: \\overline{\\mathrm{LSED}}(a, b) = \\frac{1}{n} \\sum_{i=1}^{n} \\lVert a_i - b_i \\rVert

    On a uniform time grid this approximates the time average of the tracking error
    :math:`\\frac{1}{T}\\int \\lVert e(t) \\rVert \\, dt`.

    Parameters
    ----------
    a, b : array_like, shape (n, d)
        Trajectories sampled at the same ``n >= 1`` instants [m].

    Returns
    -------
    float
        Mean Euclidean error [m]. NaN samples propagate.

    Raises
    ------
    ValueError
        If the shapes differ or ``n = 0``.
    """
    e = _errors_of_samples(a, b, "lsed_normalized of empty trajectories is undefined")
    return float(np.mean(e))


def tracking(a, b) -> dict:
    """The three tracking measures at once, the pointwise errors computed once:
    ``lsed_normalized`` (:func:`lsed_normalized`), ``lsed`` (:func:`lsed`) and ``max_error``
    (:func:`max_error`) [m]; the same values as those functions give one by one.

    Raises
    ------
    ValueError
        If the shapes differ or ``n = 0``.
    """
    e = _errors_of_samples(a, b, "the tracking measures of empty trajectories are undefined")
    return {"lsed_normalized": float(np.mean(e)), "lsed": float(np.sqrt(np.sum(e**2))),
            "max_error": float(np.max(e))}


def max_error(a, b) -> float:
    """Largest pointwise Euclidean error, :math:`\\max_i \\lVert a_i - b_i \\rVert`.

    Parameters
    ----------
    a, b : array_like, shape (n, d)
        Trajectories sampled at the same ``n >= 1`` instants [m].

    Returns
    -------
    float
        Maximum error [m]. NaN if any sample is NaN.

    Raises
    ------
    ValueError
        If the shapes differ or ``n = 0``.
    """
    e = _errors_of_samples(a, b, "max_error of empty trajectories is undefined")
    return float(np.max(e))


def _as_torque(torque) -> np.ndarray:
    arr = np.asarray(torque, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"torque must be a (n, n_axes) array, got shape {np.shape(torque)}")
    if arr.shape[0] == 0:
        raise ValueError("torque history is empty")
    return arr


def peak_torque(torque) -> float:
    """Largest absolute actuator torque over all samples and axes.

    Parameters
    ----------
    torque : array_like, shape (n, n_axes)
        U-joint torque history, usually ``n_axes = 2`` (about the plate x and y axes) [N m].

    Returns
    -------
    float
        :math:`\\max_{i,j} |T_{ij}|` [N m].

    Raises
    ------
    ValueError
        If the history is empty.
    """
    return float(np.max(np.abs(_as_torque(torque))))


def _sample_instants(t, n: int) -> np.ndarray:
    return _instants_and_steps(t, n)[0]


def _instants_and_steps(t, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The checked sample instants ``t`` (shape ``(n,)``, finite, non-decreasing) and their
    differences ``np.diff(t)`` [s]."""
    t = np.asarray(t, dtype=float)
    if t.shape != (n,):
        raise ValueError(f"t must have shape ({n},) to match the torque history, got {t.shape}")
    dt = np.diff(t)
    if not np.all(np.isfinite(t)) or np.any(dt < 0):
        raise ValueError("t must be finite and non-decreasing")
    return t, dt


def _time_weights(t: np.ndarray, hold: bool, dt: np.ndarray | None = None) -> np.ndarray:
    """Weight [s] of each sample in a time integral over ``[t_0, t_end]``: the interval it holds
    for (``hold``: left rectangles, the last sample weighs nothing) or the trapezoid rule
    (``dt``: ``np.diff(t)``, when already at hand)."""
    if dt is None:
        dt = np.diff(t)
    w = np.zeros(t.size)
    if hold:
        w[:-1] = dt
    else:
        w[:-1] += 0.5 * dt
        w[1:] += 0.5 * dt
    return w


#: Relative tolerance below the torque limit that still counts as saturated (absorbs the
#: rounding of a clipped value) [-].
SATURATION_RTOL = 1e-9


def saturated_fraction(torque, torque_max, rtol: float = SATURATION_RTOL, t=None, hold: bool = False) -> float:
    """Fraction of the run during which at least one axis is at its torque limit.

    A sample counts as saturated when :math:`|T_j| \\ge T_{max,j} (1 - rtol)` for any axis ``j``;
    ``rtol`` absorbs the rounding of a clipped value.

    With the sample instants ``t`` the fraction is *time-weighted*: a held torque (``hold``, a
    sampled controller) counts for the interval from its sample to the next, otherwise the
    saturated indicator is integrated by the trapezoid rule (an interval whose ends disagree
    counts half). Without ``t`` it is the fraction of samples, which equals the fraction of
    time only on a uniform grid (the adaptive integrator's steps are not uniform: it takes short
    steps where the torque saturates).

    Parameters
    ----------
    torque : array_like, shape (n, n_axes)
        Torque history [N m]. Each row is one time sample.
    torque_max : float or array_like broadcastable to (n, n_axes)
        Saturation limit [N m] (1.33 in the thesis): a number > 0, or per sample and axis the
        torque the actuator could deliver at most (>= 0; ``inf`` where it cannot saturate).
    rtol : float, optional
        Relative tolerance below the limit that still counts as saturated [-].
    t : array_like, shape (n,), optional
        Sample instants [s], non-decreasing.
    hold : bool, optional
        Read each sample as held until the next one (zero-order hold) instead of linear.

    Returns
    -------
    float
        Saturated fraction in ``[0, 1]`` [-].

    Raises
    ------
    ValueError
        If the history is empty, ``torque_max`` is not > 0 (a number) or >= 0 (an array),
        ``rtol`` is outside ``[0, 1)`` or ``t`` does not match the history.
    """
    arr = _as_torque(torque)
    if np.ndim(torque_max) == 0:
        if not torque_max > 0:
            raise ValueError(f"torque_max must be > 0, got {torque_max!r}")
    else:
        tmax = np.asarray(torque_max, dtype=float)
        if tmax.ndim == 1 and arr.shape[1] > 1 and tmax.shape[0] == arr.shape[0]:
            tmax = tmax[:, None]  # one limit per sample, the same on every axis
        if np.isnan(tmax).any() or (tmax < 0).any():
            raise ValueError("torque_max must be >= 0 (and not NaN) everywhere")
        torque_max = np.broadcast_to(tmax, arr.shape)
    if not 0 <= rtol < 1:
        raise ValueError(f"rtol must be in [0, 1), got {rtol!r}")
    at_limit = np.any(np.abs(arr) >= torque_max * (1.0 - rtol), axis=1).astype(float)
    if t is None:
        return float(np.mean(at_limit))
    return _saturated_share(at_limit, _sample_instants(t, arr.shape[0]), hold)


def _saturated_share(at_limit: np.ndarray, t: np.ndarray, hold: bool,
                     dt: np.ndarray | None = None) -> float:
    """:func:`saturated_fraction` of the 0/1 indicator ``at_limit`` over the checked ``t``
    (``dt``: ``np.diff(t)``, when already at hand)."""
    span = t[-1] - t[0]
    if not span > 0:
        return float(np.mean(at_limit))
    return float(np.dot(_time_weights(t, hold, dt), at_limit) / span)


def torque_rms(torque, t, hold: bool = False) -> float:
    """Root mean square of the torque over time and axes.

    .. math:: T_{rms} = \\sqrt{\\frac{1}{m (t_{end} - t_0)} \\sum_{j=1}^{m}
              \\int_{t_0}^{t_{end}} T_j(t)^2 \\, dt}

    pooled over the ``m`` axes, so it reads on the scale of one axis' limit: a constant ``c``
    on every axis gives ``|c|``, a sine of amplitude ``A`` on every axis ``A / sqrt(2)``; with
    one axis idle the value is that axis' RMS over ``sqrt(m)``. The integral is exact for the
    torque as read: linear between samples (``hold=False``: ``(a^2 + a b + b^2) / 3`` per
    interval) or held from each sample to the next (``hold=True``: ``a^2`` per interval).

    Parameters
    ----------
    torque : array_like, shape (n, n_axes)
        Torque history [N m].
    t : array_like, shape (n,)
        Sample instants [s], non-decreasing, not necessarily uniform.
    hold : bool, optional
        Zero-order hold (a sampled controller's held command) instead of linear.

    Returns
    -------
    float
        RMS torque [N m]; for a history of one instant (no duration) the RMS of its samples.

    Raises
    ------
    ValueError
        If the history is empty or ``t`` does not match it.
    """
    arr = _as_torque(torque)
    return _rms(arr, _sample_instants(t, arr.shape[0]), hold)


def _rms(arr: np.ndarray, t: np.ndarray, hold: bool, dt: np.ndarray | None = None) -> float:
    """:func:`torque_rms` of the checked history ``arr`` over the checked ``t`` (``dt``: its
    intervals as a column, when already at hand)."""
    span = t[-1] - t[0]
    if not span > 0:
        return float(np.sqrt(np.mean(arr**2)))
    if dt is None:
        dt = np.diff(t)[:, None]
    a, b = arr[:-1], arr[1:]
    per_interval = a**2 if hold else (a * a + a * b + b * b) / 3.0
    return float(np.sqrt(np.sum(per_interval * dt) / (arr.shape[1] * span)))


def torque_tv_per_s(torque, t) -> float:
    """Total variation of the torque per second, averaged over the axes (chatter).

    .. math:: \\mathrm{TV}/s = \\frac{1}{m (t_{end} - t_0)} \\sum_{j=1}^{m}
              \\sum_{i=1}^{n-1} |T_{j,i+1} - T_{j,i}|

    This is the exact total variation of the torque read either way, linear between samples
    or held from each sample to the next (its jumps are the differences between consecutive
    held values), so it does not depend on how many integrator points lie inside a hold
    interval; for a smooth torque sampled finely enough that it turns at most once between
    samples it is the true total variation up to the turns' overshoot, O(h^2). A sine of
    amplitude ``A`` and frequency ``f`` gives ``4 A f``; a square wave between ``+-A``
    switching ``k`` times per second ``2 A k``. Per axis and averaged, like :func:`torque_rms`.

    Parameters
    ----------
    torque : array_like, shape (n, n_axes)
        Torque history [N m].
    t : array_like, shape (n,)
        Sample instants [s], non-decreasing.

    Returns
    -------
    float
        [N m/s]; NaN for a history of one instant (no duration).

    Raises
    ------
    ValueError
        If the history is empty or ``t`` does not match it.
    """
    arr = _as_torque(torque)
    return _total_variation_rate(arr, _sample_instants(t, arr.shape[0]))


def _total_variation_rate(arr: np.ndarray, t: np.ndarray) -> float:
    """:func:`torque_tv_per_s` of the checked history ``arr`` over the checked ``t``."""
    span = t[-1] - t[0]
    if not span > 0:
        return math.nan
    return float(np.sum(np.abs(np.diff(arr, axis=0))) / (arr.shape[1] * span))


def effort(torque, torque_cmd, t, torque_max, hold: bool = False) -> dict:
    """The five effort measures of one run at once, ``t`` checked and differenced once:
    ``peak_torque`` (:func:`peak_torque`), ``saturated_fraction`` (:func:`saturated_fraction`
    time-weighted, against ``torque_max``), ``torque_rms`` and ``torque_tv_per_s`` of the
    applied ``torque``, ``torque_cmd_rms`` (:func:`torque_rms` of ``torque_cmd``); the same
    values as those functions give one by one.
    """
    arr = _as_torque(torque)
    t, steps = _instants_and_steps(t, arr.shape[0])
    cmd = _as_torque(torque_cmd)
    if cmd.shape[0] != arr.shape[0]:
        raise ValueError(f"torque_cmd must have {arr.shape[0]} samples like torque, got {cmd.shape[0]}")
    at_limit = None
    if np.ndim(torque_max) == 0 and torque_max > 0:  # the thesis's saturation: no limit to check
        at_limit = np.any(np.abs(arr) >= torque_max * (1.0 - SATURATION_RTOL), axis=1).astype(float)
    dt = steps[:, None] if t[-1] - t[0] > 0 else None
    return {
        "peak_torque": float(np.max(np.abs(arr))),
        "saturated_fraction": (_saturated_share(at_limit, t, hold, steps) if at_limit is not None
                               else saturated_fraction(arr, torque_max, t=t, hold=hold)),
        "torque_rms": _rms(arr, t, hold, dt),
        "torque_tv_per_s": _total_variation_rate(arr, t),
        "torque_cmd_rms": _rms(cmd, t, hold, dt),
    }


def steady_state_times(
    period: float,
    n_periods: float = 4,
    discard_periods: float = 2,
    sample_rate: float = 30.0,
) -> np.ndarray:
    """Evaluation instants of the steady-state window of a periodic reference.

    The first ``discard_periods`` periods (transient) are skipped and the window
    ``[discard_periods * period, n_periods * period]`` is sampled at ``sample_rate``.

    End points and grid: the instants lie on the *absolute* grid ``t_k = k / sample_rate``
    (aligned with ``t = 0``, like a 30 Hz camera clock started with the run), computed as
    ``k / sample_rate`` from integer ``k`` so there is no accumulated float drift and runs with
    different periods share sample instants. Both ends are *inclusive*: every grid instant with
    ``t_start <= t_k <= t_end`` is returned, where an end that lies on the grid to within a
    relative ``1e-9`` counts as on it. For a 6 s period, 4 periods, 2 discarded, at 30 Hz, the
    window is 12 s .. 24 s and has ``12 * 30 + 1 = 361`` samples. If an end is not on the grid
    (e.g. ``period * sample_rate`` is not an integer) the window starts at the first grid
    instant after ``t_start`` and ends at the last one before ``t_end``.

    Parameters
    ----------
    period : float
        Period of the reference trajectory, > 0 [s].
    n_periods : float, optional
        Simulated duration in periods; the window ends at ``n_periods * period`` [-].
    discard_periods : float, optional
        Transient periods skipped, ``0 <= discard_periods < n_periods`` [-].
    sample_rate : float, optional
        Sampling frequency, > 0 [Hz].

    Returns
    -------
    numpy.ndarray, shape (m,)
        Increasing instants [s].

    Raises
    ------
    ValueError
        On a non-positive or non-finite period or sample rate, or if
        ``not 0 <= discard_periods < n_periods``.
    """
    for name, value in (("period", period), ("sample_rate", sample_rate)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    if not (math.isfinite(n_periods) and math.isfinite(discard_periods)):
        raise ValueError("n_periods and discard_periods must be finite")
    if not 0 <= discard_periods < n_periods:
        raise ValueError(
            f"need 0 <= discard_periods < n_periods, got discard_periods={discard_periods!r}, "
            f"n_periods={n_periods!r}"
        )
    k_start_f = discard_periods * period * sample_rate
    k_end_f = n_periods * period * sample_rate
    k_start = math.ceil(k_start_f - 1e-9 * max(1.0, abs(k_start_f)))
    k_end = math.floor(k_end_f + 1e-9 * max(1.0, abs(k_end_f)))
    return np.arange(k_start, k_end + 1, dtype=float) / sample_rate
