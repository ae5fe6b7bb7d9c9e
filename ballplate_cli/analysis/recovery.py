"""Recovery from disturbances: peak deviation and recovery time, per event and per run.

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

:func:`recovery_per_event` applies them to sampled positions. :func:`recovery_metrics` gives a
disturbed run's ``runs.csv`` columns: it rebuilds the run's disturbance events exactly as the
loop does (:func:`ballplate_cli.hardware.disturbances.design_disturbances` with the run's
``"disturbances"`` random stream, so ``random_pokes`` get the same times), keeps the ones that
start a disturbance (pokes and torque-pulse starts) and applies :func:`recovery_per_event` to the
recorded trajectory against the desired (un-smoothed) setpoint curve. A run with several events
reports the worst: the largest peak deviation and the longest recovery time (NaN if any event is
not recovered).
"""

from __future__ import annotations

import math

import numpy as np

from ballplate_cli.hardware import disturbances as D
from ballplate_cli.hardware.mismatch import run_rng

__all__ = ["RECOVERY_KEYS", "DEFAULT_FACTOR", "DEFAULT_FLOOR", "DEFAULT_PRE_WINDOW",
           "recovery_per_event", "event_times", "recovery_metrics"]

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


#: runs.csv columns added for configs with disturbances.
RECOVERY_KEYS = ("peak_deviation", "recovery_time")


def event_times(scn, traj=None) -> np.ndarray:
    """Start times [s] of the scenario's disturbances (pokes and pulse starts), sorted: those the
    loop applied, as the run recorded them (``traj.meta["event_times"]``); designed again from
    the scenario's seed only for a trajectory that does not record them (saved by an older
    version)."""
    recorded = _meta(traj).get("event_times")
    if recorded is not None:
        return np.sort(np.asarray(recorded, dtype=float))
    hw = scn.hardware
    if not hw.disturbances:
        return np.zeros(0)
    times, data = D.design_disturbances(list(hw.disturbances), scn.duration,
                                        run_rng(hw.seed, hw.run_key, "disturbances"))
    if not times.size:
        return np.zeros(0)
    return D.disturbance_start_times(data)


def _meta(traj) -> dict:
    meta = getattr(traj, "meta", None)
    return meta if isinstance(meta, dict) else {}


def recovery_metrics(traj, scn) -> dict[str, float]:
    """``peak_deviation`` [m] and ``recovery_time`` [s] of a run (see the module docstring).

    Both NaN when no event lies within the recorded trajectory. A run that diverged before
    recovering has a finite peak deviation (up to its failure) and a NaN recovery time.
    """
    nan = {"peak_deviation": math.nan, "recovery_time": math.nan}
    times = event_times(scn, traj)
    t = np.asarray(traj.t, float)
    times = times[times <= t[-1]] if t.size else times[:0]
    if not times.size:
        return nan
    xy = np.asarray(traj.state, float)[:, [0, 4]]
    res = recovery_per_event(t, xy, scn.setpoint.desired_xy(t), times)
    peak = max(r["peak_deviation"] for r in res)
    rec = [r["recovery_time"] for r in res]
    if traj.status != "stable" and t[-1] < scn.duration - 1e-9:
        rec = [math.nan]  # the run ended early (diverged or off the plate): not recovered
    return {"peak_deviation": float(peak),
            "recovery_time": math.nan if any(math.isnan(v) for v in rec) else float(max(rec))}
