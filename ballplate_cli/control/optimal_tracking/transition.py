"""A torque-feasible transition from the initial state onto the periodic optimal reference.

Over the first period [0, T_r] the same Hermite-Simpson transcription as :mod:`.solver` is
solved, but not periodic: s(0) is the initial state, s(T_r) and u(T_r) are the periodic
reference's first point (the orbit at phase 0), and the objective is again the mean squared
distance from the desired curve plus the small torque-rate term, with the same torque bound.
For t >= T_r the periodic reference takes over. The result is an :class:`OptimalReference`
whose grid covers [0, T_r) and whose point after the last is the orbit's first point; pack it
with :func:`.table.reference_table` and look it up with :func:`transition_at`.
"""

from __future__ import annotations

import functools
import hashlib
import time

import casadi as ca
import numpy as np
from numba import njit

from ballplate_cli.control.optimal_tracking.design import OptimalReference, TrackingDesign
from ballplate_cli.control.optimal_tracking.dynamics import implicit_residual
from ballplate_cli.control.optimal_tracking.solver import (
    _bounds,
    _grid,
    _np_reshape,
    _split,
    solutions_dir,
)
from ballplate_cli.control.optimal_tracking.table import (
    HEADER,
    ROW,
    interpolate_rows,
    reference_at,
)


@functools.lru_cache(maxsize=4)
def _transition_solver(model, params, axle_order, n, weight, tol, max_iter):
    imp = implicit_residual(model, params, axle_order).map(n)
    w = ca.MX.sym("w", 26 * n)
    P = ca.MX.sym("p", 1 + 2 * n + 10)
    X, U, A, Xm, Am = _split(w, n, ca.reshape)
    h = P[0]
    xd = P[1:1 + n].T
    yd = P[1 + n:1 + 2 * n].T
    s_end = P[1 + 2 * n:9 + 2 * n]
    u_end = P[9 + 2 * n:11 + 2 * n]
    Xs = ca.horzcat(X[:, 1:], s_end)
    Us = ca.horzcat(U[:, 1:], u_end)
    acc_end = ca.MX.sym("acc_end", 4)  # accelerations at the end point, free variables
    As = ca.horzcat(A[:, 1:], acc_end)

    def rate(S, Q):
        return ca.vertcat(S[1, :], Q[0, :], S[3, :], Q[1, :], S[5, :], Q[2, :], S[7, :], Q[3, :])

    f0, f1, fm = rate(X, A), rate(Xs, As), rate(Xm, Am)
    end_res = implicit_residual(model, params, axle_order)(s_end, u_end, acc_end)
    g = ca.vertcat(ca.vec(Xm - (X + Xs) / 2 - h / 8 * (f0 - f1)),
                   ca.vec(Xs - X - h / 6 * (f0 + 4 * fm + f1)),
                   ca.vec(imp(X, U, A)), ca.vec(imp(Xm, (U + Us) / 2, Am)), end_res)
    err = (X[0, :] - xd) ** 2 + (X[4, :] - yd) ** 2
    J = 1e6 * ca.sum2(err) / n + weight * ca.sum2(ca.sum1(((Us - U) / h) ** 2)) / n
    opts = {"expand": True, "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                      "constr_viol_tol": 1e-10, "mu_strategy": "adaptive"}}
    return ca.nlpsol("transition", "ipopt",
                     {"x": ca.vertcat(w, acc_end), "p": P, "f": J, "g": g}, opts)


def transition_key(design: TrackingDesign, orbit: OptimalReference, x0) -> str:
    """Disk-cache key of a transition: its own design, the initial state and the orbit it ends on.

    The orbit enters the problem through its first point (the end condition) and, as the
    initial guess, through its whole state and torque; all of them are hashed, so a transition
    planned with a margin (or any other design input) that differs from the orbit's is never
    loaded onto another orbit.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    h = hashlib.sha256((design.key() + ":" + ",".join(repr(float(v)) for v in x0)).encode())
    h.update(b":orbit:" + str(orbit.key).encode() + b":" + repr(float(orbit.period)).encode())
    for a in (orbit.state, orbit.torque):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


def solve_transition(design: TrackingDesign, orbit: OptimalReference, x0,
                     use_cache: bool = True, directory=None) -> OptimalReference:
    """Transition of the module docstring; never raises (failures are ``status="failed"``)."""
    from ballplate_cli.control.optimal_tracking.solver import _load, _save

    key = transition_key(design, orbit, x0)
    path = solutions_dir(directory) / f"transition_{key}.npz"
    if use_cache and path.exists():
        hit = _load(path)
        if hit is not None:
            return hit
    t0 = time.perf_counter()
    n = design.n_intervals
    x0 = np.asarray(x0, dtype=np.float64)
    try:
        if not orbit.ok:
            raise RuntimeError(f"the periodic reference failed ({orbit.message})")
        solver = _transition_solver(design.model, design.params, design.axle_order, n,
                                    float(design.torque_rate_weight), float(design.tol),
                                    int(design.max_iter))
        t, pd_ = _grid(design)
        p = np.concatenate([[design.period / n], pd_[:, 0], pd_[:, 1], orbit.state[0],
                            orbit.torque[0]])
        # initial guess: the orbit, with the state blended from x0 like (3.3) (tau = T_r / 4)
        w_blend = np.exp(-t / (design.period / 4))[:, None]
        S = orbit.state * (1 - w_blend) + x0 * w_blend
        U = orbit.torque * (1 - w_blend)
        h = design.period / n
        vel = np.vstack([S[:, 1::2], orbit.state[:1, 1::2]])
        Q = np.gradient(vel, h, axis=0)[:n]
        Sm = (S + np.vstack([S[1:], orbit.state[:1]])) / 2
        Qm = Q.copy()
        x_init = np.concatenate([M.ravel() for M in (S, U, Q, Sm, Qm)] + [Q[0]])
        lbx, ubx = _bounds(design)
        lbx = np.concatenate([lbx, np.full(4, -np.inf)])
        ubx = np.concatenate([ubx, np.full(4, np.inf)])
        lbx[:8] = ubx[:8] = x0  # s(0) = x0
        sol = solver(x0=x_init, p=p, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        stats = solver.stats()
    except Exception as exc:
        ref = OptimalReference(t=np.zeros(0), state=np.zeros((0, 8)), torque=np.zeros((0, 2)),
                               period=design.period, status="failed",
                               message=f"{type(exc).__name__}: {exc}".splitlines()[0],
                               objective=float("nan"), rms_error=float("nan"),
                               max_error=float("nan"), solve_time=time.perf_counter() - t0)
    else:
        w = np.asarray(sol["x"]).ravel()
        X, Uo, _, _, _ = _split(w[:26 * n], n, _np_reshape)
        S, Uo = X.T.copy(), Uo.T.copy()
        dist = np.hypot(S[:, 0] - pd_[:, 0], S[:, 4] - pd_[:, 1])
        ok = bool(stats.get("success")) and np.all(np.isfinite(w))
        ref = OptimalReference(t=t, state=S, torque=Uo, period=design.period,
                               status="solved" if ok else "failed",
                               message=str(stats.get("return_status", "")),
                               objective=float(sol["f"]), rms_error=float(np.sqrt(np.mean(dist**2))),
                               max_error=float(dist.max()),
                               iterations=int(stats.get("iter_count", 0)),
                               solve_time=time.perf_counter() - t0)
    ref.key = key
    if use_cache:
        try:
            _save(ref, path)
        except OSError:
            pass
    return ref


@njit(cache=True)
def transition_at(t, cp_orbit, cp_transition, out_x, out_u):
    """Reference at ``t`` [s]: the transition table for t < T_r, then the periodic orbit.

    Both vectors have the :func:`.table.reference_table` layout; the transition's last
    interval ends on the orbit's first point (Hermite on positions, linear torques).
    """
    n = int(cp_transition[0])
    period = cp_transition[1]
    if t >= period or t < 0.0:
        reference_at(t, cp_orbit, out_x, out_u)
        return
    h = period / n
    k = int(t / h)
    if k >= n:
        k = n - 1
    s = (t - k * h) / h
    a = HEADER + ROW * k
    if k + 1 < n:
        src = cp_transition
        b = HEADER + ROW * (k + 1)
    else:
        src = cp_orbit
        b = HEADER
    interpolate_rows(cp_transition, a, src, b, s, h, out_x, out_u)
