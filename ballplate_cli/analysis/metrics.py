"""Tracking and actuation metrics for ball-and-plate runs (thesis Sections 1.5 and 2.4).

Pure functions over numpy arrays; nothing here knows about the simulator. Positions are in
metres, time in seconds, torques in newton metres.

Trajectories are ``(n, d)`` arrays: ``n`` time samples of a ``d``-dimensional point (``d = 2``
for the ball position ``(x, y)`` on the plate). A 1-D array of length ``n`` is accepted where a
trajectory is expected and treated as ``d = 1``.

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
    "peak_torque",
    "saturated_fraction",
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
    e = _pointwise_errors(a, b)
    if e.size == 0:
        raise ValueError("lsed_normalized of empty trajectories is undefined")
    return float(np.mean(e))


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
    e = _pointwise_errors(a, b)
    if e.size == 0:
        raise ValueError("max_error of empty trajectories is undefined")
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


def saturated_fraction(torque, torque_max: float, rtol: float = 1e-9) -> float:
    """Fraction of time samples at which at least one axis is at the torque limit.

    A sample counts as saturated when :math:`|T_j| \\ge T_{max} (1 - rtol)` for any axis ``j``;
    ``rtol`` absorbs the rounding of a clipped value.

    Parameters
    ----------
    torque : array_like, shape (n, n_axes)
        Torque history [N m]. Each row is one time sample.
    torque_max : float
        Saturation limit, > 0 [N m] (1.33 in the thesis).
    rtol : float, optional
        Relative tolerance below the limit that still counts as saturated [-].

    Returns
    -------
    float
        Saturated fraction in ``[0, 1]`` [-]. It is a fraction of *samples*, equal to a
        fraction of time only on a uniform time grid.

    Raises
    ------
    ValueError
        If the history is empty, ``torque_max <= 0`` or ``rtol`` is outside ``[0, 1)``.
    """
    arr = _as_torque(torque)
    if not torque_max > 0:
        raise ValueError(f"torque_max must be > 0, got {torque_max!r}")
    if not 0 <= rtol < 1:
        raise ValueError(f"rtol must be in [0, 1), got {rtol!r}")
    at_limit = np.abs(arr) >= torque_max * (1.0 - rtol)
    return float(np.mean(np.any(at_limit, axis=1)))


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
