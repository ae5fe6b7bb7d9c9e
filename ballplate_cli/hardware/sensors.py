"""Sensors: what the controller's computer reads at each sample instant (``sensors:``).

* Ball position (camera or resistive touch panel): white noise (std per axis), a constant bias,
  its own frame rate (a slower camera's last frame is held) and a latency.
* Plate angles (encoders on the axles): noise, then quantization to the encoder's counts per
  revolution (round to the nearest count, so a level plate reads zero).
* Velocities only if ``sensors.velocity`` is given (true rate plus noise); otherwise NaN.
* No ``sensors`` section: the ideal sensor, which reports the true state (today's behaviour).

The loop samples at known instants t_k = k T_s, so :func:`design_sensor` pre-draws every noise
value per sample index from the run's seeded generator and stores it in the parameter vector
``sp``; the compiled :func:`measure` only looks values up. Latency is an integer number of
controller samples, d = round(latency / T_s), realised by a ring buffer in the sensor state
``ss``. Camera frames are taken at the first controller sample at or after each frame instant
j / rate (the plant state is only known at the samples).

Measurement vector ``y`` (8 slots, state order): [x, x_dot, beta, beta_dot, y, y_dot, gamma,
gamma_dot] in m, m/s, rad, rad/s; unmeasured slots are NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Layout of the sensor parameter vector sp (header, then noise blocks at the stored offsets).
SP_N = 0            # number of pre-drawn sample slots N (index k uses slot k mod N)
SP_IDEAL = 1        # 1: report the true state
SP_VEL = 2          # 1: velocities measured
SP_TS = 3           # controller sample period [s]
SP_CAM_RATE = 4     # camera frame rate [Hz]; 0: a new frame at every controller sample
SP_DELAY = 5        # position latency in controller samples
SP_BIAS = 6         # position bias x, y [m] (slots 6, 7)
SP_QUANTUM = 8      # encoder quantum 2 pi / counts_per_rev [rad]; 0: no quantization
SP_OFF_POS = 9      # offset of the N x 2 position noise block [m]
SP_OFF_ANG = 10     # offset of the N x 2 angle noise block [rad]
SP_OFF_VEL = 11     # offset of the N x 4 velocity noise block [m/s, rad/s, m/s, rad/s]
SP_POS_STD = 12     # configured position noise std x, y [m] (slots 12, 13)
SP_ANG_STD = 14     # configured angle noise std [rad]
SP_VEL_STD = 15     # configured ball velocity [m/s] and plate rate [rad/s] noise std (15, 16)
SP_HEADER = 17

# Layout of the sensor state ss.
SS_STARTED = 0      # 0 until the first sample
SS_RING = 1         # ring of (delay + 1) held frames, x and y each

POSITION_SLOTS = (0, 4)
ANGLE_SLOTS = (2, 6)
VELOCITY_SLOTS = (1, 3, 5, 7)


def _pair(value, name: str) -> tuple[float, float]:
    """A scalar or a two-element list as (x-axis, y-axis) floats, checked finite."""
    vals = [value, value] if np.isscalar(value) else list(value)
    if len(vals) != 2:
        raise ValueError(f"{name} must be a number or a list of two numbers, got {value!r}")
    out = tuple(float(v) for v in vals)
    if not all(np.isfinite(out)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def _nonneg(value, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def is_ideal(cfg: dict | None) -> bool:
    """True when the ``sensors`` section asks for nothing (the ideal sensor)."""
    return not cfg or all(cfg.get(k) is None for k in ("position", "angle", "velocity"))


def design_sensor(cfg: dict | None, sample_rate: float | None, duration: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Build the sensor parameter vector, with every sample's noise pre-drawn.

    Parameters
    ----------
    cfg : dict or None
        The ``sensors`` section: ``position: {noise, bias, rate, latency}`` (m or [m, m], [m, m],
        Hz or None, s), ``angle: {counts_per_rev, noise}`` (int or None, rad) and optionally
        ``velocity: {noise, rate_noise}`` (m/s, rad/s). Missing keys take the ideal value
        (0, None); ``None`` or ``{}`` is the ideal sensor.
    sample_rate : float or None
        Controller sample rate [Hz]; required unless the sensor is ideal.
    duration : float
        Simulated time [s]; noise is drawn for floor(duration * sample_rate) + 2 samples.
    rng : numpy.random.Generator
        The run's sensor stream (e.g. ``run_rng(seed, run_id, "sensors")``). Draw order:
        position (N x 2), angle (N x 2), velocity (N x 4), each only when configured.

    Returns
    -------
    numpy.ndarray
        ``sp``, float64 (layout: the ``SP_*`` constants of this module).
    """
    if is_ideal(cfg):
        sp = np.zeros(SP_HEADER)
        sp[SP_IDEAL] = 1.0
        sp[SP_N] = 1.0
        sp[SP_TS] = 0.0 if sample_rate is None else 1.0 / float(sample_rate)
        return sp
    if sample_rate is None or not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError("sensors: a non-ideal sensor needs controller.sample_rate (Hz > 0)")
    ts = 1.0 / float(sample_rate)
    n = int(math.floor(float(duration) * float(sample_rate))) + 2
    pos = cfg.get("position") or {}
    ang = cfg.get("angle") or {}
    vel = cfg.get("velocity")
    unknown = set(pos) - {"noise", "bias", "rate", "latency"}
    unknown |= {f"angle.{k}" for k in set(ang) - {"counts_per_rev", "noise"}}
    unknown |= {f"velocity.{k}" for k in set(vel or {}) - {"noise", "rate_noise"}}
    if unknown:
        raise ValueError(f"sensors: unknown field(s) {', '.join(sorted(unknown))}")
    pos_std = _pair(pos.get("noise", 0.0), "sensors.position.noise")
    if min(pos_std) < 0:
        raise ValueError("sensors.position.noise must be >= 0")
    bias = _pair(pos.get("bias", 0.0), "sensors.position.bias")
    rate = pos.get("rate")
    cam_rate = 0.0 if rate is None else float(rate)
    if rate is not None and (not np.isfinite(cam_rate) or cam_rate <= 0):
        raise ValueError(f"sensors.position.rate must be a frame rate in Hz > 0 or null, got {rate!r}")
    delay = int(round(_nonneg(pos.get("latency", 0.0), "sensors.position.latency") * sample_rate))
    counts = ang.get("counts_per_rev")
    if counts is not None and (isinstance(counts, bool) or int(counts) != counts or counts < 1):
        raise ValueError(f"sensors.angle.counts_per_rev must be a positive integer or null, got {counts!r}")
    ang_std = _nonneg(ang.get("noise", 0.0), "sensors.angle.noise")

    blocks = [rng.standard_normal((n, 2)) * np.array(pos_std),
              rng.standard_normal((n, 2)) * ang_std]
    if vel is not None:
        v_std = _nonneg(vel.get("noise", 0.0), "sensors.velocity.noise")
        r_std = _nonneg(vel.get("rate_noise", 0.0), "sensors.velocity.rate_noise")
        blocks.append(rng.standard_normal((n, 4)) * np.array([v_std, r_std, v_std, r_std]))
    sp = np.zeros(SP_HEADER)
    sp[SP_N] = n
    sp[SP_VEL] = 1.0 if vel is not None else 0.0
    sp[SP_TS] = ts
    sp[SP_CAM_RATE] = cam_rate
    sp[SP_DELAY] = delay
    sp[SP_BIAS] = bias[0]
    sp[SP_BIAS + 1] = bias[1]
    sp[SP_QUANTUM] = 0.0 if counts is None else 2.0 * math.pi / int(counts)
    sp[SP_POS_STD], sp[SP_POS_STD + 1] = pos_std
    sp[SP_ANG_STD] = ang_std
    if vel is not None:
        sp[SP_VEL_STD], sp[SP_VEL_STD + 1] = v_std, r_std
    offsets = (SP_OFF_POS, SP_OFF_ANG, SP_OFF_VEL)
    off = SP_HEADER
    for slot, block in zip(offsets, blocks):
        sp[slot] = off
        off += block.size
    return np.concatenate([sp, *(b.ravel() for b in blocks)])


def sensor_state_size(sp: np.ndarray) -> int:
    """Length of the sensor state vector ``ss`` for parameter vector ``sp``."""
    return SS_RING + 2 * (int(sp[SP_DELAY]) + 1)


def design_sensor_state(sp: np.ndarray) -> np.ndarray:
    """A fresh (zeroed, not started) sensor state ``ss`` for ``sp``."""
    return np.zeros(sensor_state_size(sp))


def measurement_std(sp: np.ndarray) -> np.ndarray:
    """Standard deviation of each measurement slot (8, state order; inf where not measured).

    Encoder quantization adds its uniform-error variance q^2 / 12 to the angle noise; the
    position bias and the latency are not noise and are not included. The ideal sensor gives 0.
    """
    std = np.zeros(8)
    if sp[SP_IDEAL] > 0.5:
        return std
    std[0], std[4] = sp[SP_POS_STD], sp[SP_POS_STD + 1]
    q = sp[SP_QUANTUM]
    std[2] = std[6] = math.sqrt(sp[SP_ANG_STD] ** 2 + q * q / 12.0)
    if sp[SP_VEL] > 0.5:
        std[1] = std[5] = sp[SP_VEL_STD]
        std[3] = std[7] = sp[SP_VEL_STD + 1]
    else:
        std[1] = std[3] = std[5] = std[7] = np.inf
    return std


@njit(cache=True)
def camera_frame_index(k, ts, cam_rate):
    """Index of the latest camera frame at controller sample k (frames at j / cam_rate)."""
    if cam_rate <= 0.0:
        return k
    return int(math.floor(k * ts * cam_rate + 1e-9))


@njit(cache=True)
def new_camera_frame(k, ts, cam_rate):
    """True if controller sample k is the first at or after a camera frame instant."""
    if k <= 0 or cam_rate <= 0.0:
        return True
    return camera_frame_index(k, ts, cam_rate) > camera_frame_index(k - 1, ts, cam_rate)


@njit(cache=True)
def sensor_init(sp, ss):
    """Reset the sensor state (before sample 0 of a run)."""
    for i in range(ss.shape[0]):
        ss[i] = 0.0


@njit(cache=True)
def measure(k, t, x, sp, ss, y):
    """Write the measurement of sample k (time t = k T_s, true plant state x) into y.

    Parameters
    ----------
    k : int
        Controller sample index (0, 1, 2, ... in order; noise slot k mod N).
    t : float
        Sample time [s] (unused by today's sensors; part of the calling convention).
    x : ndarray (8,)
        True plant state, state order.
    sp, ss : ndarray
        Sensor parameters (:func:`design_sensor`) and state (:func:`design_sensor_state`).
    y : ndarray (8,)
        Output: measured positions [m], angles [rad], velocities or NaN.
    """
    if sp[SP_IDEAL] > 0.5:
        for i in range(8):
            y[i] = x[i]
        return
    n = int(sp[SP_N])
    kk = k % n
    d = int(sp[SP_DELAY])
    ring = d + 1
    op = int(sp[SP_OFF_POS]) + 2 * kk
    if ss[SS_STARTED] < 0.5 or new_camera_frame(k, sp[SP_TS], sp[SP_CAM_RATE]):
        fx = x[0] + sp[SP_BIAS] + sp[op]
        fy = x[4] + sp[SP_BIAS + 1] + sp[op + 1]
    else:  # hold the last frame
        prev = SS_RING + 2 * ((k - 1) % ring)
        fx = ss[prev]
        fy = ss[prev + 1]
    if ss[SS_STARTED] < 0.5:  # before the first frame the ball was where it is now
        for j in range(ring):
            ss[SS_RING + 2 * j] = fx
            ss[SS_RING + 2 * j + 1] = fy
        ss[SS_STARTED] = 1.0
    slot = SS_RING + 2 * (k % ring)
    ss[slot] = fx
    ss[slot + 1] = fy
    out = SS_RING + 2 * ((k + 1) % ring)  # the frame of sample k - d
    y[0] = ss[out]
    y[4] = ss[out + 1]
    oa = int(sp[SP_OFF_ANG]) + 2 * kk
    q = sp[SP_QUANTUM]
    a0 = x[2] + sp[oa]
    a1 = x[6] + sp[oa + 1]
    if q > 0.0:
        a0 = q * math.floor(a0 / q + 0.5)
        a1 = q * math.floor(a1 / q + 0.5)
    y[2] = a0
    y[6] = a1
    if sp[SP_VEL] > 0.5:
        ov = int(sp[SP_OFF_VEL]) + 4 * kk
        y[1] = x[1] + sp[ov]
        y[3] = x[3] + sp[ov + 1]
        y[5] = x[5] + sp[ov + 2]
        y[7] = x[7] + sp[ov + 3]
    else:
        y[1] = np.nan
        y[3] = np.nan
        y[5] = np.nan
        y[7] = np.nan
