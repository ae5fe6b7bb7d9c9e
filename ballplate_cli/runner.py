"""One run end to end: config dict -> scenario -> simulation -> trajectory -> metrics.

:func:`trajectory_metrics` is the Chapter 4 measurement: the steady state is the last
``n_periods - discard_periods`` setpoint periods (four simulated, the first two discarded), the
response is resampled at ``sample_rate`` (30 Hz) by cubic Hermite interpolation of the stored
positions and velocities, and compared with the reference (the un-smoothed desired curve, by
default, or the smoothed setpoint) evaluated exactly at the same instants. For step and
regulation setpoints, which have no period, the window is the last half of the run. The effort
(:func:`effort_metrics`) is measured over the whole run, like the peak torque.

Besides the standard columns (:data:`METRIC_KEYS`) a run computes only the measures its
``metrics.measures`` asks for (:mod:`ballplate_cli.config.measures`): the similarity
measures beyond LSED and the plate's smoothness cost more than the LSED itself, and a study
that needs them for a few runs (the Chapter 4 smoothness claim) measures just those runs
(:mod:`ballplate_cli.study.measures`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ballplate_cli.analysis import metrics as M
from ballplate_cli.analysis.recovery import RECOVERY_KEYS, recovery_metrics
from ballplate_cli.config.measures import DEFAULT_THRESHOLD, SIMILARITY, SMOOTHNESS, SMOOTHNESS_KEYS
from ballplate_cli.control.base import DesignFailed
from ballplate_cli.loop.scenario import Scenario, make_scenario, scenario_from_config
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.loop.trajectory import Trajectory

METRIC_KEYS = ("status", "failure_time", "lsed_normalized", "lsed", "max_error", "peak_torque",
               "saturated_fraction", "torque_rms", "torque_tv_per_s", "torque_cmd_rms", "n_samples",
               "wall_time")
#: The effort columns of :data:`METRIC_KEYS` (over the whole run; see :func:`effort_metrics`).
EFFORT_KEYS = ("peak_torque", "saturated_fraction", "torque_rms", "torque_tv_per_s", "torque_cmd_rms")


def steady_state_window(scn: Scenario, discard_periods: float) -> tuple[float, float, float]:
    """(period, start, end) of the steady-state window [s]."""
    if scn.period is not None:
        T = scn.period
        n_periods = scn.duration / T
    else:
        T = scn.duration / 4.0
        n_periods = 4.0
        discard_periods = 2.0
    return T, discard_periods * T, n_periods * T


def effort_metrics(traj: Trajectory, scn: Scenario) -> dict:
    """What the run asked of the actuators, over the whole recorded run ``[0, t_end]`` (up to
    the failure for a run that failed), like ``peak_torque``: :data:`EFFORT_KEYS`.

    The applied torques ``traj.torque`` are read as linear between the integrator's samples for
    a continuous-time controller and as held from each sample to the next for a sampled one
    (``controller.sample_rate``: at a controller sample the recorded torque is already the new
    command, held until the next; points between samples repeat it), so every measure is a time
    average (:mod:`ballplate_cli.analysis.metrics`), not a sample average:

    * ``peak_torque`` [N m]: the largest applied torque, any axis;
    * ``saturated_fraction`` [-]: the share of time at least one axis is at the limit the
      actuator applied (:func:`ballplate_cli.loop.hardware.applied_torque_limit`: ``torque_max``,
      or a hardware actuator's envelope at the recorded state);
    * ``torque_rms`` [N m]: RMS of the applied torque, pooled over both axes (per-axis scale);
    * ``torque_tv_per_s`` [N m/s]: total variation of the applied torque per second, the mean of
      the two axes' (chatter: a torque switching between the two limits k times a second gives
      2 torque_max k);
    * ``torque_cmd_rms`` [N m]: RMS of the commanded torque before the actuator; above
      ``torque_rms`` by as much as the controller asks for more than it gets.
    """
    from ballplate_cli.loop.hardware import applied_torque_limit

    hold = scn.sample_rate is not None
    limit = applied_torque_limit(scn.hardware, scn.params, traj.torque_cmd, traj.state)
    return M.effort(traj.torque, traj.torque_cmd, traj.t, limit, hold=hold)


def trajectory_metrics(traj: Trajectory, scn: Scenario, sample_rate: float = 30.0,
                       discard_periods: float = 2, reference: str = "desired",
                       measures: tuple = ("lsed",), threshold: float = DEFAULT_THRESHOLD) -> dict:
    """Steady-state tracking metrics of one run (see module docstring).

    Returns a dict with ``status``, ``failure_time`` [s], ``lsed_normalized`` (2.4) [m],
    ``lsed`` (1.25) [m], ``max_error`` [m] (all NaN unless the run is stable), and over the whole
    run the effort (:func:`effort_metrics`: ``peak_torque``, ``saturated_fraction``,
    ``torque_rms``, ``torque_tv_per_s``, ``torque_cmd_rms``); the further similarity ``measures``
    (:mod:`ballplate_cli.analysis.similarity`) on the same samples, and, when ``measures``
    holds ``"smoothness"`` and the setpoint is periodic, the plate's smoothness
    (:data:`SMOOTHNESS_KEYS`, :mod:`ballplate_cli.analysis.smoothness`; NaN unless stable);
    with disturbances, ``peak_deviation`` [m] and ``recovery_time`` [s]
    (:func:`ballplate_cli.analysis.recovery.recovery_metrics`). Nothing that
    ``measures`` does not ask for is computed or returned.
    """
    smooth = SMOOTHNESS in measures and scn.period is not None
    measures = tuple(m for m in measures if m != SMOOTHNESS)
    T, start, end = steady_state_window(scn, discard_periods)
    out = {"status": traj.status, "failure_time": traj.failure_time, **effort_metrics(traj, scn)}
    if traj.status == "stable":
        ts = M.steady_state_times(T, n_periods=end / T, discard_periods=start / T, sample_rate=sample_rate)
        ts = ts[ts <= traj.t[-1] + 1e-12]
        ts = np.minimum(ts, traj.t[-1])
        resp = M.hermite_resample(traj.t, traj.state[:, [0, 4]], traj.state[:, [1, 5]], ts)
        if reference == "desired":
            ref = scn.setpoint.desired_xy(ts)
        elif reference == "smoothed":
            ref = scn.setpoint.table(ts)[:, :, 0]
        else:
            raise ValueError(f"unknown metrics reference {reference!r}; allowed: desired, smoothed")
        out.update(M.tracking(resp, ref), n_samples=int(ts.size))
        extra = [m for m in measures if m not in ("lsed", "max_error")]
        if extra:
            from ballplate_cli.analysis import similarity

            out.update(similarity.measures(resp, ref, extra, threshold=threshold))
        if smooth:
            from ballplate_cli.analysis.smoothness import smoothness

            out.update(smoothness(traj, scn.setpoint, start, min(end, float(traj.t[-1]))))
    else:
        out.update(lsed_normalized=math.nan, lsed=math.nan, max_error=math.nan, n_samples=0)
        out.update({SIMILARITY[m]: math.nan for m in measures})
    if smooth:
        for k in SMOOTHNESS_KEYS:
            out.setdefault(k, math.nan)
    if scn.hardware.disturbances:  # how far the disturbances threw the ball, how long back
        out.update(recovery_metrics(traj, scn))
    return out


def metric_keys(cfg) -> tuple[str, ...]:
    """The metric columns of a run of ``cfg``: :data:`METRIC_KEYS`, the configured similarity
    measures, the smoothness measures when ``metrics.measures`` asks for them and the setpoint
    is periodic (rose, path) and, with disturbances, :data:`RECOVERY_KEYS`."""
    measures = cfg.metrics.measures
    extra = tuple(SIMILARITY[m] for m in measures if m in SIMILARITY and SIMILARITY[m] not in METRIC_KEYS)
    periodic = cfg.setpoint.kind in ("rose", "path")
    smooth = SMOOTHNESS_KEYS if SMOOTHNESS in measures and periodic else ()
    recovery = RECOVERY_KEYS if cfg.disturbances else ()
    return METRIC_KEYS + extra + smooth + recovery


def run_scenario(scn: Scenario, sample_rate: float = 30.0, discard_periods: float = 2,
                 reference: str = "desired", measures: tuple = ("lsed",),
                 threshold: float = DEFAULT_THRESHOLD) -> tuple[Trajectory, dict]:
    t0 = time.perf_counter()
    traj = simulate(scn)
    metrics = trajectory_metrics(traj, scn, sample_rate, discard_periods, reference, measures, threshold)
    metrics["wall_time"] = time.perf_counter() - t0
    return traj, metrics


def smoothness_of_controllers(period: float = 6.0, n: int = 2, d: int = 1, r: float = 0.15,
                              kinds=("sliding_mode", "feedforward", "integral"),
                              fs: float = 1000.0) -> dict[str, dict | None]:
    """Simulate each controller on a rose setpoint (coupled plant, defaults elsewhere) and return
    kind -> :func:`~ballplate_cli.analysis.smoothness.smoothness` over the last two of four
    periods (None for a run not stable): the values of
    :func:`~ballplate_cli.analysis.smoothness.smoothness_claim`."""
    from ballplate_cli.analysis.smoothness import smoothness

    out: dict[str, dict | None] = {}
    for kind in kinds:
        scn = make_scenario(kind=kind, n=n, d=d, r=r, period=period)
        traj, m = run_scenario(scn)
        if m["status"] != "stable":
            out[kind] = None
            continue
        out[kind] = smoothness(traj, scn.setpoint, 2 * period, 4 * period, fs)
    return out


def run_simulation_config(cfg) -> tuple[Scenario, Trajectory, dict]:
    """Simulate a validated :class:`~ballplate_cli.config.SimulationConfig` with its own metric
    options; (scenario, trajectory at the integrator's samples, metrics)."""
    scn = scenario_from_config(cfg)
    traj, metrics = run_scenario(scn, cfg.metrics.sample_rate, cfg.metrics.discard_periods,
                                 cfg.metrics.reference, tuple(cfg.metrics.measures), cfg.metrics.threshold)
    return scn, traj, {k: _plain(v) for k, v in metrics.items()}


def run_summary(cfg, metrics: dict, out_dir=None) -> dict:
    """The ``simulate --json`` / ``summary.json`` record of one run.

    Keys: ``name``, the metrics (``status``, ``failure_time`` [s], ``lsed_normalized``,
    ``lsed``, ``max_error`` [m] - ``None`` unless stable -, the effort ``peak_torque`` [N m],
    ``saturated_fraction``, ``torque_rms`` [N m], ``torque_tv_per_s`` [N m/s],
    ``torque_cmd_rms`` [N m] (:func:`effort_metrics`), ``n_samples``, ``wall_time`` [s]), ``metrics_reference``, the
    settings that took effect (:func:`ballplate_cli.config.effective_settings`), ``output_rate``
    [Hz] when ``output.rate`` is set, and ``out_dir`` (``None`` when nothing was written).
    """
    from ballplate_cli.config import effective_settings

    out = {"name": cfg.name_value}
    for key in metric_keys(cfg):
        value = metrics.get(key)
        out[key] = None if isinstance(value, float) and math.isnan(value) else value
    out["metrics_reference"] = cfg.metrics.reference
    out.update(effective_settings(cfg))
    if cfg.output.rate is not None:
        out["output_rate"] = float(cfg.output.rate)
    out["out_dir"] = None if out_dir is None else str(out_dir)
    return out


def run_config(cfg_dict: dict) -> dict:
    """Sweep worker: validate a config dict, simulate, return the flat metrics dict.

    Module-level and picklable, so joblib and Dask workers can import it.
    """
    from ballplate_cli.config import config_from_dict

    cfg = config_from_dict(cfg_dict, source="<sweep>")
    try:
        scn = scenario_from_config(cfg)
    except DesignFailed as exc:  # e.g. the optimal-control solver gave up: a run status, not a crash
        out = {k: math.nan for k in metric_keys(cfg)}
        out.update(status="solver_failed", failure_time=0.0, error=str(exc))
        return out
    _, metrics = run_scenario(scn, cfg.metrics.sample_rate, cfg.metrics.discard_periods, cfg.metrics.reference,
                              tuple(cfg.metrics.measures), cfg.metrics.threshold)
    return {k: _plain(metrics.get(k)) for k in metric_keys(cfg)}


def _prepare_runs(configs) -> None:
    from ballplate_cli.warmup import prepare_runs

    prepare_runs(configs)


#: Called by a sweep worker before a batch's time limit starts: loads the kernels.
run_config.prepare = _prepare_runs


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    return v
