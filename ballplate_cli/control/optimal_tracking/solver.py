"""The periodic optimal reference by Hermite-Simpson collocation with CasADi and IPOPT.

Problem (one period T_r of the rose setpoint, N intervals of length h = T_r / N):

    minimize    1e6 * mean_k |p_k - p_d(t_k)|^2  +  w * mean_k |(u_{k+1} - u_k) / h|^2
    subject to  Hermite-Simpson defects of s' = f(s, q_dd) on every interval k -> k+1,
                M(q) q_dd = F(q, q_dot, u) at every node and interval midpoint,
                s_N = s_0, u_N = u_0 (periodicity), |u_k| <= torque_max (1 - margin)

with p = (x, y) the ball's plate-frame position [m] (the objective is in mm^2), s the 8-state
(1.2), q_dd the accelerations (decision variables, so the coupled model (1.1) enters in its
implicit form without a matrix inverse), and the torque linear in time over each interval
(midpoint torque = mean of the ends, exactly as :func:`.table.reference_at` interpolates it).
Where exact tracking is feasible the minimum is (up to the tiny regularization w) zero and the
solution is the exact inverse dynamics of the design model: on the linear model the consistent
feed-forward trajectory (3.47)-(3.50), on the coupled model the exact nonlinear feed-forward
(:func:`ballplate_cli.control.limits.coupled_exact`). Where it is not, the torque bound is active
and the solution is the closest periodic motion the torque allows.

Why this transcription: the open-loop plant is unstable (roots +-8.7 1/s), so shooting over a
whole period is ill-conditioned and short intervals are needed; Hermite-Simpson is fourth
order, and its implicit dynamics keep every constraint a small expression, so IPOPT's exact
Hessian is cheap (an RK4 multiple-shooting variant of the coupled model was 5-10x slower per
iteration). One NLP is built per (model, parameters, grid, solver options) and reused for every
curve, radius and period (they enter as NLP parameters).
"""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ballplate_cli.control.limits import linear_exact
from ballplate_cli.control.optimal_tracking.design import OptimalReference, TrackingDesign
from ballplate_cli.control.optimal_tracking.dynamics import implicit_residual
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.paths import cache_dir
from ballplate_cli.setpoints.setpoint import rose_curve

#: Subfolder of the cache root (:func:`ballplate_cli.paths.cache_dir`) holding the solutions.
CACHE_SUBFOLDER = "optimal"
#: Bounds that keep IPOPT in the physical region: |x|, |y| [m] and |beta|, |gamma| [rad].
_POS_BOUND, _ANG_BOUND = 0.5, 1.2


def solutions_dir(path: str | os.PathLike | None = None) -> Path:
    """The folder of cached solutions: ``path``, else ``$BALLPLATE_CACHE_DIR/optimal`` (default
    ``~/.cache/ballplate/optimal``)."""
    return Path(path) if path is not None else cache_dir() / CACHE_SUBFOLDER


@functools.lru_cache(maxsize=8)
def _nlp_solver(model: str, params: PlantParameters, axle_order: str, n: int, weight: float,
                tol: float, max_iter: int):
    imp = implicit_residual(model, params, axle_order).map(n)
    w = ca.MX.sym("w", 26 * n)
    P = ca.MX.sym("p", 1 + 2 * n)
    X, U, A, Xm, Am = _split(w, n, ca.reshape)
    h = P[0]
    xd = P[1:1 + n].T
    yd = P[1 + n:1 + 2 * n].T
    Xs = ca.horzcat(X[:, 1:], X[:, 0])
    Us = ca.horzcat(U[:, 1:], U[:, 0])
    As = ca.horzcat(A[:, 1:], A[:, 0])

    def rate(S, Q):  # ds/dt from the state's rates and the accelerations
        return ca.vertcat(S[1, :], Q[0, :], S[3, :], Q[1, :], S[5, :], Q[2, :], S[7, :], Q[3, :])

    f0, f1, fm = rate(X, A), rate(Xs, As), rate(Xm, Am)
    g = ca.vertcat(
        ca.vec(Xm - (X + Xs) / 2 - h / 8 * (f0 - f1)),
        ca.vec(Xs - X - h / 6 * (f0 + 4 * fm + f1)),
        ca.vec(imp(X, U, A)),
        ca.vec(imp(Xm, (U + Us) / 2, Am)),
    )
    err = (X[0, :] - xd) ** 2 + (X[4, :] - yd) ** 2
    J = 1e6 * ca.sum2(err) / n + weight * ca.sum2(ca.sum1(((Us - U) / h) ** 2)) / n
    opts = {"expand": True, "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                      "constr_viol_tol": 1e-10, "acceptable_tol": 1e-6,
                      "mu_strategy": "adaptive"}}
    return ca.nlpsol("optimal_tracking", "ipopt", {"x": w, "p": P, "f": J, "g": g}, opts)


def _split(w, n: int, reshape):
    """Decision vector -> X (8, n), U (2, n), A (4, n), Xm (8, n), Am (4, n) (column-major)."""
    out, k = [], 0
    for rows in (8, 2, 4, 8, 4):
        out.append(reshape(w[k:k + rows * n], rows, n))
        k += rows * n
    return out


def _np_reshape(v, rows, n):
    return np.asarray(v).reshape(n, rows).T


def _grid(design: TrackingDesign) -> tuple[np.ndarray, np.ndarray]:
    n = design.n_intervals
    t = np.arange(n) * (design.period / n)
    x, y = rose_curve(design.n, design.d, design.r, design.period)
    return t, np.column_stack([x(t), y(t)])


def _initial_guess(design: TrackingDesign, warm: OptimalReference | None) -> np.ndarray:
    n = design.n_intervals
    if warm is not None and warm.state.shape[0] > 0:
        # same phase grid; rescale rates by the period ratio when warm-starting from another T_r
        phase_src = np.arange(warm.state.shape[0]) / warm.state.shape[0]
        phase = np.arange(n) / n
        ratio = warm.period / design.period

        def interp(col):
            return np.interp(phase, phase_src, col, period=1.0)

        S = np.column_stack([interp(warm.state[:, j]) * (ratio if j % 2 else 1.0) for j in range(8)])
        U = np.column_stack([interp(warm.torque[:, j]) * ratio**2 for j in range(2)])
    else:
        lin = linear_exact(design.n, design.d, design.r, design.period, design.params,
                           design.axle_order, n)
        S, U = lin.state, lin.torque
    U = np.clip(U, -design.torque_bound, design.torque_bound)
    h = design.period / n
    vel = S[:, 1::2]
    Q = (np.roll(vel, -1, axis=0) - np.roll(vel, 1, axis=0)) / (2 * h)  # accelerations
    Sm = (S + np.roll(S, -1, axis=0)) / 2
    Qm = (Q + np.roll(Q, -1, axis=0)) / 2
    return np.concatenate([M.ravel() for M in (S, U, Q, Sm, Qm)])


def _bounds(design: TrackingDesign) -> tuple[np.ndarray, np.ndarray]:
    n = design.n_intervals
    smax = np.array([_POS_BOUND, np.inf, _ANG_BOUND, np.inf] * 2)
    ub = np.concatenate([np.tile(smax, n), np.full(2 * n, design.torque_bound),
                         np.full(4 * n, np.inf), np.tile(smax, n),
                         np.full(4 * n, np.inf)])
    return -ub, ub


def _failed(design: TrackingDesign, message: str, t0: float) -> OptimalReference:
    return OptimalReference(t=np.zeros(0), state=np.zeros((0, 8)), torque=np.zeros((0, 2)),
                            period=design.period, status="failed", message=message,
                            objective=float("nan"), rms_error=float("nan"),
                            max_error=float("nan"), solve_time=time.perf_counter() - t0,
                            key=design.key())


def solve_uncached(design: TrackingDesign, warm: OptimalReference | None = None) -> OptimalReference:
    """Solve the NLP (module docstring); never raises: failures are ``status="failed"``."""
    t0 = time.perf_counter()
    try:
        n = design.n_intervals
        solver = _nlp_solver(design.model, design.params, design.axle_order, n,
                             float(design.torque_rate_weight), float(design.tol),
                             int(design.max_iter))
        t, pd_ = _grid(design)
        p = np.concatenate([[design.period / n], pd_[:, 0], pd_[:, 1]])
        lbx, ubx = _bounds(design)
        sol = solver(x0=_initial_guess(design, warm), p=p, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        stats = solver.stats()
    except Exception as exc:  # CasADi raises RuntimeError with IPOPT/CasADi's message
        return _failed(design, f"{type(exc).__name__}: {exc}".splitlines()[0], t0)
    w = np.asarray(sol["x"]).ravel()
    X, U, _, _, _ = _split(w, n, _np_reshape)
    S, U = X.T.copy(), U.T.copy()
    dist = np.hypot(S[:, 0] - pd_[:, 0], S[:, 4] - pd_[:, 1])
    ok = bool(stats.get("success")) and np.all(np.isfinite(w))
    return OptimalReference(t=t, state=S, torque=U, period=design.period,
                            status="solved" if ok else "failed",
                            message=str(stats.get("return_status", "")),
                            objective=float(sol["f"]), rms_error=float(np.sqrt(np.mean(dist**2))),
                            max_error=float(dist.max()), iterations=int(stats.get("iter_count", 0)),
                            solve_time=time.perf_counter() - t0, key=design.key())


# ------------------------------------------------------------------------------------------
# Disk cache
# ------------------------------------------------------------------------------------------

_SCALARS = ("period", "status", "message", "objective", "rms_error", "max_error", "iterations",
            "solve_time", "key")


def _save(ref: OptimalReference, path: Path) -> None:
    from ballplate_cli.atomic import atomic_write

    def write(fh):
        np.savez(fh, t=ref.t, state=ref.state, torque=ref.torque,
                 **{k: np.asarray(getattr(ref, k)) for k in _SCALARS})

    atomic_write(path, write)


def _load(path: Path) -> OptimalReference | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            sc = {k: z[k].item() for k in _SCALARS}
            return OptimalReference(t=z["t"], state=z["state"], torque=z["torque"],
                                    from_cache=True, **sc)
    except (OSError, KeyError, ValueError):
        return None


def solve_reference(design: TrackingDesign, warm: OptimalReference | None = None,
                    use_cache: bool = True, directory: str | os.PathLike | None = None
                    ) -> OptimalReference:
    """The optimal reference of ``design``, from the disk cache when solved before.

    Parameters
    ----------
    design : TrackingDesign
    warm : OptimalReference, optional
        Initial guess (e.g. the solution at a neighbouring T_r); default the linear
        consistent trajectory (3.47)-(3.50) with the torque clipped to the bound. If the warm
        solve fails, the design is solved again from the default guess.
    use_cache : bool
        Read and write ``<solutions dir>/<design.key()>.npz``. Failed solves are cached too (the
        solve is deterministic for a given design and initial guess).
    directory : path, optional
        Folder of the cached solutions (default :func:`solutions_dir`).
    """
    path = solutions_dir(directory) / f"{design.key()}.npz"
    if use_cache and path.exists():
        hit = _load(path)
        if hit is not None:
            return hit
    ref = solve_uncached(design, warm)
    if not ref.ok and warm is not None:  # a poor warm start must not be cached as a failure
        ref = solve_uncached(design, None)
    if use_cache:
        try:
            _save(ref, path)
        except OSError:
            pass  # an unwritable cache only costs a re-solve next time
    return ref


def solve_periods(design: TrackingDesign, periods, use_cache: bool = True,
                  directory: str | os.PathLike | None = None) -> dict[float, OptimalReference]:
    """Solve for several T_r, slowest first, each warm-started from its slower neighbour.

    A failed solve does not seed the next one (that one starts from the linear guess).
    """
    out: dict[float, OptimalReference] = {}
    warm = None
    for T in sorted((float(p) for p in periods), reverse=True):
        ref = solve_reference(design.replace(period=T), warm, use_cache, directory)
        out[T] = ref
        warm = ref if ref.ok else None
    return out
