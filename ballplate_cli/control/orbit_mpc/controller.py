"""``controller.kind: orbit_mpc``: a periodic orbit planned near the torque limit, tracked by a
linear time-varying MPC that keeps |T| <= T_max online.

Offline (:func:`design`, once per run):

1. the periodic reference of :mod:`ballplate_cli.control.optimal_tracking.solver` (the same
   Hermite-Simpson problem, same solver and cache) with a small planning margin
   (``controller.mpc.margin``, default 1 % of T_max instead of optimal_tracking's 10 %), and the
   planned transition onto it from the initial state (:mod:`.optimal_tracking.transition`);
2. the coupled model (1.1) linearised along the orbit and discretised on M = T_r / h sample
   phases (:mod:`.periodic`);
3. the periodic Riccati solution P_k, K_k of that periodic system (:mod:`.periodic`): the
   time-varying LQR and the MPC's terminal cost;
4. per phase, the condensed box-QP matrices H_k, G_k and the unconstrained solution Kv_k
   (:mod:`.qp`).

Online (:func:`law`, compiled, in the loop's controller slot), at every call (every sample of a
sampled controller, every evaluation of a continuous one):

    dx_0 = x_hat - x_ref(t'),  dV = argmin (QP) of phase k = round(t' / h) mod M,
    T = u_ref(t') + dV_0,

with t' = t + n_delay t_s when the loop delays the command (the state is then predicted to t'
with the nonlinear design model under the torques already in flight), the bounds of (QP) from
the reference torque at t' + j h, j < N, and the QP warm-started from the previous solution
(shifted by the phases elapsed). When the unconstrained solution dV = Kv_k dx_0 lies in the box
it is the answer (the periodic LQR's first move); otherwise :func:`.qp.box_qp` solves the box
QP exactly. The command never leaves [-T_max, T_max]: the QP keeps every iterate feasible.

``cp`` layout (offsets in the head, see :data:`HEAD`): the head; the plant parameter vector;
the orbit and transition tables (:func:`.optimal_tracking.table.reference_table`); H (M x 2N x
2N), G and Kv (M x 2N x 8) row-major; the workspace (warm start, scratch, statistics - the
only part the law writes, see :data:`WS_LAYOUT`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ballplate_cli.control.base import Design, DesignFailed, DesignInputs
from ballplate_cli.control.optimal_tracking.controller import DEFAULTS as PLANNER_DEFAULTS
from ballplate_cli.control.optimal_tracking.design import TrackingDesign
from ballplate_cli.control.optimal_tracking.reference_loop import reference_signal
from ballplate_cli.control.optimal_tracking.solver import solve_reference
from ballplate_cli.control.optimal_tracking.table import reference_table
from ballplate_cli.control.optimal_tracking.transition import solve_transition
from ballplate_cli.control.orbit_mpc.periodic import (
    discretise_orbit,
    floquet_multipliers,
    periodic_riccati,
)
from ballplate_cli.control.orbit_mpc.qp import box_qp, condense
from ballplate_cli.control.orbit_mpc.settings import DEFAULT_STEP, MAX_DELAY, MpcSettings
from ballplate_cli.model.params import randomize_params
from ballplate_cli.model.plant import (
    AXLE_CODES,
    WS_SIZE,
    coupled_rhs_ws,
    inverse_torques,
    rhs,
)

# head of cp
_M, _N, _H, _TMAX, _O_ORB, _O_TR, _N_TR, _TAU, _O_HQ, _O_G, _O_KV, _O_WS, _MAXIT, _DELAY, _TS, \
    _O_PP, _MODEL, _AXLE = range(18)
_X0 = 18
#: Floats in the head of ``cp``.
HEAD = 26

#: Workspace (at cp[cp[_O_WS]:]): names -> offset, with n = 2N.
WS_LAYOUT = ("k_prev", "valid", "solves", "iterations", "max_iterations", "cap_hits",
             "constrained")
_W_KPREV, _W_VALID, _W_SOLVES, _W_ITER, _W_MAXIT, _W_CAP, _W_CONSTR = range(7)
_W_V = 8


def _ws_size(n: int) -> int:
    # v, act, L (n^2), idx, b, cand, lo, hi, g, vu (n each), xr, xp, k1..k4, tmp (8 each), ur (2),
    # inflight (2 MAX_DELAY), rhs scratch (WS_SIZE)
    return _W_V + 9 * n + n * n + 7 * 8 + 2 + 2 * MAX_DELAY + WS_SIZE + 4


def _settings(inputs: DesignInputs) -> MpcSettings:
    s = inputs.settings
    if s is None:
        return MpcSettings()
    if isinstance(s, MpcSettings):
        return s
    return MpcSettings.model_validate(s)


def weights(s: MpcSettings, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Stage weights per step of h [s]: Q = h diag(q per axis, both axes), R = h r I."""
    q = [s.q_position, s.q_velocity, s.q_angle, s.q_rate]
    return np.diag(q * 2) * h, np.eye(2) * s.r * h


def mpc_step(s: MpcSettings, sample_rate: float | None) -> float:
    """The MPC step h before rounding to whole phases [s] (:class:`MpcSettings` ``step``)."""
    if s.step is not None:
        return float(s.step)
    if sample_rate:
        ts = 1.0 / float(sample_rate)
        return ts * max(1, round(DEFAULT_STEP / ts))
    return DEFAULT_STEP


def design(inputs: DesignInputs) -> Design:
    """The offline design of the module docstring; :class:`DesignFailed` when planning fails."""
    s = _settings(inputs)
    spec = inputs.setpoint_spec
    if spec.get("kind") != "rose":
        raise ValueError(f"controller.kind orbit_mpc needs a rose setpoint, got setpoint.kind "
                         f"{spec.get('kind')!r}")
    if not s.margin < 1.0:
        raise ValueError(f"controller.mpc.margin must be below 1, got {s.margin}")
    model = s.model or ("linear" if inputs.extra.get("plant_model") == "linear" else "coupled")
    period = float(spec["period"])
    td = TrackingDesign(n=int(spec["n"]), d=int(spec["d"]), r=float(spec["r"]), period=period,
                        params=inputs.params, axle_order=inputs.axle_order, model=model,
                        margin=float(s.margin), n_intervals=int(s.n_intervals),
                        torque_rate_weight=float(PLANNER_DEFAULTS["torque_rate_weight"]),
                        tol=float(PLANNER_DEFAULTS["tol"]), max_iter=int(PLANNER_DEFAULTS["max_iter"]))
    orbit = solve_reference(td)
    if not orbit.ok:
        raise DesignFailed(f"optimal reference: {orbit.message}")
    table = reference_table(orbit)
    tuning, noise = _tuning(s, inputs.extra.get("estimate_cov")), {}
    if tuning == "noise_aware":
        scale, spread = noise_aware_scale(table, s, inputs.params, inputs.axle_order, model,
                                          inputs.sample_rate, inputs.extra["estimate_cov"])
        reserve = s.noise_sigmas * spread / float(inputs.params.torque_max)
        margin = min(max(s.margin, reserve), 0.5)
        tm0 = s.margin if s.transition_margin is None else s.transition_margin
        s = s.model_copy(update={"q_position": s.q_position * scale,
                                 "q_velocity": s.q_velocity * scale, "margin": margin,
                                 "transition_margin": max(tm0, margin)})
        noise = {"weight_scale": scale, "noise_torque_std": spread, "noise_reserve": reserve}
        if margin != td.margin:
            td = td.replace(margin=float(margin))
            orbit = solve_reference(td)
            if not orbit.ok:
                raise DesignFailed(f"optimal reference: {orbit.message}")
            table = reference_table(orbit)
    robust = {}
    if s.mismatch:
        td, orbit, robust = mismatch_margin(td, orbit, s, inputs.params, inputs.axle_order, model)
        if td.margin != s.margin:
            tm0 = s.margin if s.transition_margin is None else s.transition_margin
            s = s.model_copy(update={"margin": td.margin, "transition_margin": max(tm0, td.margin)})
            table = reference_table(orbit)
    x0 = np.asarray(inputs.extra.get("x0", np.zeros(8)), dtype=float)
    tr_table = np.zeros(0)
    transition = "blend"
    if s.transition == "planned":
        tm = s.margin if s.transition_margin is None else s.transition_margin
        if not tm < 1.0:
            raise ValueError(f"controller.mpc.transition_margin must be below 1, got {tm}")
        tr = solve_transition(td.replace(margin=float(tm)), orbit, x0)
        if tr.ok:
            tr_table = reference_table(tr)
            transition = "planned"
    tables = build_tables(table, s, inputs.params, inputs.axle_order, model, inputs.sample_rate)
    delay = int(inputs.extra.get("delay", 0) or 0)
    if delay > MAX_DELAY:
        raise ValueError(f"orbit_mpc compensates at most {MAX_DELAY} samples of delay, got {delay}")
    ts = 1.0 / float(inputs.sample_rate) if inputs.sample_rate else 0.0
    cp = pack(tables, table, tr_table, float(inputs.params.torque_max),
              float(inputs.extra.get("tau", 1.0)), x0, s.max_iter, delay if ts > 0 else 0, ts,
              inputs.params.vector(), model, inputs.axle_order)
    mu = tables["floquet"]
    info = {"model": model, "transition": transition, "tuning": tuning, **noise, **robust,
            "margin": td.margin, "transition_margin": s.transition_margin,
            "q_position": s.q_position, "q_velocity": s.q_velocity,
            "n_intervals": td.n_intervals, "step": tables["h"], "phases": tables["M"],
            "horizon": s.horizon, "riccati_sweeps": tables["sweeps"],
            "floquet_max": float(np.max(np.abs(mu))),
            "objective": float(getattr(orbit, "objective", np.nan)),
            "solve_time": float(getattr(orbit, "solve_time", 0.0))}
    return Design(cp=cp, source="periodic riccati", info=info)


#: Planning margins the mismatch-aware design tries after its own, in order.
MISMATCH_MARGINS = tuple(round(0.05 * k, 2) for k in range(1, 13))
#: Seed of the mismatch-aware design's parameter draws (the same draws on every machine).
MISMATCH_SEED = 0


def needed_torque_peaks(orbit, params, draws, axle_order: str, model: str) -> np.ndarray:
    """For each drawn parameter set, the largest |axle torque| [N m] that plant needs to move
    along ``orbit`` (its states and the accelerations the design model gives them with the
    orbit's torques): the inverse dynamics of the coupled model (:func:`inverse_torques`)."""
    acc = np.array([rhs(model, x, u, params, axle_order)[[1, 3, 5, 7]]
                    for x, u in zip(orbit.state, orbit.torque)])
    return np.array([float(np.max(np.abs(inverse_torques(p, orbit.state, acc, axle_order)[:, [1, 3]])))
                     for p in draws])


def mismatch_margin(td: TrackingDesign, orbit, s: MpcSettings, params, axle_order: str, model: str):
    """(design, orbit, info) of the first planning margin, of the design's own and then
    :data:`MISMATCH_MARGINS` above it, whose orbit every one of ``s.mismatch_draws`` plants drawn
    from ``s.mismatch`` (:func:`~ballplate_cli.model.params.randomize_params`, seed
    :data:`MISMATCH_SEED`) can follow within T_max (1 - ``s.mismatch_reserve``); the largest
    margin when none fits (``mismatch_fits`` False in the info)."""
    rng = np.random.default_rng(MISMATCH_SEED)
    draws = [randomize_params(params, dict(s.mismatch), rng) for _ in range(int(s.mismatch_draws))]
    tmax = float(params.torque_max)
    limit = (1.0 - float(s.mismatch_reserve)) * tmax
    ladder = [td.margin, *(m for m in MISMATCH_MARGINS if m > td.margin)]
    for margin in ladder:
        if margin != td.margin:
            td = td.replace(margin=float(margin))
            orbit = solve_reference(td)
            if not orbit.ok:
                raise DesignFailed(f"optimal reference: {orbit.message}")
        peak = float(np.max(needed_torque_peaks(orbit, params, draws, axle_order, model)))
        if peak <= limit:
            break
    return td, orbit, {"mismatch_margin": td.margin, "mismatch_peak_torque": peak / tmax,
                       "mismatch_draws": len(draws), "mismatch_fits": bool(peak <= limit)}


def _tuning(s: MpcSettings, cov) -> str:
    """The tuning in effect (:class:`MpcSettings` ``tuning``)."""
    if s.tuning == "auto":
        return "noise_aware" if cov is not None else "fixed"
    if s.tuning == "noise_aware" and cov is None:
        raise ValueError("controller.mpc.tuning noise_aware needs a filtered state estimate "
                         "(controller.sample_rate and estimator.kind kalman)")
    return s.tuning


#: Weight scales the noise-aware design tries, largest first (half decades down to 1e-5).
WEIGHT_SCALES = tuple(10.0 ** (-k / 2) for k in range(11))


def torque_spread(K: np.ndarray, cov: np.ndarray) -> float:
    """Largest standard deviation [N m] of the feedback torque -K_k e over the phases k and both
    axes when the estimate's error e has covariance ``cov``: max sqrt(diag(K_k cov K_k'))."""
    var = np.einsum("kij,jl,kil->ki", K, np.asarray(cov, dtype=float), K)
    return float(np.sqrt(np.max(var)))


def noise_aware_scale(orbit_table: np.ndarray, s: MpcSettings, params, axle_order: str,
                      model: str, sample_rate: float | None, cov) -> tuple[float, float]:
    """(scale, spread): the largest of :data:`WEIGHT_SCALES` for which ``s.noise_sigmas`` times
    the periodic LQR's :func:`torque_spread` under ``cov`` is at most ``s.noise_budget`` T_max
    (the smallest scale when none is), with the position and velocity weights times the scale,
    and that spread [N m]."""
    period = float(orbit_table[1])
    M = max(8, int(round(period / mpc_step(s, sample_rate))))
    om = discretise_orbit(orbit_table, M, params, axle_order, model)
    budget = s.noise_budget * float(params.torque_max)
    for scale in WEIGHT_SCALES:
        sc = s.model_copy(update={"q_position": s.q_position * scale,
                                  "q_velocity": s.q_velocity * scale})
        Q, R = weights(sc, om.h)
        spread = torque_spread(periodic_riccati(om, Q, R).K, cov)
        if s.noise_sigmas * spread <= budget:
            break
    return scale, spread


def build_tables(orbit_table: np.ndarray, s: MpcSettings, params, axle_order: str, model: str,
                 sample_rate: float | None) -> dict:
    """Linearisation, periodic Riccati solution and condensed QP matrices of every phase.

    Returns a dict with ``h`` [s], ``M``, ``N``, ``orbit`` (:class:`.periodic.OrbitModel`),
    ``riccati`` (:class:`.periodic.PeriodicRiccati`), ``sweeps``, ``floquet`` (multipliers),
    ``Q``, ``R`` and ``H``, ``G``, ``Kv`` (:func:`.qp.condense`).
    """
    period = float(orbit_table[1])
    M = max(8, int(round(period / mpc_step(s, sample_rate))))
    N = int(s.horizon)
    om = discretise_orbit(orbit_table, M, params, axle_order, model)
    Q, R = weights(s, om.h)
    ric = periodic_riccati(om, Q, R)
    n = 2 * N
    H = np.empty((M, n, n))
    G = np.empty((M, n, 8))
    Kv = np.empty((M, n, 8))
    condense(np.ascontiguousarray(om.Ad), np.ascontiguousarray(om.Bd), Q, R, ric.P, N, H, G, Kv)
    return {"h": om.h, "M": M, "N": N, "orbit": om, "riccati": ric, "sweeps": ric.sweeps,
            "floquet": floquet_multipliers(om, ric.K), "Q": Q, "R": R, "H": H, "G": G, "Kv": Kv}


def pack(tables: dict, orbit_table, tr_table, torque_max: float, tau: float, x0, max_iter: int,
         delay: int, ts: float, pvec, model: str, axle_order: str) -> np.ndarray:
    """The flat ``cp`` of the module docstring."""
    M, N = tables["M"], tables["N"]
    n = 2 * N
    head = np.zeros(HEAD)
    o = HEAD
    head[_O_PP] = o
    o += pvec.size
    head[_O_ORB] = o
    o += orbit_table.size
    head[_O_TR] = o
    head[_N_TR] = tr_table.size
    o += tr_table.size
    head[_O_HQ] = o
    o += M * n * n
    head[_O_G] = o
    o += M * n * 8
    head[_O_KV] = o
    o += M * n * 8
    head[_O_WS] = o
    head[_M], head[_N], head[_H], head[_TMAX] = M, N, tables["h"], torque_max
    head[_TAU], head[_MAXIT], head[_DELAY], head[_TS] = tau, max_iter, delay, ts
    head[_MODEL] = 0.0 if model == "coupled" else 1.0
    head[_AXLE] = AXLE_CODES[axle_order]
    head[_X0:_X0 + 8] = x0
    cp = np.concatenate([head, pvec, orbit_table, tr_table, tables["H"].ravel(),
                         tables["G"].ravel(), tables["Kv"].ravel(), np.zeros(_ws_size(n))])
    return np.ascontiguousarray(cp, dtype=np.float64)


def workspace_stats(cp: np.ndarray) -> dict:
    """The law's counters in ``cp`` after a run: QP calls (``solves``), active-set
    ``iterations`` in total, the most in one call, calls that hit the cap and calls whose
    unconstrained solution left the box (``constrained``)."""
    w = int(cp[_O_WS])
    return {name: float(cp[w + i]) for i, name in enumerate(WS_LAYOUT) if i >= 2}


def reset_workspace(cp: np.ndarray) -> None:
    """Forget the warm start and zero the counters (a fresh run on the same ``cp``)."""
    cp[int(cp[_O_WS]):] = 0.0


@njit(cache=True)
def _predict(cp, t, z, ts, d, inflight, xp, k1, k2, k3, k4, tmp, ws_rhs):
    """xp = the design model's state d samples of t_s after t from z, under the in-flight
    torques (RK4, two steps per sample); returns t + d t_s."""
    o_pp = int(cp[_O_PP])
    p = cp[o_pp:int(cp[_O_ORB])]
    axle = int(cp[_AXLE])
    for j in range(8):
        xp[j] = z[j]
    u = inflight[0:2]
    hs = 0.5 * ts
    for m in range(d):
        u = inflight[2 * m:2 * m + 2]
        for _ in range(2):
            coupled_rhs_ws(xp, u, p, axle, k1, ws_rhs)
            for j in range(8):
                tmp[j] = xp[j] + 0.5 * hs * k1[j]
            coupled_rhs_ws(tmp, u, p, axle, k2, ws_rhs)
            for j in range(8):
                tmp[j] = xp[j] + 0.5 * hs * k2[j]
            coupled_rhs_ws(tmp, u, p, axle, k3, ws_rhs)
            for j in range(8):
                tmp[j] = xp[j] + hs * k3[j]
            coupled_rhs_ws(tmp, u, p, axle, k4, ws_rhs)
            for j in range(8):
                xp[j] += hs / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return t + d * ts


@njit(cache=True)
def _held_torque(t, span, orb, tr, tau, x0, xr, ur, tmp):
    """ur = the mean of the reference torque over [t, t + span] (Simpson's rule; the reference
    torque is piecewise linear in t), the torque that holds the plant on the orbit to first order
    when it is held constant over the span [s]."""
    reference_signal(t, orb, tr, tau, x0, xr, tmp[0:2])
    a0, a1 = tmp[0], tmp[1]
    reference_signal(t + 0.5 * span, orb, tr, tau, x0, xr, tmp[0:2])
    b0, b1 = tmp[0], tmp[1]
    reference_signal(t + span, orb, tr, tau, x0, xr, tmp[0:2])
    ur[0] = (a0 + 4.0 * b0 + tmp[0]) / 6.0
    ur[1] = (a1 + 4.0 * b1 + tmp[1]) / 6.0


@njit(cache=True)
def command(t, z, cp, u, aux):
    """The MPC command of the module docstring: u[0:2] [N m], aux = [u_ref (2), dV_0 (2), 0, 0].

    Returns the active-set iterations of this call (0 when the unconstrained solution was in
    the box; negative when the cap was hit)."""
    M = int(cp[_M])
    N = int(cp[_N])
    n = 2 * N
    h = cp[_H]
    tmax = cp[_TMAX]
    orb = cp[int(cp[_O_ORB]):int(cp[_O_TR])]
    o_tr = int(cp[_O_TR])
    tr = cp[o_tr:o_tr + int(cp[_N_TR])]
    tau = cp[_TAU]
    x0 = cp[_X0:_X0 + 8]
    o = int(cp[_O_WS])
    W = cp[o:]
    p = _W_V
    v = W[p:p + n]
    p += n
    act = W[p:p + n]
    p += n
    L = W[p:p + n * n]
    p += n * n
    idx = W[p:p + n]
    p += n
    b = W[p:p + n]
    p += n
    cand = W[p:p + n]
    p += n
    lo = W[p:p + n]
    p += n
    hi = W[p:p + n]
    p += n
    g = W[p:p + n]
    p += n
    vu = W[p:p + n]
    p += n
    xr = W[p:p + 8]
    p += 8
    xp = W[p:p + 8]
    p += 8
    k1 = W[p:p + 8]
    p += 8
    k2 = W[p:p + 8]
    p += 8
    k3 = W[p:p + 8]
    p += 8
    k4 = W[p:p + 8]
    p += 8
    tmp = W[p:p + 8]
    p += 8
    ur = W[p:p + 2]
    p += 2
    inflight = W[p:p + 2 * MAX_DELAY]
    p += 2 * MAX_DELAY
    ws_rhs = W[p:p + WS_SIZE]

    d = int(cp[_DELAY])
    ts = cp[_TS]
    if d > 0 and ts > 0.0:
        if t < 0.5 * ts:  # the first sample of a run: nothing in flight yet (the loop holds 0)
            for j in range(2 * d):
                inflight[j] = 0.0
        if cp[_MODEL] == 0.0:
            te = _predict(cp, t, z, ts, d, inflight, xp, k1, k2, k3, k4, tmp, ws_rhs)
        else:
            te = t + d * ts
            for j in range(8):
                xp[j] = z[j]
    else:
        te = t
        for j in range(8):
            xp[j] = z[j]

    # bounds from the reference torque along the horizon: pointwise in continuous time; for a
    # sampled (held) command its mean over the hold, ts for the first move and h after
    for j in range(N - 1, -1, -1):
        if ts > 0.0:
            t_a = te if j == 0 else te + j * h
            span = ts if j == 0 else h
            _held_torque(t_a, span, orb, tr, tau, x0, xr, ur, tmp)
        else:
            reference_signal(te + j * h, orb, tr, tau, x0, xr, ur)
        for i in range(2):
            lo[2 * j + i] = -tmax - ur[i]
            hi[2 * j + i] = tmax - ur[i]
    reference_signal(te, orb, tr, tau, x0, xr, tmp[0:2])
    for j in range(8):
        xp[j] -= xr[j]  # dx_0; ur is the reference torque of the first move
    k = int(math.floor(te / h + 0.5)) % M
    oH = int(cp[_O_HQ]) + k * n * n
    Hk = cp[oH:oH + n * n].reshape((n, n))
    oG = int(cp[_O_G]) + k * n * 8
    oK = int(cp[_O_KV]) + k * n * 8
    inside = True
    for a in range(n):
        sg = 0.0
        sk = 0.0
        for j in range(8):
            sg += cp[oG + 8 * a + j] * xp[j]
            sk += cp[oK + 8 * a + j] * xp[j]
        g[a] = sg
        vu[a] = sk
        if sk < lo[a] or sk > hi[a]:
            inside = False
    iters = 0
    if inside:
        for a in range(n):
            v[a] = vu[a]
            act[a] = 0.0
    else:
        if W[_W_VALID] > 0.0:
            shift = (k - int(W[_W_KPREV])) % M
        else:
            shift = N
        if shift >= N:
            for a in range(n):
                v[a] = 0.0
                act[a] = 0.0
        elif shift > 0:
            for a in range(n - 2 * shift):
                v[a] = v[a + 2 * shift]
                act[a] = act[a + 2 * shift]
            for a in range(n - 2 * shift, n):
                v[a] = 0.0
                act[a] = 0.0
        iters = box_qp(Hk, g, lo, hi, v, act, int(cp[_MAXIT]), L, idx, b, cand)
        W[_W_CONSTR] += 1.0
        if iters < 0:
            W[_W_CAP] += 1.0
    W[_W_KPREV] = k
    W[_W_VALID] = 1.0
    W[_W_SOLVES] += 1.0
    W[_W_ITER] += abs(iters)
    if abs(iters) > W[_W_MAXIT]:
        W[_W_MAXIT] = abs(iters)
    for i in range(2):
        c = ur[i] + v[i]
        if c > tmax:
            c = tmax
        elif c < -tmax:
            c = -tmax
        u[i] = c
        aux[i] = ur[i]
        aux[2 + i] = c - ur[i]
        aux[4 + i] = 0.0
    if d > 0 and ts > 0.0:
        for j in range(2 * (d - 1)):
            inflight[j] = inflight[j + 2]
        inflight[2 * (d - 1)] = u[0]
        inflight[2 * (d - 1) + 1] = u[1]
    return iters


@njit(cache=True)
def law(t, z, ref, cp, u, aux, ws):
    """The loop's controller slot: :func:`command` (``ref`` is not used: the MPC tracks its
    own planned orbit)."""
    command(t, z, cp, u, aux)


@njit(cache=True)
def state_rate(t, z, ref, cp, dz):
    """No controller states."""
    dz[8] = 0.0
    dz[9] = 0.0
