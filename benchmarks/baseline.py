"""Item 3: the same run "without this tool": solve_ivp (RK45) over a sympy-lambdified model.

The coupled model comes from :func:`ballplate_cli.model.derivation.derive_coupled_kane` with the
numbers substituted (one ``numpy.linalg.solve`` per call) and the feed-forward law (3.51) is a
plain Python function that evaluates the setpoint with numpy at every call. Its tolerance is the
loosest of a search list whose steady-state normalized LSED agrees with ours within 0.5 %.
"""

from __future__ import annotations

import functools
import math
import statistics
import time
from types import SimpleNamespace

import numpy as np

from ballplate_cli.model.params import PlantParameters

#: Baseline tolerance search, loosest first: rtol values; atol = BASELINE_ATOL_FACTOR * rtol
#: (scipy's own default pair is rtol=1e-3, atol=1e-6).
BASELINE_RTOLS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
BASELINE_ATOL_FACTOR = 1e-3
#: Relative LSED agreement the baseline must reach.
LSED_AGREEMENT = 0.005


class SympyBaseline:
    """The coupled model from sympy (lambdify of M and F, numbers substituted) + solve per call.

    ``plant_rhs(s, u)`` is ds/dt of the 8 plant states; ``closed_loop(t, z)`` the feed-forward
    closed loop (3.51) over the extended state z = [8 states, int e_x, int e_y], written as plain
    Python/numpy, for ``scipy.integrate.solve_ivp``.
    """

    def __init__(self, params: PlantParameters | None = None, axle_order: str = "beta_outer"):
        import sympy as sp

        from ballplate_cli.model import derivation as d
        from ballplate_cli.model.state import STATE_NAMES

        params = params or PlantParameters()
        t0 = time.perf_counter()
        model = d.derive_coupled_kane(axle_order)
        self.derive_s = time.perf_counter() - t0  # ~0 when the derivation is already cached
        t0 = time.perf_counter()
        syms = sp.symbols(STATE_NAMES)
        x, xd, b, bd, y, yd, c, cd = syms
        rep_qd = {model.qd[0]: xd, model.qd[1]: bd, model.qd[2]: yd, model.qd[3]: cd}
        rep_q = {model.q[0]: x, model.q[1]: b, model.q[2]: y, model.q[3]: c}
        numbers = dict(zip(d.PARAM_SYMBOLS, params.vector().tolist()))
        M = model.M.subs(rep_qd).subs(rep_q).subs(numbers)
        F = model.F.subs(rep_qd).subs(rep_q).subs(numbers)
        args = [syms, (d.T_beta, d.T_gamma)]
        self._M = sp.lambdify(args, M, modules="numpy")
        self._F = sp.lambdify(args, F, modules="numpy")
        self.lambdify_s = time.perf_counter() - t0
        self.params = params

    def accelerations(self, s, u) -> np.ndarray:
        M = np.array(self._M(s, u), dtype=float)
        F = np.array(self._F(s, u), dtype=float).reshape(4)
        return np.linalg.solve(M, F)

    def plant_rhs(self, s, u) -> np.ndarray:
        a = self.accelerations(s, u)
        return np.array([s[1], a[0], s[3], a[1], s[5], a[2], s[7], a[3]])

    def make_closed_loop(self, scn):
        """The feed-forward closed loop (3.51) as a plain Python function f(t, z)."""
        K = scn.gains.matrix()
        tmax = scn.params.torque_max
        setpoint = scn.setpoint
        ff = 1.0 if scn.kind == "feedforward" else 0.0

        def closed_loop(t, z):
            tab = setpoint.table(np.array([t]))[0]  # (2, 6): pos, vel, acc, ang, rate, T_hat
            u = np.empty(2)
            for i in range(2):
                j = 4 * i
                e = np.array([z[8 + i], tab[i, 0] - z[j], tab[i, 1] - z[j + 1],
                              tab[i, 3] - z[j + 2], tab[i, 4] - z[j + 3]])
                u[i] = min(max(ff * tab[i, 5] + K[i] @ e, -tmax), tmax)
            s = z[:8]
            a = self.accelerations(s, u)
            return np.array([s[1], a[0], s[3], a[1], s[5], a[2], s[7], a[3],
                             tab[0, 0] - z[0], tab[1, 0] - z[4]])

        return closed_loop

    def torques(self, scn, t: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Applied torques at the output samples (vectorized, for the metrics)."""
        tab = scn.setpoint.table(t)
        K = scn.gains.matrix()
        ff = 1.0 if scn.kind == "feedforward" else 0.0
        U = np.empty((t.size, 2))
        for i in range(2):
            j = 4 * i
            e = np.column_stack([Z[:, 8 + i], tab[:, i, 0] - Z[:, j], tab[:, i, 1] - Z[:, j + 1],
                                 tab[:, i, 3] - Z[:, j + 2], tab[:, i, 4] - Z[:, j + 3]])
            U[:, i] = np.clip(ff * tab[:, i, 5] + e @ K[i], -scn.params.torque_max,
                              scn.params.torque_max)
        return U

    def run(self, scn, rtol: float, atol: float) -> dict:
        """Integrate the closed loop with RK45 and compute the same metrics as ``run_scenario``."""
        from scipy.integrate import solve_ivp

        from ballplate_cli.runner import trajectory_metrics

        t0 = time.perf_counter()
        fun = self.make_closed_loop(scn)
        nsteps = int(round(scn.duration / scn.dt))
        t_eval = np.arange(nsteps + 1) * (scn.duration / nsteps)
        z0 = np.zeros(10)
        z0[:8] = scn.x0
        sol = solve_ivp(fun, (0.0, scn.duration), z0, method="RK45", rtol=rtol, atol=atol,
                        t_eval=t_eval)
        Z = sol.y.T
        torque = self.torques(scn, sol.t, Z)
        traj = SimpleNamespace(t=sol.t, state=Z[:, :8], torque=torque, torque_cmd=torque,
                               status="stable" if sol.success else "solver_failed",
                               failure_time=None if sol.success else float(sol.t[-1]))
        m = trajectory_metrics(traj, scn)
        return {"wall_s": time.perf_counter() - t0, "nfev": int(sol.nfev), "metrics": m}


@functools.lru_cache(maxsize=4)
def build_baseline(params: PlantParameters | None = None) -> SympyBaseline:
    """The baseline for ``params`` (built once per process: the derivation takes seconds)."""
    return SympyBaseline(params or PlantParameters())


def bench_baseline(scn, ours_lsed: float, reps: int, quick: bool) -> dict:
    """Tolerance search + timing of the solve_ivp baseline on the item-2 scenario."""
    base = build_baseline(scn.params)
    search = []
    chosen = None
    for rtol in BASELINE_RTOLS:
        atol = BASELINE_ATOL_FACTOR * rtol
        r = base.run(scn, rtol, atol)
        lsed = r["metrics"]["lsed_normalized"]
        rel = abs(lsed / ours_lsed - 1.0) if math.isfinite(lsed) and ours_lsed > 0 else math.inf
        search.append({"rtol": rtol, "atol": atol, "lsed_normalized": lsed, "rel_diff": rel,
                       "agrees": rel <= LSED_AGREEMENT, "nfev": r["nfev"], "wall_s": r["wall_s"]})
        if quick and rel <= LSED_AGREEMENT:
            break
    # The loosest tolerance that agrees and stays agreeing at every tighter one searched.
    for k, row in enumerate(search):
        if all(r2["agrees"] for r2 in search[k:]):
            chosen = row
            break
    if chosen is None:  # nothing agreed: time the tightest searched and say so
        chosen = search[-1]
    rtol, atol = chosen["rtol"], chosen["atol"]
    runs = [base.run(scn, rtol, atol) for _ in range(reps)]
    walls = [r["wall_s"] for r in runs]
    return {
        "baseline_run_s": statistics.median(walls),
        "baseline_run_s_min": min(walls),
        "baseline": {
            "method": "scipy.integrate.solve_ivp RK45, t_eval every dt",
            "rtol": rtol,
            "atol": atol,
            "agrees": bool(chosen["agrees"]),
            "lsed_normalized": runs[-1]["metrics"]["lsed_normalized"],
            "ours_lsed_normalized": ours_lsed,
            "lsed_rel_diff": chosen["rel_diff"],
            "agreement_required": LSED_AGREEMENT,
            "nfev": runs[-1]["nfev"],
            "us_per_rhs_call": statistics.median(walls) / runs[-1]["nfev"] * 1e6,
            "derive_s": base.derive_s,
            "lambdify_s": base.lambdify_s,
            "search": search,
        },
    }


