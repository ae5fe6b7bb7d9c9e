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

Re-planned recovery (``controller.recovery: replan``, or ``resmooth``, which this controller
runs as ``replan``): whenever the error e = |e_p + h_e e_v| of the state it sees (position error
extrapolated h_e = ``recovery_horizon`` ahead by the velocity error, both axes) against the
reference it follows exceeds ``recovery_threshold``, the law plans a way back: the design
model (the coupled (1.1), or (1.20) for a linear design) driven from that state over
``mpc.replan_horizon`` (RK4, one step of h per phase)
by the same MPC around the orbit with the gentler ``mpc.replan_q_*`` weights (their own
periodic Riccati solution and QP tables) and the box |T| <= T_max (1 - ``mpc.replan_reserve``).
The plan is a trajectory of the design model, so it is dynamically consistent, and within the
torque box by construction; the MPC then tracks it (its states and held torques, the QP's
bounds from its torques) as it tracks the orbit, and the orbit takes over at its end. The plan
is built as it is needed, so no sample pays for all of it (:func:`_plan_extend`): enough for the
MPC's horizon at the sample that starts it, then ``REPLAN_CHUNK`` steps more at each call.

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
from ballplate_cli.control.orbit_mpc.settings import MAX_DELAY, MpcSettings, mpc_phases
from ballplate_cli.model.params import randomize_params
from ballplate_cli.model.plant import (
    AXLE_CODES,
    WS_SIZE,
    coupled_rhs_ws,
    inverse_torques,
    linear_matrices,
    rhs,
)

# head of cp
_M, _N, _H, _TMAX, _O_ORB, _O_TR, _N_TR, _TAU, _O_HQ, _O_G, _O_KV, _O_WS, _MAXIT, _DELAY, _TS, \
    _O_PP, _MODEL, _AXLE = range(18)
_X0 = 18
# re-planned recovery: the planning MPC's H, G, Kv; on/off; threshold [m]; h_e [s]; plan
# points; plan region; torque bound of the plan [N m]; its rows; the linear design model's A, B
_O_HR, _O_GR, _O_KVR, _REPLAN, _R_THR, _R_HZ, _NPLAN, _O_PLAN, _R_UMAX, _O_PROWS, _O_LIN = \
    range(26, 37)
#: Floats in the head of ``cp``.
HEAD = 37
#: Plan steps a call of the law adds to a plan being built (after the first call's horizon).
REPLAN_CHUNK = 4

#: Workspace (at cp[cp[_O_WS]:]): names -> offset, with n = 2N.
WS_LAYOUT = ("k_prev", "valid", "solves", "iterations", "max_iterations", "cap_hits",
             "constrained", "replans")
_W_KPREV, _W_VALID, _W_SOLVES, _W_ITER, _W_MAXIT, _W_CAP, _W_CONSTR, _W_REPLANS = range(8)
_W_V = 8

#: The planned recovery (at cp[cp[_O_PLAN]:], after the workspace): active, start time t_0 [s],
#: points, points built so far, the planning QP's warm start v and active set (2N each), then
#: from cp[_O_PROWS] per point t_0 + j h its state (8) and the torque held until the next point
#: (2) [N m].
_P_ACTIVE, _P_T0, _P_N, _P_BUILT = range(4)
_P_V = 4
PLAN_ROW = 10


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


def design(inputs: DesignInputs) -> Design:
    """The offline design of the module docstring; :class:`DesignFailed` when planning fails."""
    s = _settings(inputs)
    spec = inputs.setpoint_spec
    if spec.get("kind") != "rose":
        raise ValueError(f"controller.kind orbit_mpc needs a rose setpoint, got setpoint.kind "
                         f"{spec.get('kind')!r}")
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
        tr = solve_transition(td.replace(margin=float(tm)), orbit, x0)
        if tr.ok:
            tr_table = reference_table(tr)
            transition = "planned"
    tables = build_tables(table, s, inputs.params, inputs.axle_order, model, inputs.sample_rate)
    replan = replan_design(s, inputs.extra, tables, model, inputs.params, inputs.axle_order)
    delay = int(inputs.extra.get("delay", 0) or 0)
    if delay > MAX_DELAY:
        raise ValueError(f"orbit_mpc compensates at most {MAX_DELAY} samples of delay, got {delay}")
    ts = 1.0 / float(inputs.sample_rate) if inputs.sample_rate else 0.0
    cp = pack(tables, table, tr_table, float(inputs.params.torque_max),
              float(inputs.extra.get("tau", 1.0)), x0, s.max_iter, delay if ts > 0 else 0, ts,
              inputs.params.vector(), model, inputs.axle_order, replan)
    mu = tables["floquet"]
    info = {"model": model, "transition": transition, "tuning": tuning, **noise, **robust,
            "margin": td.margin, "transition_margin": s.transition_margin,
            "q_position": s.q_position, "q_velocity": s.q_velocity,
            "n_intervals": td.n_intervals, "step": tables["h"], "phases": tables["M"],
            "horizon": s.horizon, "riccati_sweeps": tables["sweeps"],
            "floquet_max": float(np.max(np.abs(mu))),
            "objective": float(getattr(orbit, "objective", np.nan)),
            "solve_time": float(getattr(orbit, "solve_time", 0.0))}
    if replan is not None:
        info.update({"recovery": "replan", "replan_horizon": (replan["points"] - 1) * tables["h"],
                     "replan_threshold": replan["threshold"]})
    return Design(cp=cp, source="periodic riccati", info=info)


def replan_design(s: MpcSettings, extra: dict, tables: dict, model: str, params, axle_order: str):
    """What the re-planned recovery needs in ``cp`` (module docstring), or None when the run's
    recovery law is not ``replan``: the planning MPC's ``H``, ``G``, ``Kv`` (:func:`.qp.condense`
    of the ``replan_q_*`` weights' periodic Riccati solution on the orbit's linearisation), the
    trigger's ``threshold`` [m] and ``horizon`` h_e [s], the plan's ``points``, its torque
    bound ``umax`` [N m] and, for the linear design model, its ``AB`` (A (8 x 8), B (8 x 2),
    row-major) that the plan is integrated with."""
    if extra.get("recovery", "none") != "replan":
        return None
    sr = s.model_copy(update={"q_position": s.replan_q_position,
                              "q_velocity": s.replan_q_velocity})
    qp = condensed_tables(tables["orbit"], sr, tables["N"])
    points = int(math.ceil(s.replan_horizon / tables["h"] - 1e-9)) + 1
    AB = None
    if model == "linear":
        A, B = linear_matrices(params, axle_order)
        AB = np.concatenate([A.ravel(), B.ravel()])
    torque_max = float(params.torque_max)
    return {"H": qp["H"], "G": qp["G"], "Kv": qp["Kv"], "AB": AB,
            "threshold": float(extra["recovery_threshold"]),
            "horizon": float(extra["recovery_horizon"]), "points": points,
            "umax": torque_max * (1.0 - min(float(s.replan_reserve), float(s.margin)))}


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
    M = mpc_phases(period, s, sample_rate)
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
    M = mpc_phases(period, s, sample_rate)
    N = int(s.horizon)
    om = discretise_orbit(orbit_table, M, params, axle_order, model)
    qp = condensed_tables(om, s, N)
    ric = qp["riccati"]
    return {"h": om.h, "M": M, "N": N, "orbit": om, "sweeps": ric.sweeps,
            "floquet": floquet_multipliers(om, ric.K), **qp}


def condensed_tables(om, s: MpcSettings, N: int) -> dict:
    """``Q``, ``R`` (:func:`weights`), ``riccati`` (:func:`.periodic.periodic_riccati`) and the
    condensed QP's ``H``, ``G``, ``Kv`` of every phase (:func:`.qp.condense`) of the orbit model
    ``om`` with the weights of ``s`` and horizon N."""
    Q, R = weights(s, om.h)
    ric = periodic_riccati(om, Q, R)
    M, n = om.phases, 2 * N
    H = np.empty((M, n, n))
    G = np.empty((M, n, 8))
    Kv = np.empty((M, n, 8))
    condense(np.ascontiguousarray(om.Ad), np.ascontiguousarray(om.Bd), Q, R, ric.P, N, H, G, Kv)
    return {"Q": Q, "R": R, "riccati": ric, "H": H, "G": G, "Kv": Kv}


def pack(tables: dict, orbit_table, tr_table, torque_max: float, tau: float, x0, max_iter: int,
         delay: int, ts: float, pvec, model: str, axle_order: str,
         replan: dict | None = None) -> np.ndarray:
    """The flat ``cp`` of the module docstring (``replan``: :func:`replan_design`)."""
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
    parts = [tables["H"].ravel(), tables["G"].ravel(), tables["Kv"].ravel()]
    ws = np.zeros(_ws_size(n))
    if replan is not None:
        for key, off in (("H", _O_HR), ("G", _O_GR), ("Kv", _O_KVR), ("AB", _O_LIN)):
            if replan[key] is not None:
                head[off] = o
                o += replan[key].size
                parts.append(replan[key].ravel())
        head[_REPLAN] = 1.0
        head[_R_THR], head[_R_HZ], head[_R_UMAX] = replan["threshold"], replan["horizon"], replan["umax"]
        head[_NPLAN] = replan["points"]
        head[_O_PLAN] = o + ws.size
        head[_O_PROWS] = o + ws.size + _P_V + 2 * n
        ws = np.zeros(ws.size + _P_V + 2 * n + PLAN_ROW * replan["points"])
    head[_O_WS] = o
    head[_M], head[_N], head[_H], head[_TMAX] = M, N, tables["h"], torque_max
    head[_TAU], head[_MAXIT], head[_DELAY], head[_TS] = tau, max_iter, delay, ts
    head[_MODEL] = 0.0 if model == "coupled" else 1.0
    head[_AXLE] = AXLE_CODES[axle_order]
    head[_X0:_X0 + 8] = x0
    cp = np.concatenate([head, pvec, orbit_table, tr_table, *parts, ws])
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
            _rk4_step(cp, xp, u, hs, p, axle, xp, k1, k2, k3, k4, tmp, ws_rhs)
    return t + d * ts


@njit(cache=True)
def _rk4_step(cp, x, u, hs, p, axle, out, k1, k2, k3, k4, tmp, ws):
    """out = the design model's state (:func:`_design_rhs`) hs [s] after x under the torques u
    held over the step (classic RK4; ``out`` may be ``x``)."""
    _design_rhs(cp, x, u, p, axle, k1, ws)
    for j in range(8):
        tmp[j] = x[j] + 0.5 * hs * k1[j]
    _design_rhs(cp, tmp, u, p, axle, k2, ws)
    for j in range(8):
        tmp[j] = x[j] + 0.5 * hs * k2[j]
    _design_rhs(cp, tmp, u, p, axle, k3, ws)
    for j in range(8):
        tmp[j] = x[j] + hs * k3[j]
    _design_rhs(cp, tmp, u, p, axle, k4, ws)
    for j in range(8):
        out[j] = x[j] + hs / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@njit(cache=True)
def _phase_qp(cp, oH, oG, oK, dx, lo, hi, shift, g, vu, v, act, max_iter, L, idx, b, cand):
    """v = the solution of one phase's box QP (:mod:`.qp`; its H, G and Kv at cp[oH], cp[oG],
    cp[oK]) at the deviation dx: the unconstrained Kv dx when it lies in [lo, hi], else
    :func:`.qp.box_qp` warm-started from v and act shifted by ``shift`` steps (N or more: from
    zero). Returns (active-set iterations, negative at the cap; 0 when unconstrained, in the
    box)."""
    n = g.shape[0]
    inside = True
    for a in range(n):
        sg = 0.0
        sk = 0.0
        for j in range(8):
            sg += cp[oG + 8 * a + j] * dx[j]
            sk += cp[oK + 8 * a + j] * dx[j]
        g[a] = sg
        vu[a] = sk
        if sk < lo[a] or sk > hi[a]:
            inside = False
    if inside:
        for a in range(n):
            v[a] = vu[a]
            act[a] = 0.0
        return 0, True
    if 2 * shift >= n:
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
    Hk = cp[oH:oH + n * n].reshape((n, n))
    return box_qp(Hk, g, lo, hi, v, act, max_iter, L, idx, b, cand), False


@njit(cache=True)
def _on_plan(t, cp):
    """True while a planned recovery is active and t lies on its built part."""
    if cp[_REPLAN] <= 0.0:
        return False
    o = int(cp[_O_PLAN])
    sj = (t - cp[o + _P_T0]) / cp[_H]
    return cp[o + _P_ACTIVE] > 0.0 and sj >= 0.0 and sj < cp[o + _P_BUILT] - 1.0


@njit(cache=True)
def _reference(t, cp, plan, orb, tr, tau, x0, xr, ur):
    """xr (8), ur (2) = what the law follows at t: with ``plan`` True the planned recovery while
    one is active and t lies on its built part (cubic Hermite positions and angles with their
    rates, linear rates, the held torque), else the orbit with its transition
    (:func:`reference_signal`)."""
    if plan and _on_plan(t, cp):
        h = cp[_H]
        sj = (t - cp[int(cp[_O_PLAN]) + _P_T0]) / h
        j = int(sj)
        f = sj - j
        a = int(cp[_O_PROWS]) + PLAN_ROW * j
        b = a + PLAN_ROW
        h00 = (1.0 + 2.0 * f) * (1.0 - f) ** 2
        h10 = f * (1.0 - f) ** 2
        h01 = f * f * (3.0 - 2.0 * f)
        h11 = f * f * (f - 1.0)
        for c in range(0, 8, 2):
            xr[c] = (h00 * cp[a + c] + h10 * h * cp[a + c + 1] + h01 * cp[b + c]
                     + h11 * h * cp[b + c + 1])
            xr[c + 1] = (1.0 - f) * cp[a + c + 1] + f * cp[b + c + 1]
        ur[0] = cp[a + 8]
        ur[1] = cp[a + 9]
        return
    reference_signal(t, orb, tr, tau, x0, xr, ur)


@njit(cache=True)
def _plan_start(cp, te, xs):
    """Start a plan at te [s] from the state xs (module docstring)."""
    o = int(cp[_O_PLAN])
    n = 2 * int(cp[_N])
    for a in range(2 * n):
        cp[o + _P_V + a] = 0.0
    r = int(cp[_O_PROWS])
    for j in range(8):
        cp[r + j] = xs[j]
    cp[o + _P_T0] = te
    cp[o + _P_N] = cp[_NPLAN]
    cp[o + _P_BUILT] = 1.0
    cp[o + _P_ACTIVE] = 1.0


@njit(cache=True)
def _design_rhs(cp, x, u, p, axle, out, ws):
    """dx/dt of the design model at (x, u): the coupled model (1.1), or the linear (1.20) when
    the controller is designed on it (its A, B at cp[_O_LIN])."""
    if cp[_MODEL] == 0.0:
        coupled_rhs_ws(x, u, p, axle, out, ws)
        return
    o = int(cp[_O_LIN])
    for i in range(8):
        acc = 0.0
        for j in range(8):
            acc += cp[o + 8 * i + j] * x[j]
        out[i] = acc + cp[o + 64 + 2 * i] * u[0] + cp[o + 65 + 2 * i] * u[1]


@njit(cache=True)
def _plan_extend(cp, steps, orb, tr, tau, x0, xr, ur, lo, hi, g, vu, L, idx, b, cand, k1, k2, k3,
                 k4, tmp, ws_rhs):
    """Add up to ``steps`` points to the plan being built: at each built point x_j (time
    t_j = t_0 + j h) the planning MPC's torque (the box QP of phase k(t_j) with the
    ``replan_q_*`` tables around the orbit, bounds from the orbit's torque held over each step
    and the plan's bound, warm-started), held over h while RK4 integrates the design model to
    x_{j+1}. A plan whose state stops being finite ends there."""
    o = int(cp[_O_PLAN])
    if cp[o + _P_ACTIVE] <= 0.0:
        return
    M = int(cp[_M])
    N = int(cp[_N])
    n = 2 * N
    h = cp[_H]
    umax = cp[_R_UMAX]
    p = cp[int(cp[_O_PP]):int(cp[_O_ORB])]
    axle = int(cp[_AXLE])
    v = cp[o + _P_V:o + _P_V + n]
    act = cp[o + _P_V + n:o + _P_V + 2 * n]
    rows = int(cp[_O_PROWS])
    t0 = cp[o + _P_T0]
    npts = int(cp[o + _P_N])
    for _ in range(steps):
        j = int(cp[o + _P_BUILT]) - 1  # the last built point: its torque, then the next point
        if j >= npts - 1:
            return
        a = rows + PLAN_ROW * j
        tj = t0 + j * h
        for i in range(N - 1, -1, -1):
            _held_torque(tj + i * h, h, cp, False, orb, tr, tau, x0, xr, ur, tmp)
            lo[2 * i] = -umax - ur[0]
            hi[2 * i] = umax - ur[0]
            lo[2 * i + 1] = -umax - ur[1]
            hi[2 * i + 1] = umax - ur[1]
        reference_signal(tj, orb, tr, tau, x0, xr, tmp[0:2])
        for m in range(8):
            tmp[m] = cp[a + m] - xr[m]
        k = int(math.floor(tj / h + 0.5)) % M
        # warm start: the previous step's solution, shifted by one step
        _phase_qp(cp, int(cp[_O_HR]) + k * n * n, int(cp[_O_GR]) + k * n * 8,
                  int(cp[_O_KVR]) + k * n * 8, tmp, lo, hi, 1, g, vu, v, act, int(cp[_MAXIT]),
                  L, idx, b, cand)
        for i in range(2):
            cp[a + 8 + i] = min(umax, max(-umax, ur[i] + v[i]))
        x = cp[a:a + 8]
        u = cp[a + 8:a + 10]
        nxt = cp[a + PLAN_ROW:a + PLAN_ROW + 8]
        _rk4_step(cp, x, u, h, p, axle, nxt, k1, k2, k3, k4, tmp, ws_rhs)
        for m in range(8):
            if not math.isfinite(nxt[m]):
                cp[o + _P_N] = j + 1  # the plan ends at its last finite point
                return
        # the torque held after the last point is the one before it (the orbit follows)
        nxt_u = cp[a + PLAN_ROW + 8:a + PLAN_ROW + 10]
        nxt_u[0] = u[0]
        nxt_u[1] = u[1]
        cp[o + _P_BUILT] = j + 2


@njit(cache=True)
def _held_torque(t, span, cp, plan, orb, tr, tau, x0, xr, ur, tmp):
    """ur = the mean of the followed torque (:func:`_reference`; ``plan`` False: the orbit's)
    over [t, t + span] (Simpson's rule; the orbit's torque is piecewise linear in t), the torque
    that holds the plant on the orbit to first order when it is held constant over the span [s]."""
    _reference(t, cp, plan, orb, tr, tau, x0, xr, tmp[0:2])
    a0, a1 = tmp[0], tmp[1]
    _reference(t + 0.5 * span, cp, plan, orb, tr, tau, x0, xr, tmp[0:2])
    b0, b1 = tmp[0], tmp[1]
    _reference(t + span, cp, plan, orb, tr, tau, x0, xr, tmp[0:2])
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

    if cp[_REPLAN] > 0.0:  # re-plan when the state has left what the law follows
        _reference(te, cp, True, orb, tr, tau, x0, xr, ur)
        hz = cp[_R_HZ]
        e0 = xr[0] - xp[0] + hz * (xr[1] - xp[1])
        e1 = xr[4] - xp[4] + hz * (xr[5] - xp[5])
        steps = REPLAN_CHUNK
        if math.sqrt(e0 * e0 + e1 * e1) > cp[_R_THR]:
            _plan_start(cp, te, xp)
            W[_W_REPLANS] += 1.0
            W[_W_VALID] = 0.0  # the warm start was the old reference's
            steps = N + 1 + REPLAN_CHUNK  # the MPC's horizon at once
        _plan_extend(cp, steps, orb, tr, tau, x0, xr, ur, lo, hi, g, vu, L, idx, b, cand, k1, k2,
                     k3, k4, tmp, ws_rhs)

    # bounds from the reference torque along the horizon: pointwise in continuous time; for a
    # sampled (held) command its mean over the hold, ts for the first move and h after
    for j in range(N - 1, -1, -1):
        if ts > 0.0:
            t_a = te if j == 0 else te + j * h
            span = ts if j == 0 else h
            _held_torque(t_a, span, cp, True, orb, tr, tau, x0, xr, ur, tmp)
        else:
            _reference(te + j * h, cp, True, orb, tr, tau, x0, xr, ur)
        for i in range(2):
            lo[2 * j + i] = -tmax - ur[i]
            hi[2 * j + i] = tmax - ur[i]
    _reference(te, cp, True, orb, tr, tau, x0, xr, tmp[0:2])
    for j in range(8):
        xp[j] -= xr[j]  # dx_0; ur is the reference torque of the first move
    k = int(math.floor(te / h + 0.5)) % M
    oH, oG, oK = int(cp[_O_HQ]), int(cp[_O_G]), int(cp[_O_KV])
    if _on_plan(te, cp):  # a planned recovery is tracked with the planning MPC's own weights
        oH, oG, oK = int(cp[_O_HR]), int(cp[_O_GR]), int(cp[_O_KVR])
    # warm start: the last solution, shifted by the phases elapsed since it
    shift = (k - int(W[_W_KPREV])) % M if W[_W_VALID] > 0.0 else N
    iters, inside = _phase_qp(cp, oH + k * n * n, oG + k * n * 8, oK + k * n * 8, xp, lo, hi,
                              shift, g, vu, v, act, int(cp[_MAXIT]), L, idx, b, cand)
    if not inside:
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
