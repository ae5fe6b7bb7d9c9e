"""Per-run recovery columns of a disturbed run: ``peak_deviation`` and ``recovery_time`` (issue 9).

:func:`recovery_metrics` rebuilds the run's disturbance events exactly as the loop does
(:func:`ballplate_cli.hardware.disturbances.design_disturbances` with the run's
``"disturbances"`` random stream, so ``random_pokes`` get the same times), keeps the ones that
start a disturbance (pokes and torque-pulse starts) and applies
:func:`ballplate_cli.hardware.recovery.recovery_per_event` to the recorded trajectory against
the desired (un-smoothed) setpoint curve. A run with several events reports the worst: the
largest peak deviation and the longest recovery time (NaN if any event is not recovered).
"""

from __future__ import annotations

import math

import numpy as np

from ballplate_cli.hardware import disturbances as D
from ballplate_cli.hardware.mismatch import run_rng
from ballplate_cli.hardware.recovery import recovery_per_event

__all__ = ["RECOVERY_KEYS", "event_times", "recovery_metrics"]

#: runs.csv columns added for configs with disturbances.
RECOVERY_KEYS = ("peak_deviation", "recovery_time")


def event_times(scn) -> np.ndarray:
    """Start times [s] of the scenario's disturbances (pokes and pulse starts), sorted."""
    hw = scn.hardware
    if not hw.disturbances:
        return np.zeros(0)
    times, data = D.design_disturbances(list(hw.disturbances), scn.duration,
                                        run_rng(hw.seed, hw.run_key, "disturbances"))
    if not times.size:
        return np.zeros(0)
    rows = data.reshape(-1, D.EVENT_WIDTH)
    return np.sort(rows[D.report_events(data), 1])


def recovery_metrics(traj, scn) -> dict[str, float]:
    """``peak_deviation`` [m] and ``recovery_time`` [s] of a run (see the module docstring).

    Both NaN when no event lies within the recorded trajectory. A run that diverged before
    recovering has a finite peak deviation (up to its failure) and a NaN recovery time.
    """
    nan = {"peak_deviation": math.nan, "recovery_time": math.nan}
    times = event_times(scn)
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
