"""Recovery from disturbances: peak deviation and recovery time per event (issue 9).

Definitions (for each disturbance event at t_e, with the window running to the next event or
the end of the trajectory):

* tracking error e(t) = |p(t) - p_d(t)|, the Euclidean distance of the ball's position from the
  desired one [m];
* pre-event error e_pre = the largest e over [t_e - ``pre_window``, t_e) (0.5 s by default);
* threshold = max(``factor`` * e_pre, ``floor``) with factor 2 and floor 5 mm by default: a
  ball that tracked well must come back to within 5 mm, one that was already off must come back
  to twice its pre-event error;
* peak deviation = max e over the window [m];
* recovery time = t_r - t_e, where t_r is the first sample time in the window after which e stays
  below the threshold up to the window's end [s]; NaN (not recovered) if e is above the threshold
  at the window's last sample.
"""

from __future__ import annotations

import numpy as np

DEFAULT_FACTOR = 2.0
DEFAULT_FLOOR = 0.005  # m
DEFAULT_PRE_WINDOW = 0.5  # s


def recovery_per_event(t: np.ndarray, xy: np.ndarray, xy_desired: np.ndarray,
                       event_times: np.ndarray, factor: float = DEFAULT_FACTOR,
                       floor: float = DEFAULT_FLOOR,
                       pre_window: float = DEFAULT_PRE_WINDOW) -> list[dict[str, float]]:
    """Recovery time and peak deviation of each event (definitions: module docstring).

    Parameters
    ----------
    t : ndarray (n,)
        Sample times [s], increasing.
    xy, xy_desired : ndarray (n, 2)
        Ball position and desired position [m].
    event_times : ndarray (m,)
        Times of the disturbances to report [s] (pokes and pulse starts).
    factor, floor, pre_window : float
        Threshold factor on the pre-event error, threshold floor [m], pre-event window [s].

    Returns
    -------
    list of dict
        Per event: ``time`` [s], ``pre_error`` [m], ``threshold`` [m], ``peak_deviation`` [m],
        ``recovery_time`` [s] (NaN when not recovered within its window).
    """
    t = np.asarray(t, float)
    err = np.linalg.norm(np.asarray(xy, float) - np.asarray(xy_desired, float), axis=1)
    times = np.sort(np.asarray(event_times, float))
    out = []
    for j, te in enumerate(times):
        t_next = times[j + 1] if j + 1 < len(times) else np.inf
        pre = (t >= te - pre_window) & (t < te)
        e_pre = float(err[pre].max()) if pre.any() else 0.0
        thr = max(factor * e_pre, floor)
        win = np.flatnonzero((t >= te) & (t < t_next))
        res = {"time": float(te), "pre_error": e_pre, "threshold": thr,
               "peak_deviation": float("nan"), "recovery_time": float("nan")}
        if win.size:
            ew = err[win]
            res["peak_deviation"] = float(ew.max())
            above = np.flatnonzero(ew >= thr)
            if above.size == 0:
                res["recovery_time"] = 0.0
            elif above[-1] < win.size - 1:
                res["recovery_time"] = float(t[win[above[-1] + 1]] - te)
        out.append(res)
    return out
