"""The lab's hardware in the loop: which components fill the slots, and their parameters.

:class:`HardwareSpec` is plain data resolved from the config (``sensors``, ``estimator``,
``actuator``, ``disturbances``, ``plant.plate_edge`` and angle stops, ``seed``); every field's
default is the thesis's ideal setting, for which :func:`resolve` returns the ideal components
of :mod:`ballplate_cli.loop.components` (the loop then runs exactly as before). The components
themselves live in :mod:`ballplate_cli.hardware` (see its README for every field).

Random draws (sensor noise, random pokes) come from :func:`ballplate_cli.hardware.mismatch.run_rng`
seeded by ``seed`` and the run's key (its sweep run id), one stream per component.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ballplate_cli.hardware import actuators, disturbances, estimators, sensors
from ballplate_cli.hardware.mismatch import run_rng

EDGE_MODES = {"off": 0.0, "stop": 1.0, "barrier": 2.0}
_C = "ballplate_cli.loop.components"


@dataclass(frozen=True)
class HardwareSpec:
    """Hardware settings of one run (SI units; see :mod:`ballplate_cli.hardware`'s README).

    ``edge``: ``stop`` (the thesis: the run ends ``off_plate``), ``off`` or ``barrier`` (the ball
    bounces off the edge with ``restitution``); ``angle_limit`` [rad] a u-joint stop (None: none)
    with ``angle_restitution``.
    """

    sensors: dict | None = None
    estimator: dict | None = None
    actuator: dict | None = None
    disturbances: tuple = ()
    edge: str = "stop"
    restitution: float = 0.5
    angle_limit: float | None = None
    angle_restitution: float = 0.0
    seed: int = 0
    run_key: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def estimator_kind(self) -> str:
        return (self.estimator or {}).get("kind", "none") or "none"


@dataclass(frozen=True)
class Resolved:
    """Slot choices (``Slots`` keyword arguments) and the loop's parameter vectors."""

    slots: dict
    snp: np.ndarray
    sns0: np.ndarray
    ep: np.ndarray
    xe0: np.ndarray
    ap: np.ndarray
    dp: np.ndarray
    evt: np.ndarray
    evd: np.ndarray
    lim: np.ndarray


def actuator_vector(hw: HardwareSpec, params) -> np.ndarray | None:
    """The parameter vector of ``hw``'s actuator model, or None for the thesis's plain
    saturation at ``params.torque_max`` (the default ``saturate`` component)."""
    act = hw.actuator or {}
    if act and (act.get("model", "gear_ratio") != "gear_ratio" or act.get("torque_speed")):
        return actuators.design_actuator(act, params)
    return None


def applied_torque_limit(hw: HardwareSpec, params, torque_cmd, state):
    """The torque limit the run's actuators applied [N m]: ``params.torque_max`` (a number) for
    the thesis's saturation, else per recorded sample and axis the most the actuator model
    could deliver in the commanded direction at that state (the linkage's ratio at the plate
    angle, the torque-speed line or the DC motor's voltage and current limits at the plate
    rate; :func:`ballplate_cli.hardware.actuators.torque_envelope`), an ``(n, 2)`` array,
    ``inf`` where the command is 0."""
    ap = actuator_vector(hw, params)
    if ap is None:
        return float(params.torque_max)
    cmd = np.ascontiguousarray(torque_cmd, dtype=np.float64)
    X = np.ascontiguousarray(np.asarray(state, dtype=np.float64)[:, :8])
    out = np.empty((X.shape[0], 2))
    actuators.torque_envelope(cmd, X, np.ascontiguousarray(ap, dtype=np.float64), out)
    return out


def estimate_covariance(hw: HardwareSpec, *, design_A, design_B, sample_rate) -> np.ndarray | None:
    """Steady-state error covariance (8x8, SI) of the state estimate the controller will see:
    the a-posteriori covariance (I - K C) P of the steady-state Kalman filter ``hw`` designs
    (the filter's own model of its error: the linear model (1.19), its process and measurement
    noise). None when the controller sees no filtered estimate (continuous time, the ideal
    sensor without an estimator, or an estimator other than ``kalman``)."""
    if sample_rate is None or hw.estimator_kind != "kalman":
        return None
    ts = 1.0 / float(sample_rate)
    snp = sensors.design_sensor(hw.sensors, sample_rate, 0.0, np.random.default_rng(0))
    cam = (hw.sensors or {}).get("position", {}) or {}
    ep = estimators.design_estimator(hw.estimator, design_A, design_B, ts, sensors.measurement_std(snp),
                                     camera_rate=cam.get("rate"))
    ad = ep[int(ep[estimators.EP_OFF_AD]):][:64].reshape(8, 8)
    q = ep[int(ep[estimators.EP_OFF_Q]):][:64].reshape(8, 8)
    r = ep[int(ep[estimators.EP_OFF_R]):][:8]
    mask = ep[estimators.EP_MASK:estimators.EP_MASK + 8] > 0.5
    idx = np.flatnonzero(mask)
    c = np.eye(8)[idx]
    p_prior, k = estimators.steady_state_gain(ad, c, q, np.diag(r[idx]))
    return (np.eye(8) - k @ c) @ p_prior


def resolve(hw: HardwareSpec, *, params, design_A, design_B, sample_rate, duration) -> Resolved:
    """Components and parameter vectors for ``hw``.

    ``params`` are the simulated plant's parameters (torque limit, linkage geometry, half-width);
    ``design_A``, ``design_B`` the linear model (1.19) the estimator is designed on (the
    controller's model); ``sample_rate`` the controller's [Hz] (None: continuous time).
    Raises ValueError (one line, naming the field) for settings that cannot work.
    """
    slots: dict = {}
    ts = None if sample_rate is None else 1.0 / sample_rate
    empty = np.zeros(1)
    # sensors + estimator (sampled control only)
    snp, sns0, ep, xe0 = empty, empty, empty, empty
    ideal_sensor = sensors.is_ideal(hw.sensors)
    if not ideal_sensor or hw.estimator_kind != "none":
        if sample_rate is None:
            what = "sensors" if not ideal_sensor else "estimator.kind"
            raise ValueError(f"{what}: a sensor model or an estimator needs controller.sample_rate "
                             "(a discrete-time controller)")
        rng = run_rng(hw.seed, hw.run_key, "sensors")
        snp = sensors.design_sensor(hw.sensors, sample_rate, duration, rng)
        sns0 = sensors.design_sensor_state(snp)
        sensors.sensor_init(snp, sns0)
        slots["sensor"] = "ballplate_cli.hardware.sensors:measure"
        cam = (hw.sensors or {}).get("position", {}) or {}
        ep = estimators.design_estimator(hw.estimator, design_A, design_B, ts, sensors.measurement_std(snp),
                                         camera_rate=cam.get("rate"))
        xe0 = estimators.design_estimator_state(ep)
        slots["estimator"] = "ballplate_cli.hardware.estimators:estimate_from_start"
    # actuator
    ap = actuator_vector(hw, params)
    if ap is not None:
        slots["actuator"] = "ballplate_cli.hardware.actuators:actuate"
    else:
        ap = np.array([params.torque_max])
    # disturbances
    dp, evt, evd = empty, np.zeros(0), np.zeros(0)
    if hw.disturbances:
        evt, evd = disturbances.design_disturbances(list(hw.disturbances), duration,
                                                    run_rng(hw.seed, hw.run_key, "disturbances"))
        dp = evd if evd.size else empty
        slots["disturbance"] = "ballplate_cli.hardware.disturbances:disturbance_torque"
        slots["event"] = "ballplate_cli.hardware.disturbances:apply_event"
    # edges and stops
    if hw.edge not in EDGE_MODES:
        raise ValueError(f"plant.plate_edge: unknown mode {hw.edge!r}; allowed: true (stop), false (off), barrier")
    lim = np.array([params.half_width, EDGE_MODES[hw.edge], hw.restitution,
                    0.0 if hw.angle_limit is None else float(hw.angle_limit), hw.angle_restitution])
    if hw.edge == "barrier" or hw.angle_limit is not None:
        slots["contact"] = f"{_C}:edge_contact"
    return Resolved(slots, snp, sns0, ep, xe0, ap, dp, evt, evd, lim)


#: The motor-voltage columns [V] of a measured record (and of a rig log) for a ``dc_motor``.
VOLTAGE_COLUMNS = ("V_beta", "V_gamma")


def measured_record(hw: HardwareSpec, snp: np.ndarray, sample_rate: float, t, state, torque,
                    ap: np.ndarray | None = None) -> dict:
    """What the rig's computer records: the sensors' reading at every controller sample of a
    run, with the torque applied from that sample on.

    The sensors are replayed after the run: their noise is pre-drawn per sample index
    (:func:`ballplate_cli.hardware.sensors.design_sensor`), so reading the recorded true state at
    each sample instant with the run's sensor vector ``snp`` gives exactly what the controller
    read (held camera frames and latency included). An ideal sensor (no ``sensors`` section)
    reads the true state.

    Parameters
    ----------
    hw : HardwareSpec
        The run's hardware (whether its sensor is ideal).
    snp : ndarray
        The run's sensor parameter vector (:attr:`Resolved.snp`).
    sample_rate : float
        Controller sample rate [Hz] (> 0).
    t, state, torque : ndarray
        The run's record at the integrator's steps: instants (N,) [s], plant state (N, >= 8)
        and applied torques (N, 2) [N m]; the adaptive integrator lands on every sample instant.

    ap : ndarray or None
        The run's actuator vector (:attr:`Resolved.ap`); for a ``dc_motor`` the record adds the
        motor voltages.

    Returns
    -------
    dict of str to ndarray
        Columns ``t`` [s], ``x``, ``y`` [m], ``beta``, ``gamma`` [rad] (measured), ``T_beta``,
        ``T_gamma`` [N m] (applied from the sample until the next), one row per sample; with a
        ``dc_motor`` also ``V_beta``, ``V_gamma`` [V]: the voltage at the sample,
        R T / (eta N K_t) + K_e N w from the torque and axle rate there (for a sampled drive the
        voltage it holds until the next sample). Where the drive's current limit acted the
        voltage cannot be told from the torque and is NaN.
    """
    t = np.asarray(t, dtype=float)
    state = np.asarray(state, dtype=float)
    torque = np.asarray(torque, dtype=float)
    ts = 1.0 / float(sample_rate)
    n_samples = int(np.floor(t[-1] / ts + 1e-9)) + 1
    tk = np.arange(n_samples) * ts
    # the last record at each sample instant: the state the sensors saw, the torque held after it
    idx = np.searchsorted(t, tk + 1e-9 * ts, side="right") - 1
    hit = np.abs(t[np.clip(idx, 0, None)] - tk) <= 1e-6 * ts
    idx, tk = idx[hit], tk[hit]
    ideal = sensors.is_ideal(hw.sensors)
    ss = None if ideal else sensors.design_sensor_state(snp)
    if ss is not None:
        sensors.sensor_init(snp, ss)
    y = np.empty(8)
    out = np.empty((idx.size, 4))
    for row, (k, i) in enumerate(zip(np.round(tk / ts).astype(np.int64), idx)):
        x = np.ascontiguousarray(state[i, :8])
        if ideal:
            y[:] = x
        else:
            sensors.measure(int(k), float(tk[row]), x, snp, ss, y)
        out[row] = y[0], y[4], y[2], y[6]
    record = {"t": tk, "x": out[:, 0], "y": out[:, 1], "beta": out[:, 2], "gamma": out[:, 3],
              "T_beta": torque[idx, 0], "T_gamma": torque[idx, 1]}
    if ap is not None and int(ap[actuators.AP_MODEL]) == actuators.ACTUATOR_MODELS.index("dc_motor"):
        for i, name in enumerate(VOLTAGE_COLUMNS):
            record[name] = actuators.dc_motor_terminal_voltage(torque[idx, i], state[idx, 3 + 4 * i], ap)
    return record
