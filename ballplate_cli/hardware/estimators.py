"""State estimators: what the controller uses instead of the true state (``estimator:``).

* ``none`` - the controller sees the measurement (with the ideal sensor, the true state). Needs
  every slot measured: with a real sensor that has no velocity channel it is refused.
* ``finite_difference`` - the naive alternative: positions and angles as measured (or, with
  ``position_cutoff``, low-passed the same way), velocities by differencing successive
  (filtered) samples (successive camera frames for the ball, over the time between them), then a
  first-order low-pass, v_k = v_{k-1} + alpha (raw_k - v_{k-1}), alpha = 1 - exp(-2 pi f_c T_s)
  (the exact discretization of 1 / (1 + s / (2 pi f_c)) for a held input).
* ``kalman`` - a Kalman filter on the linear model (1.19) discretized with zero-order hold at the
  controller's sample period (A_d = e^{A T_s}, B_d = int_0^{T_s} e^{A s} ds B); the held torque
  of the previous interval is the known input. Predict x- = A_d x + B_d u_prev, update with the
  measured slots. The gain is the steady-state one from the discrete Riccati equation by default
  (``gain: steady_state``), or the time-varying one from the covariance recursion
  (``gain: time_varying``; used automatically when the camera is slower than the controller, as
  position frames then arrive only at some samples). Process noise: piecewise-constant white
  acceleration per degree of freedom, Q = sigma^2 G G^T with G = [T_s^2 / 2, T_s] on each
  (position, rate) pair; measurement noise defaults to the sensor's (quantization included).
  Latency and bias of the camera are not modelled by the filter.

At sample k = 0, :func:`estimate` returns the initial estimate of :func:`estimator_init`; from
k = 1 on it filters. Estimator state ``xe`` layout: the ``XE_*`` constants.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numba import njit

from ballplate_cli.hardware.sensors import new_camera_frame

ESTIMATOR_KINDS = ("none", "finite_difference", "kalman")
KIND_CODES = {"none": 0, "finite_difference": 1, "kalman": 2}
GAIN_MODES = ("steady_state", "time_varying")
DEFAULTS = {
    "cutoff": 20.0,                                   # Hz, finite_difference low-pass
    "process_noise": {"ball": 0.1, "plate": 1.0},     # m/s^2, rad/s^2 (white acceleration std)
    "initial_std": {"velocity": 0.1, "rate": 0.5},    # m/s, rad/s (time-varying P0)
    "min_std": 1e-6,                                  # floor of a zero measurement std (SI)
}

# ep layout
EP_KIND, EP_TS, EP_CAM_RATE, EP_TV, EP_ALPHA = 0, 1, 2, 3, 4
EP_MASK = 5           # 8 flags: slot measured
EP_OFF_AD = 13        # offsets of the 8x8 blocks A_d, B_d (8x2), K, Q, P0, and R (8)
EP_OFF_BD, EP_OFF_K, EP_OFF_Q, EP_OFF_P0, EP_OFF_R = 14, 15, 16, 17, 18
EP_ALPHA_POS = 19     # finite_difference: low-pass coefficient of the positions (1: none)
EP_HEADER = 20
# xe layout
XE_X = 0              # 8: current estimate
XE_PREV = 8           # 8: previous measurement (finite_difference) / prediction (kalman)
XE_AGE = 16           # samples since the last camera frame (finite_difference)
XE_P = 17             # 64: covariance (kalman)
XE_WS = 81            # 64 + 64 + 8 + 8 + 8: scratch (kalman)
XE_SIZE = XE_WS + 152

POS_SLOTS = (0, 2, 4, 6)


def discretize_zoh(A: np.ndarray, B: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (A_d, B_d) of dx/dt = A x + B u at period ts [s]."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * ts)
    return E[:n, :n].copy(), E[:n, n:].copy()


def process_noise(ts: float, ball: float, plate: float) -> np.ndarray:
    """Q (8x8) of piecewise-constant white accelerations with std ball [m/s^2], plate [rad/s^2]."""
    Q = np.zeros((8, 8))
    g = np.array([0.5 * ts * ts, ts])
    for i, s in zip(POS_SLOTS, (ball, plate, ball, plate)):
        Q[i:i + 2, i:i + 2] = s * s * np.outer(g, g)
    return Q


def riccati_doubling(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
                     rtol: float = 1e-13, max_iter: int = 200) -> np.ndarray:
    """Stabilizing solution X of the discrete algebraic Riccati equation
    a^T X a - X - a^T X b (r + b^T X b)^-1 b^T X a + q = 0 (the convention of
    ``scipy.linalg.solve_discrete_are``) by the structure-preserving doubling algorithm
    (Chu, Fan, Lin & Wang 2004): quadratic convergence, no Schur reordering, so it also solves
    the badly scaled filters (exact encoders next to a noisy camera at 500 Hz) where the QZ-based
    solver fails."""
    n = a.shape[0]
    eye = np.eye(n)
    ak, gk, hk = a.copy(), b @ np.linalg.solve(r, b.T), q.copy()
    for _ in range(max_iter):
        w = np.linalg.solve(eye + gk @ hk, np.hstack([ak, gk]))
        h_next = hk + ak.T @ hk @ w[:, :n]
        gk = gk + ak @ w[:, n:] @ ak.T
        ak = ak @ w[:, :n]
        if np.linalg.norm(h_next - hk, 1) <= rtol * np.linalg.norm(h_next, 1):
            return 0.5 * (h_next + h_next.T)
        hk = h_next
    raise ValueError("estimator: the Kalman filter's Riccati equation did not converge; check "
                     "estimator.process_noise and estimator.measurement_noise")


#: Largest relative Riccati residual (:func:`riccati_residual`) accepted from SciPy's solver;
#: above it the doubling solution (~1e-16 on every filter the studies use) is used. SciPy's
#: QZ solver leaves 1e-13 to 7e-10 on the camera/encoder filters of the studies and, on the
#: badly scaled ones (exact encoders beside a 1 mm camera at 500 Hz), either raises or returns
#: ~2e-8 depending on the machine's LAPACK code path.
RICCATI_RTOL = 1e-9


def riccati_residual(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
                     x: np.ndarray) -> float:
    """Largest entry of the residual of the discrete Riccati equation of
    :func:`riccati_doubling` at ``x``, relative to the largest entry of ``x`` (inf when ``x`` is
    not finite)."""
    if not np.all(np.isfinite(x)):
        return float("inf")
    bx = b.T @ x
    res = a.T @ x @ a - x - a.T @ bx.T @ np.linalg.solve(r + bx @ b, bx @ a) + q
    scale = np.abs(x).max()
    return float(np.abs(res).max() / scale) if scale > 0 else float(np.abs(res).max())


#: Designs already solved in this process, by the bytes of (Ad, C, Q, R): a config is validated
#: in the parent and again in its worker, and the runs of a sweep share a few filters.
_GAIN_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
_GAIN_CACHE_SIZE = 256


def steady_state_gain(Ad, C, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state a-priori covariance P (discrete Riccati equation) and gain
    K = P C^T (C P C^T + R)^-1 of the filter x = x- + K (y - C x-).

    SciPy's solver first; its answer is kept when its relative Riccati residual is at most
    :data:`RICCATI_RTOL`. Otherwise (it raised, or on some machines it returns an inaccurate P
    without raising on the badly scaled filters) :func:`riccati_doubling` solves it, and the
    more accurate of the two is used. A design repeated in one process is solved once (the
    result is a pure function of the four matrices); the caller gets its own copies."""
    arrays = [np.ascontiguousarray(m, dtype=float) for m in (Ad, C, Q, R)]
    key = tuple((m.shape, m.tobytes()) for m in arrays)
    hit = _GAIN_CACHE.get(key)
    if hit is None:
        hit = _solve_steady_state_gain(*arrays)
        if len(_GAIN_CACHE) >= _GAIN_CACHE_SIZE:
            _GAIN_CACHE.pop(next(iter(_GAIN_CACHE)))
        _GAIN_CACHE[key] = hit
    return hit[0].copy(), hit[1].copy()


def _solve_steady_state_gain(Ad, C, Q, R) -> tuple[np.ndarray, np.ndarray]:
    a, b = Ad.T, C.T
    try:
        P = scipy.linalg.solve_discrete_are(a, b, Q, R)
        residual = riccati_residual(a, b, Q, R, P)
    except (ValueError, np.linalg.LinAlgError):
        P, residual = None, float("inf")
    if residual > RICCATI_RTOL:
        P2 = riccati_doubling(a, b, Q, R)
        if P is None or riccati_residual(a, b, Q, R, P2) < residual:
            P = P2
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return P, K


def _check_keys(cfg: dict, allowed: set[str]) -> None:
    unknown = set(cfg) - allowed
    if unknown:
        raise ValueError(f"estimator: unknown field(s) {', '.join(sorted(unknown))}; "
                         f"allowed: {', '.join(sorted(allowed))}")


def design_estimator(cfg: dict | None, A: np.ndarray, B: np.ndarray, sample_period: float | None,
                     meas_std: np.ndarray, camera_rate: float | None = None) -> np.ndarray:
    """Build the estimator parameter vector ``ep``.

    Parameters
    ----------
    cfg : dict or None
        The ``estimator`` section: ``kind`` (none | finite_difference | kalman, default none),
        ``cutoff`` [Hz] (finite_difference, default 20; null: no low-pass), ``position_cutoff``
        [Hz] (finite_difference, default null: positions unfiltered), ``gain``
        (steady_state | time_varying), ``process_noise: {ball [m/s^2], plate [rad/s^2]}``,
        ``measurement_noise: {position [m], angle [rad], velocity [m/s], rate [rad/s]}``
        (default: the sensor's), ``initial_std: {velocity [m/s], rate [rad/s]}``.
    A, B : ndarray
        Linear model (1.19), (8x8) and (8x2), e.g. ``plant.linear_matrices(params, axle_order)``
        of the controller's design parameters.
    sample_period : float or None
        Controller sample period T_s [s] (required for finite_difference and kalman).
    meas_std : ndarray (8,)
        Measurement noise std per slot (``sensors.measurement_std``); inf marks a slot the
        sensor does not measure.
    camera_rate : float or None
        Camera frame rate [Hz] (None: a frame every sample).
    """
    cfg = dict(cfg or {})
    kind = cfg.pop("kind", "none")
    if kind not in KIND_CODES:
        raise ValueError(f"estimator.kind must be one of {', '.join(ESTIMATOR_KINDS)}, got {kind!r}")
    meas_std = np.asarray(meas_std, dtype=float)
    mask = np.isfinite(meas_std)
    ep = np.zeros(EP_HEADER)
    ep[EP_KIND] = KIND_CODES[kind]
    ep[EP_MASK:EP_MASK + 8] = mask
    if kind == "none":
        _check_keys(cfg, set())
        if not mask.all():
            raise ValueError("estimator.kind none needs every state measured; the sensor has no "
                             "velocity channel: use finite_difference or kalman, or set "
                             "sensors.velocity")
        return ep
    if sample_period is None or not sample_period > 0:
        raise ValueError(f"estimator.kind {kind} needs controller.sample_rate (Hz > 0)")
    ts = float(sample_period)
    ep[EP_TS] = ts
    ep[EP_CAM_RATE] = 0.0 if camera_rate is None else float(camera_rate)
    if not all(mask[i] for i in POS_SLOTS):
        raise ValueError(f"estimator.kind {kind} needs positions and angles measured")
    if kind == "finite_difference":
        _check_keys(cfg, {"cutoff", "position_cutoff"})
        for key, slot, default in (("cutoff", EP_ALPHA, DEFAULTS["cutoff"]),
                                   ("position_cutoff", EP_ALPHA_POS, None)):
            fc = cfg.get(key, default)
            if fc is not None and (isinstance(fc, bool) or not float(fc) > 0):
                raise ValueError(f"estimator.{key} must be a frequency in Hz > 0 or null, got {fc!r}")
            ep[slot] = 1.0 if fc is None else 1.0 - math.exp(-2.0 * math.pi * float(fc) * ts)
        return ep
    _check_keys(cfg, {"gain", "process_noise", "measurement_noise", "initial_std"})
    gain = cfg.get("gain", "steady_state")
    if gain not in GAIN_MODES:
        raise ValueError(f"estimator.gain must be one of {', '.join(GAIN_MODES)}, got {gain!r}")
    pn = {**DEFAULTS["process_noise"], **(cfg.get("process_noise") or {})}
    mn = cfg.get("measurement_noise") or {}
    init = {**DEFAULTS["initial_std"], **(cfg.get("initial_std") or {})}
    for name, v in [*pn.items(), *mn.items(), *init.items()]:
        if not (np.isfinite(float(v)) and float(v) >= 0):
            raise ValueError(f"estimator: {name} must be a finite number >= 0, got {v!r}")
    std = meas_std.copy()
    for key, slots in (("position", (0, 4)), ("angle", (2, 6)), ("velocity", (1, 5)),
                       ("rate", (3, 7))):
        if key in mn:
            std[list(slots)] = np.where(mask[list(slots)], float(mn[key]), np.inf)
    std = np.where(mask, np.maximum(std, DEFAULTS["min_std"]), 0.0)
    Ad, Bd = discretize_zoh(np.asarray(A, float), np.asarray(B, float), ts)
    Q = process_noise(ts, float(pn["ball"]), float(pn["plate"]))
    idx = np.flatnonzero(mask)
    C = np.eye(8)[idx]
    R = np.diag(std[idx] ** 2)
    K = np.zeros((8, 8))
    _, Km = steady_state_gain(Ad, C, Q, R)
    K[:, idx] = Km
    P0 = np.diag(np.where(mask, std ** 2, 0.0))
    for s in (1, 5):
        if not mask[s]:
            P0[s, s] = float(init["velocity"]) ** 2
    for s in (3, 7):
        if not mask[s]:
            P0[s, s] = float(init["rate"]) ** 2
    slower = camera_rate is not None and float(camera_rate) < 1.0 / ts
    ep[EP_TV] = 1.0 if (gain == "time_varying" or slower) else 0.0
    blocks = [Ad, Bd, K, Q, P0, std ** 2]
    out = [ep]
    off = EP_HEADER
    for slot, blk in zip((EP_OFF_AD, EP_OFF_BD, EP_OFF_K, EP_OFF_Q, EP_OFF_P0, EP_OFF_R), blocks):
        ep[slot] = off
        off += blk.size
        out.append(np.ascontiguousarray(blk).ravel())
    return np.concatenate(out)


def design_estimator_state(ep: np.ndarray) -> np.ndarray:
    """A zeroed estimator state ``xe`` (fill it with :func:`estimator_init`)."""
    return np.zeros(XE_SIZE)


@njit(cache=True)
def estimator_init(ep, y0, xe):
    """Initial estimate from the first measurement y0: measured slots as measured, the rest 0
    (at rest); covariance P0 for the time-varying Kalman filter."""
    for i in range(xe.shape[0]):
        xe[i] = 0.0
    for i in range(8):
        if ep[EP_MASK + i] > 0.5:
            xe[XE_X + i] = y0[i]
        xe[XE_PREV + i] = xe[XE_X + i]
    if ep[EP_KIND] == 2:
        o = int(ep[EP_OFF_P0])
        for i in range(64):
            xe[XE_P + i] = ep[o + i]


@njit(cache=True)
def _finite_difference(k, y, ep, xe):
    ts = ep[EP_TS]
    alpha = ep[EP_ALPHA]
    alpha_pos = ep[EP_ALPHA_POS]
    xe[XE_AGE] += 1.0
    new_frame = new_camera_frame(k, ts, ep[EP_CAM_RATE])
    for i in range(0, 8, 2):
        camera = i == 0 or i == 4
        if camera and not new_frame:
            continue
        dt = ts * xe[XE_AGE] if camera else ts
        pos = xe[XE_PREV + i] + alpha_pos * (y[i] - xe[XE_PREV + i])
        raw = (pos - xe[XE_PREV + i]) / dt
        xe[XE_X + i + 1] += alpha * (raw - xe[XE_X + i + 1])
        xe[XE_X + i] = pos
        xe[XE_PREV + i] = pos
    if new_frame:
        xe[XE_AGE] = 0.0


@njit(cache=True)
def _kalman(k, y, u_prev, ep, xe):
    ad = int(ep[EP_OFF_AD])
    bd = int(ep[EP_OFF_BD])
    xm = XE_PREV
    for i in range(8):  # predict
        acc = ep[bd + 2 * i] * u_prev[0] + ep[bd + 2 * i + 1] * u_prev[1]
        for j in range(8):
            acc += ep[ad + 8 * i + j] * xe[XE_X + j]
        xe[xm + i] = acc
    new_frame = new_camera_frame(k, ep[EP_TS], ep[EP_CAM_RATE])
    if ep[EP_TV] < 0.5:
        kg = int(ep[EP_OFF_K])
        for i in range(8):
            acc = xe[xm + i]
            for j in range(8):
                if ep[EP_MASK + j] > 0.5:
                    acc += ep[kg + 8 * i + j] * (y[j] - xe[xm + j])
            xe[XE_X + i] = acc
        return
    # time-varying: P- = Ad P Ad^T + Q, then update with the active slots
    T = XE_WS        # 64: Ad P, then P-
    S = XE_WS + 64   # 64: innovation covariance (m x m, Cholesky in place)
    act = XE_WS + 128
    w = XE_WS + 136
    col = XE_WS + 144
    q = int(ep[EP_OFF_Q])
    for i in range(8):
        for j in range(8):
            acc = 0.0
            for l in range(8):
                acc += ep[ad + 8 * i + l] * xe[XE_P + 8 * l + j]
            xe[S + 8 * i + j] = acc
    for i in range(8):
        for j in range(8):
            acc = ep[q + 8 * i + j]
            for l in range(8):
                acc += xe[S + 8 * i + l] * ep[ad + 8 * j + l]
            xe[T + 8 * i + j] = acc
    m = 0
    for i in range(8):
        if ep[EP_MASK + i] > 0.5 and (new_frame or not (i == 0 or i == 4)):
            xe[act + m] = i
            m += 1
    r = int(ep[EP_OFF_R])
    for a in range(m):
        ia = int(xe[act + a])
        for b in range(m):
            ib = int(xe[act + b])
            xe[S + 8 * a + b] = xe[T + 8 * ia + ib] + (ep[r + ia] if a == b else 0.0)
    for j in range(m):  # Cholesky S = L L^T (lower triangle in place)
        acc = xe[S + 8 * j + j]
        for l in range(j):
            acc -= xe[S + 8 * j + l] ** 2
        xe[S + 8 * j + j] = math.sqrt(acc)
        for i in range(j + 1, m):
            acc = xe[S + 8 * i + j]
            for l in range(j):
                acc -= xe[S + 8 * i + l] * xe[S + 8 * j + l]
            xe[S + 8 * i + j] = acc / xe[S + 8 * j + j]
    for a in range(m):
        w_a = int(xe[act + a])
        xe[w + a] = y[w_a] - xe[xm + w_a]
    _chol_solve(xe, S, w, m)
    for i in range(8):  # x = x- + P-[:, act] S^-1 r
        acc = xe[xm + i]
        for a in range(m):
            acc += xe[T + 8 * i + int(xe[act + a])] * xe[w + a]
        xe[XE_X + i] = acc
    for j in range(8):  # P = P- - P-[:, act] S^-1 P-[act, :], column by column
        for a in range(m):
            xe[col + a] = xe[T + 8 * int(xe[act + a]) + j]
        _chol_solve(xe, S, col, m)
        for i in range(8):
            acc = xe[T + 8 * i + j]
            for a in range(m):
                acc -= xe[T + 8 * i + int(xe[act + a])] * xe[col + a]
            xe[XE_P + 8 * i + j] = acc
    for i in range(8):  # keep P symmetric
        for j in range(i + 1, 8):
            s = 0.5 * (xe[XE_P + 8 * i + j] + xe[XE_P + 8 * j + i])
            xe[XE_P + 8 * i + j] = s
            xe[XE_P + 8 * j + i] = s


@njit(cache=True)
def _chol_solve(xe, S, v, m):
    """Solve L L^T z = v in place (L: lower triangle at xe[S], row stride 8; v at xe[v:v+m])."""
    for i in range(m):
        acc = xe[v + i]
        for l in range(i):
            acc -= xe[S + 8 * i + l] * xe[v + l]
        xe[v + i] = acc / xe[S + 8 * i + i]
    for i in range(m - 1, -1, -1):
        acc = xe[v + i]
        for l in range(i + 1, m):
            acc -= xe[S + 8 * l + i] * xe[v + l]
        xe[v + i] = acc / xe[S + 8 * i + i]


@njit(cache=True)
def estimate(k, y, u_prev, ep, xe, xhat):
    """Estimate the state at sample k from measurement y (8) and the torques u_prev (2) [N m]
    held over the previous interval; writes xhat (8, state order)."""
    kind = ep[EP_KIND]
    if kind == 0:
        for i in range(8):
            xhat[i] = y[i]
        return
    if k > 0:
        if kind == 1:
            _finite_difference(k, y, ep, xe)
        else:
            _kalman(k, y, u_prev, ep, xe)
    for i in range(8):
        xhat[i] = xe[XE_X + i]


@njit(cache=True)
def estimate_from_start(k, y, u_prev, ep, xe, xhat):
    """The loop's estimator slot: :func:`estimator_init` from the first measurement at k = 0,
    then :func:`estimate`."""
    if k == 0:
        estimator_init(ep, y, xe)
    estimate(k, y, u_prev, ep, xe, xhat)
