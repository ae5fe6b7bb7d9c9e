"""Closed-loop simulation: a controller against one plant model, compiled end to end.

The whole loop - setpoint lookup, control law, saturation, plant right-hand side and the
fixed-step integrator - runs in one numba-compiled kernel (:func:`run_kernel`); there is no
Python callback per step. The setpoint vector is evaluated beforehand on the half-step grid
(exactly, from its exponential-sum form), so an RK4 stage at t + dt/2 reads it directly.

:func:`simulate_reference` integrates the same closed loop with ``scipy.integrate.solve_ivp``
at tight tolerances; the tests use it as the reference the compiled kernel must agree with.

Failure is classified, not raised: ``diverged`` (non-finite state, a plate angle beyond 90
degrees, or rates beyond 1e3), ``off_plate`` (|x| or |y| beyond the plate half-width, when
``plate_edge`` is on) and ``solver_failed`` (the reference integrator gave up).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from ballplate_cli.loop.scenario import Scenario
from ballplate_cli.loop.trajectory import Trajectory
from ballplate_cli.model.plant import (
    WS_SIZE,
    ball_global,
    decoupled_axis1,
    decoupled_axis2,
    plant_rhs_ws,
    sliding_terms_axis1,
    sliding_terms_axis2,
)

METHODS = {"euler": 0, "rk2": 1, "rk4": 2, "dopri5": 3}
STATUS_NAMES = ("stable", "diverged", "off_plate", "solver_failed")
N_EXT = 10  # 8 plant states + 2 error integrators


@njit(cache=True)
def _sliding_axis(i, z, tab, p, axle, smc, glob, ws):
    """SISO sliding-mode law (3.20)-(3.32) for axis i; returns (T_hat, T_tilde, s)."""
    lam = smc[0]
    k_bl = smc[1]
    bl_sat = smc[2]
    measure_global = smc[3] > 0.5
    pi_ = 4 * i
    pos, vel, ang, rate = z[pi_], z[pi_ + 1], z[pi_ + 2], z[pi_ + 3]
    terms = ws[0:5]
    if i == 0:
        sliding_terms_axis1(pos, vel, ang, rate, lam, p, terms)
    else:
        sliding_terms_axis2(pos, vel, ang, rate, lam, p, terms)
    if measure_global:
        y_out = glob[i]
        y_rate = glob[2 + i]
    else:
        y_out = terms[3]
        y_rate = terms[4]
    ys, ys_d, ys_dd = tab[i, 0], tab[i, 1], tab[i, 2]
    s = (ys_d - y_rate) + lam * (ys - y_out)
    f = ws[5:7]
    g1 = ws[7:9]
    if i == 0:
        decoupled_axis1(pos, vel, ang, rate, 0.0, p, f)
        decoupled_axis1(pos, vel, ang, rate, 1.0, p, g1)
    else:
        decoupled_axis2(pos, vel, ang, rate, 0.0, p, f)
        decoupled_axis2(pos, vel, ang, rate, 1.0, p, g1)
    g0 = g1[0] - f[0]
    gb = g1[1] - f[1]
    Pg = terms[0] * g0 + terms[1] * gb
    Pf = terms[0] * f[0] + terms[1] * f[1]
    t_hat = -(ys_dd + lam * ys_d + terms[2] + Pf) / Pg
    ks = k_bl * s
    if ks > bl_sat:
        ks = bl_sat
    elif ks < -bl_sat:
        ks = -bl_sat
    t_tilde = -ks / Pg
    return t_hat, t_tilde, s


@njit(cache=True)
def control_ws(kind, z, tab, p, axle, K, smc, tmax, u, cmd, ff, fb, sv, ws):
    """Evaluate the control law at extended state z (10) with setpoint components tab (2, 6).

    ``ws`` is scratch space of ``CTRL_WS`` floats.
    """
    glob = ws[0:4]
    if kind == 1:
        ball_global(z, p, axle, glob)
    for i in range(2):
        pi_ = 4 * i
        e_p = tab[i, 0] - z[pi_]
        e_v = tab[i, 1] - z[pi_ + 1]
        if kind == 0:  # integral (3.10)
            t = -(K[i, 0] * z[8 + i] + K[i, 1] * e_p + K[i, 2] * e_v + K[i, 3] * z[pi_ + 2] + K[i, 4] * z[pi_ + 3])
            ff[i] = 0.0
            fb[i] = t
            sv[i] = 0.0
        elif kind == 1:  # sliding mode (3.30)
            t_hat, t_tilde, s = _sliding_axis(i, z, tab, p, axle, smc, glob, ws[4:13])
            t = t_hat + t_tilde
            ff[i] = t_hat
            fb[i] = t_tilde
            sv[i] = s
        else:  # feedforward (3.51) / feedforward_off (3.59)
            e_a = tab[i, 3] - z[pi_ + 2]
            e_r = tab[i, 4] - z[pi_ + 3]
            kv = K[i, 0] * z[8 + i] + K[i, 1] * e_p + K[i, 2] * e_v + K[i, 3] * e_a + K[i, 4] * e_r
            t_hat = tab[i, 5] if kind == 2 else 0.0
            t = t_hat + kv
            ff[i] = t_hat
            fb[i] = -kv
            sv[i] = 0.0
        cmd[i] = t
        if t > tmax:
            t = tmax
        elif t < -tmax:
            t = -tmax
        u[i] = t


CTRL_WS = 13
KERNEL_WS = WS_SIZE + CTRL_WS + 10


@njit(cache=True)
def control(kind, z, tab, p, axle, K, smc, tmax, u, cmd, ff, fb, sv):
    """Allocating convenience form of :func:`control_ws`."""
    control_ws(kind, z, tab, p, axle, K, smc, tmax, u, cmd, ff, fb, sv, np.empty(CTRL_WS))


@njit(cache=True)
def _deriv(model, z, u, tab, p, axle, A, B, dz, ws):
    plant_rhs_ws(model, z, u, p, axle, A, B, dz, ws)  # reads z[0:8], writes dz[0:8]; no views
    dz[8] = tab[0, 0] - z[0]
    dz[9] = tab[1, 0] - z[4]


@njit(cache=True)
def _closed_loop_ws(model, kind, z, tab, p, axle, A, B, K, smc, tmax, dz, ws):
    """Closed-loop derivative dz/dt; ``ws`` is scratch of ``KERNEL_WS`` floats."""
    buf = ws[WS_SIZE + CTRL_WS:WS_SIZE + CTRL_WS + 10]
    u = buf[0:2]
    control_ws(kind, z, tab, p, axle, K, smc, tmax, u, buf[2:4], buf[4:6], buf[6:8], buf[8:10],
               ws[WS_SIZE:WS_SIZE + CTRL_WS])
    _deriv(model, z, u, tab, p, axle, A, B, dz, ws)


@njit(cache=True)
def _closed_loop(model, kind, z, tab, p, axle, A, B, K, smc, tmax, dz):
    _closed_loop_ws(model, kind, z, tab, p, axle, A, B, K, smc, tmax, dz, np.empty(KERNEL_WS))


@njit(cache=True)
def _stage(model, kind, z, tab, p, axle, A, B, K, smc, tmax, dz, ws, ts, u_hold):
    """Closed-loop derivative; with a sampled controller (ts > 0) the plant sees the held
    torques ``u_hold`` and the error integrators are discrete (updated at the samples)."""
    if ts > 0.0:
        plant_rhs_ws(model, z, u_hold, p, axle, A, B, dz, ws)
        dz[8] = 0.0
        dz[9] = 0.0
    else:
        _closed_loop_ws(model, kind, z, tab, p, axle, A, B, K, smc, tmax, dz, ws)


@njit(cache=True)
def _sample(kind, z, tab, p, axle, K, smc, tmax, ts, u_hold, hold, cws):
    """One controller sample: compute and hold the torques, then advance the discrete
    integrators by forward Euler, I_{k+1} = I_k + T_s e_k. ``hold`` is (4, 2): cmd, ff, fb, s."""
    control_ws(kind, z, tab, p, axle, K, smc, tmax, u_hold, hold[0], hold[1], hold[2], hold[3], cws)
    z[8] += ts * (tab[0, 0] - z[0])
    z[9] += ts * (tab[1, 0] - z[4])


@njit(cache=True)
def _check(z, hw, edge):
    for k in range(N_EXT):
        if not math.isfinite(z[k]):
            return 1
    if abs(z[2]) > 0.5 * math.pi or abs(z[6]) > 0.5 * math.pi:
        return 1
    if abs(z[3]) > 1e3 or abs(z[7]) > 1e3 or abs(z[1]) > 1e3 or abs(z[5]) > 1e3:
        return 1
    if edge and (abs(z[0]) > hw or abs(z[4]) > hw):
        return 2
    return 0


@njit(cache=True)
def run_kernel(model, axle, p, A, B, kind, K, smc, tmax, hw, edge, tab, z0, dt, nsteps, method, ts=0.0):
    """Integrate the closed loop with a fixed step; tab is the setpoint on the half-step grid.

    ``ts`` > 0 samples the controller every ``ts`` seconds (at the first step start at or after
    each sample instant) and holds its torques in between. Returns
    (Z, U, CMD, FF, FB, S, status_code, n_recorded).
    """
    Z = np.empty((nsteps + 1, N_EXT))
    U = np.empty((nsteps + 1, 2))
    CMD = np.empty((nsteps + 1, 2))
    FF = np.empty((nsteps + 1, 2))
    FB = np.empty((nsteps + 1, 2))
    S = np.empty((nsteps + 1, 2))
    z = z0.copy()
    k1 = np.empty(N_EXT)
    k2 = np.empty(N_EXT)
    k3 = np.empty(N_EXT)
    k4 = np.empty(N_EXT)
    zt = np.empty(N_EXT)
    u = np.empty(2)
    ws = np.empty(KERNEL_WS)
    cws = ws[WS_SIZE:WS_SIZE + CTRL_WS]
    u_hold = np.zeros(2)
    hold = np.zeros((4, 2))
    next_sample = 0.0
    status = 0
    n = 0
    for n in range(nsteps):
        if ts > 0.0:
            if n * dt >= next_sample - 1e-9 * dt:
                _sample(kind, z, tab[2 * n], p, axle, K, smc, tmax, ts, u_hold, hold, cws)
                next_sample += ts
            U[n] = u_hold
            CMD[n] = hold[0]
            FF[n] = hold[1]
            FB[n] = hold[2]
            S[n] = hold[3]
            Z[n] = z
            _stage(model, kind, z, tab[2 * n], p, axle, A, B, K, smc, tmax, k1, ws, ts, u_hold)
        else:
            control_ws(kind, z, tab[2 * n], p, axle, K, smc, tmax, u, CMD[n], FF[n], FB[n], S[n], cws)
            U[n, 0] = u[0]
            U[n, 1] = u[1]
            Z[n] = z
            _deriv(model, z, u, tab[2 * n], p, axle, A, B, k1, ws)
        if method == 0:
            for k in range(N_EXT):
                z[k] += dt * k1[k]
        elif method == 1:
            for k in range(N_EXT):
                zt[k] = z[k] + 0.5 * dt * k1[k]
            _stage(model, kind, zt, tab[2 * n + 1], p, axle, A, B, K, smc, tmax, k2, ws, ts, u_hold)
            for k in range(N_EXT):
                z[k] += dt * k2[k]
        else:
            for k in range(N_EXT):
                zt[k] = z[k] + 0.5 * dt * k1[k]
            _stage(model, kind, zt, tab[2 * n + 1], p, axle, A, B, K, smc, tmax, k2, ws, ts, u_hold)
            for k in range(N_EXT):
                zt[k] = z[k] + 0.5 * dt * k2[k]
            _stage(model, kind, zt, tab[2 * n + 1], p, axle, A, B, K, smc, tmax, k3, ws, ts, u_hold)
            for k in range(N_EXT):
                zt[k] = z[k] + dt * k3[k]
            _stage(model, kind, zt, tab[2 * n + 2], p, axle, A, B, K, smc, tmax, k4, ws, ts, u_hold)
            for k in range(N_EXT):
                z[k] += dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])
        status = _check(z, hw, edge)
        if status != 0:
            n += 1
            break
    else:
        n = nsteps
    Z[n] = z
    if ts > 0.0:
        U[n] = u_hold
        CMD[n] = hold[0]
        FF[n] = hold[1]
        FB[n] = hold[2]
        S[n] = hold[3]
    else:
        control(kind, z, tab[2 * n], p, axle, K, smc, tmax, u, CMD[n], FF[n], FB[n], S[n])
        U[n, 0] = u[0]
        U[n, 1] = u[1]
    m = n + 1
    return Z[:m], U[:m], CMD[:m], FF[:m], FB[:m], S[:m], status, m


def _setpoint_state(tab: np.ndarray, kind: str) -> np.ndarray:
    """(M, 2, 6) setpoint components -> (M, 8) state-order setpoint vector the controller uses.

    The angle setpoints are the consistent ones for ``feedforward``/``feedforward_off`` and zero
    for ``integral`` (its implied angular setpoint, Section 3.1.1) and ``sliding_mode`` (none).
    """
    out = np.zeros((tab.shape[0], 8))
    uses_angles = kind in ("feedforward", "feedforward_off")
    for i in range(2):
        out[:, 4 * i + 0] = tab[:, i, 0]
        out[:, 4 * i + 1] = tab[:, i, 1]
        if uses_angles:
            out[:, 4 * i + 2] = tab[:, i, 3]
            out[:, 4 * i + 3] = tab[:, i, 4]
    return out


def simulate(scn: Scenario) -> Trajectory:
    """Run one closed-loop simulation with the compiled kernel (fixed step, or dopri5 adaptive)."""
    if scn.method == "dopri5":
        return _simulate_adaptive(scn)
    t0 = time.perf_counter()
    nsteps = int(round(scn.duration / scn.dt))
    dt = scn.duration / nsteps
    t_half = np.arange(2 * nsteps + 1) * (dt / 2)
    tab = scn.setpoint.table(t_half)
    z0 = np.zeros(N_EXT)
    z0[:8] = scn.x0
    Z, U, CMD, FF, FB, S, status, m = run_kernel(
        scn.model_code, scn.axle_code, scn.params.vector(), scn.A, scn.B, scn.kind_code,
        scn.gains.matrix(), scn.smc_vector(), scn.params.torque_max, scn.params.half_width,
        scn.plate_edge, tab, z0, dt, nsteps, METHODS[scn.method], scn.sample_period)
    t = np.arange(m) * dt
    tab_full = tab[0:2 * m:2]
    traj = Trajectory(
        t=t, state=Z[:, :8].copy(), integral=Z[:, 8:].copy(), torque=U, torque_cmd=CMD,
        torque_ff=FF, torque_fb=FB, setpoint=_setpoint_state(tab_full, scn.kind),
        desired=scn.setpoint.desired_xy(t), sliding=S,
        status=STATUS_NAMES[status], failure_time=float(t[-1]) if status else None,
        meta=dict(scn.meta),
    )
    traj.meta["wall_time"] = time.perf_counter() - t0
    return traj


def simulate_reference(scn: Scenario, rtol: float = 1e-10, atol: float = 1e-12, method: str = "DOP853",
                       t_eval: np.ndarray | None = None) -> Trajectory:
    """The same closed loop through ``scipy.integrate.solve_ivp`` (slow; for verification).

    The control law and plant are the same compiled functions; the setpoint is evaluated exactly
    at every time the integrator asks for. Torque saturation and the sliding-mode boundary layer
    make the right-hand side only piecewise smooth, so tight tolerances cost many steps.
    """
    from scipy.integrate import solve_ivp

    if scn.sample_rate is not None:
        raise ValueError("simulate_reference supports continuous-time controllers only")
    kind, p, axle, K, smc, tmax = (scn.kind_code, scn.params.vector(), scn.axle_code,
                                   scn.gains.matrix(), scn.smc_vector(), scn.params.torque_max)
    model, A, B = scn.model_code, scn.A, scn.B

    def fun(t, z):
        tab = scn.setpoint.table(np.array([t]))[0]
        dz = np.empty(N_EXT)
        _closed_loop(model, kind, z, tab, p, axle, A, B, K, smc, tmax, dz)
        return dz

    if t_eval is None:
        t_eval = np.arange(int(round(scn.duration / scn.dt)) + 1) * scn.dt
        t_eval = t_eval[t_eval <= scn.duration]
    z0 = np.zeros(N_EXT)
    z0[:8] = scn.x0
    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, float(t_eval[-1])), z0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
    Z = sol.y.T
    t = sol.t
    tab = scn.setpoint.table(t)
    n = len(t)
    U, CMD, FF, FB, S = (np.empty((n, 2)) for _ in range(5))
    for j in range(n):
        control(kind, Z[j], tab[j], p, axle, K, smc, tmax, U[j], CMD[j], FF[j], FB[j], S[j])
    status = "stable" if sol.success else "solver_failed"
    traj = Trajectory(t=t, state=Z[:, :8].copy(), integral=Z[:, 8:].copy(), torque=U, torque_cmd=CMD,
                      torque_ff=FF, torque_fb=FB, setpoint=_setpoint_state(tab, scn.kind),
                      desired=scn.setpoint.desired_xy(t), sliding=S, status=status,
                      failure_time=None if sol.success else float(t[-1]), meta=dict(scn.meta))
    traj.meta["wall_time"] = time.perf_counter() - t0
    traj.meta["nfev"] = int(sol.nfev)
    return traj


# ------------------------------------------------------------------------------------------
# Adaptive Dormand-Prince 5(4) kernel (method "dopri5")
# ------------------------------------------------------------------------------------------

_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# error weights: b - b_hat
_E1, _E3, _E4, _E5, _E6, _E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40


@njit(cache=True)
def setpoint_at(t, sp_s, sp_coef, tab):
    """Setpoint components tab (2, 6) at time t from the exponential-sum form (s_k, coef[k, 12])."""
    flat = tab.reshape(12)
    for j in range(12):
        flat[j] = 0.0
    for k in range(sp_s.shape[0]):
        e = np.exp(sp_s[k] * t)
        for j in range(12):
            flat[j] += (sp_coef[k, j] * e).real


@njit(cache=True)
def _grow1(a, cap):
    b = np.empty(cap)
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def _grow2(a, cap):
    b = np.empty((cap, a.shape[1]))
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def run_kernel_adaptive(model, axle, p, A, B, kind, K, smc, tmax, hw, edge, sp_s, sp_coef, z0, t_end,
                        rtol, atol, h_max, max_steps, ts=0.0):
    """Integrate the closed loop with Dormand-Prince 5(4), error control on all 10 states.

    Records every accepted step. Returns (T, Z, U, CMD, FF, FB, S, status_code, n_recorded),
    status 3 (solver_failed) when the step size underflows or ``max_steps`` is exceeded.
    """
    cap = 1024
    T = np.empty(cap)
    Z = np.empty((cap, N_EXT))
    U = np.empty((cap, 2))
    CMD = np.empty((cap, 2))
    FF = np.empty((cap, 2))
    FB = np.empty((cap, 2))
    S = np.empty((cap, 2))
    ws = np.empty(KERNEL_WS)
    cws = ws[WS_SIZE:WS_SIZE + CTRL_WS]
    tab = np.empty((2, 6))
    k1 = np.empty(N_EXT)
    k2 = np.empty(N_EXT)
    k3 = np.empty(N_EXT)
    k4 = np.empty(N_EXT)
    k5 = np.empty(N_EXT)
    k6 = np.empty(N_EXT)
    k7 = np.empty(N_EXT)
    zt = np.empty(N_EXT)
    znew = np.empty(N_EXT)
    u = np.empty(2)
    z = z0.copy()
    t = 0.0
    status = 0
    n = 0
    u_hold = np.zeros(2)
    hold = np.zeros((4, 2))
    next_sample = 0.0
    setpoint_at(t, sp_s, sp_coef, tab)
    _stage(model, kind, z, tab, p, axle, A, B, K, smc, tmax, k1, ws, ts, u_hold)
    h = min(h_max, 1e-3)
    steps = 0
    while True:
        # record the current point
        if n >= cap:
            cap *= 2
            T = _grow1(T, cap)
            Z = _grow2(Z, cap)
            U = _grow2(U, cap)
            CMD = _grow2(CMD, cap)
            FF = _grow2(FF, cap)
            FB = _grow2(FB, cap)
            S = _grow2(S, cap)
        setpoint_at(t, sp_s, sp_coef, tab)
        if ts > 0.0:
            if t >= next_sample - 1e-12 * ts:
                _sample(kind, z, tab, p, axle, K, smc, tmax, ts, u_hold, hold, cws)
                next_sample += ts
                _stage(model, kind, z, tab, p, axle, A, B, K, smc, tmax, k1, ws, ts, u_hold)
            U[n] = u_hold
            CMD[n] = hold[0]
            FF[n] = hold[1]
            FB[n] = hold[2]
            S[n] = hold[3]
        else:
            control_ws(kind, z, tab, p, axle, K, smc, tmax, u, CMD[n], FF[n], FB[n], S[n], cws)
            U[n, 0] = u[0]
            U[n, 1] = u[1]
        T[n] = t
        Z[n] = z
        n += 1
        if status != 0 or t >= t_end * (1.0 - 1e-14):
            break
        # one accepted step
        while True:
            hs = h
            if t + hs > t_end:
                hs = t_end - t
            truncated = False
            if ts > 0.0 and t + hs > next_sample:
                hs = next_sample - t  # land exactly on the next controller sample
                truncated = True
            for k in range(N_EXT):
                zt[k] = z[k] + hs * _A21 * k1[k]
            setpoint_at(t + _C2 * hs, sp_s, sp_coef, tab)
            _stage(model, kind, zt, tab, p, axle, A, B, K, smc, tmax, k2, ws, ts, u_hold)
            for k in range(N_EXT):
                zt[k] = z[k] + hs * (_A31 * k1[k] + _A32 * k2[k])
            setpoint_at(t + _C3 * hs, sp_s, sp_coef, tab)
            _stage(model, kind, zt, tab, p, axle, A, B, K, smc, tmax, k3, ws, ts, u_hold)
            for k in range(N_EXT):
                zt[k] = z[k] + hs * (_A41 * k1[k] + _A42 * k2[k] + _A43 * k3[k])
            setpoint_at(t + _C4 * hs, sp_s, sp_coef, tab)
            _stage(model, kind, zt, tab, p, axle, A, B, K, smc, tmax, k4, ws, ts, u_hold)
            for k in range(N_EXT):
                zt[k] = z[k] + hs * (_A51 * k1[k] + _A52 * k2[k] + _A53 * k3[k] + _A54 * k4[k])
            setpoint_at(t + _C5 * hs, sp_s, sp_coef, tab)
            _stage(model, kind, zt, tab, p, axle, A, B, K, smc, tmax, k5, ws, ts, u_hold)
            for k in range(N_EXT):
                zt[k] = z[k] + hs * (_A61 * k1[k] + _A62 * k2[k] + _A63 * k3[k] + _A64 * k4[k] + _A65 * k5[k])
            setpoint_at(t + hs, sp_s, sp_coef, tab)
            _stage(model, kind, zt, tab, p, axle, A, B, K, smc, tmax, k6, ws, ts, u_hold)
            for k in range(N_EXT):
                znew[k] = z[k] + hs * (_B1 * k1[k] + _B3 * k3[k] + _B4 * k4[k] + _B5 * k5[k] + _B6 * k6[k])
            _stage(model, kind, znew, tab, p, axle, A, B, K, smc, tmax, k7, ws, ts, u_hold)
            err = 0.0
            finite = True
            for k in range(N_EXT):
                if not math.isfinite(znew[k]):
                    finite = False
                e = hs * (_E1 * k1[k] + _E3 * k3[k] + _E4 * k4[k] + _E5 * k5[k] + _E6 * k6[k] + _E7 * k7[k])
                sc = atol + rtol * max(abs(z[k]), abs(znew[k]))
                err += (e / sc) ** 2
            err = math.sqrt(err / N_EXT) if finite else 1e10
            steps += 1
            if err <= 1.0:
                fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
                t = t + hs
                for k in range(N_EXT):
                    z[k] = znew[k]
                    k1[k] = k7[k]
                if not truncated:
                    h = min(h_max, hs * fac)
                break
            h = hs * max(0.2, 0.9 * err ** -0.2)
            if h < 1e-12 or steps > max_steps:
                status = 3
                break
        if status == 0:
            status = _check(z, hw, edge)
        if steps > max_steps:
            status = 3
    return T[:n], Z[:n], U[:n], CMD[:n], FF[:n], FB[:n], S[:n], status, n


def _simulate_adaptive(scn: Scenario) -> Trajectory:
    t0 = time.perf_counter()
    sp_s, sp_coef = scn.setpoint.coefficients()
    if sp_s.size == 0:
        sp_s, sp_coef = np.zeros(1, complex), np.zeros((1, 12), complex)
    z0 = np.zeros(N_EXT)
    z0[:8] = scn.x0
    T, Z, U, CMD, FF, FB, S, status, m = run_kernel_adaptive(
        scn.model_code, scn.axle_code, scn.params.vector(), scn.A, scn.B, scn.kind_code,
        scn.gains.matrix(), scn.smc_vector(), scn.params.torque_max, scn.params.half_width,
        scn.plate_edge, sp_s, sp_coef, z0, scn.duration, scn.rtol, scn.atol, scn.max_step, 2_000_000,
        scn.sample_period)
    tab = scn.setpoint.table(T)
    traj = Trajectory(
        t=T, state=Z[:, :8].copy(), integral=Z[:, 8:].copy(), torque=U, torque_cmd=CMD,
        torque_ff=FF, torque_fb=FB, setpoint=_setpoint_state(tab, scn.kind), desired=scn.setpoint.desired_xy(T),
        sliding=S, status=STATUS_NAMES[status], failure_time=float(T[-1]) if status else None,
        meta=dict(scn.meta),
    )
    traj.meta["wall_time"] = time.perf_counter() - t0
    traj.meta["steps"] = int(m - 1)
    return traj
