"""Performance benchmarks of the simulator (``make bench`` = ``python -m ballplate_cli.bench``).

Five measurements, each reported as the median of several repetitions (the machine this runs on
is shared and noisy; the minimum is recorded too):

1. ``rhs_us`` - microseconds per right-hand-side call of each plant model (coupled, decoupled,
   linear), timed inside a compiled numba loop over varying states and inputs; the cost of one
   call from Python (numba dispatch) is reported separately.
2. ``run_s`` - wall time of one closed-loop run (feed-forward controller, coupled plant,
   quadrifolium, T_r = 6 s, four periods, default integrator settings), after warm-up, with a breakdown
   (simulate, metrics) and the same run with fixed-step RK4 at 1 ms for reference.
3. ``baseline_run_s`` - the same run written the way one would without this tool:
   ``scipy.integrate.solve_ivp`` (RK45) over a sympy-lambdified coupled model
   (:func:`ballplate_cli.model.derivation.derive_coupled_kane` with the numbers substituted, one
   ``numpy.linalg.solve`` per call) and the feed-forward law (3.51) as a plain Python function
   that evaluates the setpoint with numpy at every call. Its tolerance is the loosest of a
   search list whose steady-state normalized LSED agrees with ours within 0.5 %.
4. ``sweep_runs_per_s_jobs1`` / ``_jobs2`` - throughput of a sweep (three controllers x several
   periods) through :func:`ballplate_cli.study.sweep.run_sweep`, serial and with two loky workers.
5. ``studies_warm_s`` / ``studies_cold_s`` - ``ballplate study`` of ``studies/chapter4.yaml``
   plus ``studies/appendix_a.yaml`` end to end as subprocesses, with numba's on-disk cache
   warm, and cold (the package's ``*.nbi``/``*.nbc`` cache files deleted first).

Results are printed as a table with the targets (PASS/MISS) and written to ``bench.json`` at the
repository root. ``--quick`` shortens everything and skips item 5; ``--skip-studies`` skips item 5.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from numba import njit

from ballplate_cli.model import plant
from ballplate_cli.model.params import PlantParameters

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIR = Path(__file__).resolve().parent
DEFAULT_OUT = REPO_ROOT / "bench.json"
STUDY_FILES = ("studies/chapter4.yaml", "studies/appendix_a.yaml")

#: Targets: (key, comparison, threshold, description).
TARGETS = {
    "speedup_vs_baseline": (">=", 100.0, "item 2 at least 100x faster than item 3"),
    "studies_warm_s": ("<", 30.0, "Chapter 4 + Appendix A studies, warm cache, under 30 s"),
    "scaling_2_workers": (">=", 1.8, "sweep throughput with 2 workers at least 1.8x of 1"),
    "scaling_2_workers_blas1": (">=", 1.8, "the same, BLAS threads pinned to 1 (like for like)"),
}

#: Baseline tolerance search, loosest first: rtol values; atol = BASELINE_ATOL_FACTOR * rtol
#: (scipy's own default pair is rtol=1e-3, atol=1e-6).
BASELINE_RTOLS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
BASELINE_ATOL_FACTOR = 1e-3
#: Relative LSED agreement the baseline must reach.
LSED_AGREEMENT = 0.005

#: The closed-loop run of items 2 and 3.
RUN_KIND = "feedforward"
RUN_PERIOD = 6.0
#: Step of the fixed-step RK4 reference run of item 2 [s].


RUN_DT = 1e-3


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------


def _timed(fn, reps: int) -> tuple[float, float, list[float]]:
    """(median, min, all) wall times [s] of ``reps`` calls of ``fn()``."""
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), times


def _finite_or_none(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _clean(obj):
    """JSON-ready copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return _finite_or_none(obj)


def _log(verbose: bool, msg: str) -> None:
    if verbose:
        print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------
# 1. Right-hand-side cost
# ------------------------------------------------------------------------------------------
# Not cached on disk (cache=False): numba's cache does not notice changes in the functions these
# loops call, so a cached loop could time stale code. Compiling them takes well under a second.


@njit(cache=False)
def _loop_coupled(states, inputs, p, n, out):
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.coupled_rhs(states[k], inputs[k], p, 0, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


@njit(cache=False)
def _loop_decoupled(states, inputs, p, n, out):
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.decoupled_rhs(states[k], inputs[k], p, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


@njit(cache=False)
def _loop_linear(states, inputs, A, B, n, out):
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.linear_rhs(states[k], inputs[k], A, B, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


@njit(cache=False)
def _loop_empty(states, inputs, p, n, out):
    """The same loop without the call: its per-iteration cost is the loop overhead."""
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        s = states[k]
        u = inputs[k]
        out[1] = s[0] + u[0]
        acc += out[1] + s[7]
    return acc


def _make_ws_loop(fn):
    """Loop over an allocation-free ``coupled_rhs_ws(s, u, p, axle, out, ws)``, if plant has one."""

    @njit(cache=False)
    def loop(states, inputs, p, n, out, ws):
        m = states.shape[0]
        acc = 0.0
        for i in range(n):
            k = i % m
            fn(states[k], inputs[k], p, 0, out, ws)
            acc += out[1] + out[3] + out[5] + out[7]
        return acc

    return loop


def random_states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random plant states (within the plate, angles up to 0.5 rad) and torques [N m]."""
    rng = np.random.default_rng(seed)
    lim = np.array([0.25, 1.0, 0.5, 3.0] * 2)
    return rng.uniform(-lim, lim, size=(n, 8)), rng.uniform(-1.33, 1.33, size=(n, 2))


def bench_rhs(n_calls: int, reps: int) -> dict:
    """µs per RHS call of each model inside a compiled loop, and per call from Python."""
    params = PlantParameters()
    p = params.vector()
    A, B = plant.linear_matrices(params)
    states, inputs = random_states(1024)
    out = np.empty(8)
    loops = {
        "coupled": lambda n: _loop_coupled(states, inputs, p, n, out),
        "decoupled": lambda n: _loop_decoupled(states, inputs, p, n, out),
        "linear": lambda n: _loop_linear(states, inputs, A, B, n, out),
        "loop_overhead": lambda n: _loop_empty(states, inputs, p, n, out),
    }
    res: dict = {"rhs_us": {}, "rhs_us_min": {}}
    for name, fn in loops.items():
        fn(10)  # compile / warm up
        med, mn, _ = _timed(lambda: fn(n_calls), reps)
        key = "rhs_loop_overhead_us" if name == "loop_overhead" else None
        if key:
            res[key] = med / n_calls * 1e6
        else:
            res["rhs_us"][name] = med / n_calls * 1e6
            res["rhs_us_min"][name] = mn / n_calls * 1e6
    ws_fn = getattr(plant, "coupled_rhs_ws", None)
    if ws_fn is not None:  # scratch-array form (no allocation per call), where plant provides it
        loop = _make_ws_loop(ws_fn)
        ws = np.empty(getattr(plant, "WS_SIZE", 64))
        loop(states, inputs, p, 10, out, ws)
        med, _, _ = _timed(lambda: loop(states, inputs, p, n_calls, out, ws), reps)
        res["rhs_us_ws"] = {"coupled": med / n_calls * 1e6}
    # One call from the Python interpreter (numba dispatch + argument unboxing).
    s, u = states[0].copy(), inputs[0].copy()
    n_py = max(2000, n_calls // 20)
    calls = {
        "coupled": lambda: plant.coupled_rhs(s, u, p, 0, out),
        "decoupled": lambda: plant.decoupled_rhs(s, u, p, out),
        "linear": lambda: plant.linear_rhs(s, u, A, B, out),
    }
    res["rhs_python_call_us"] = {}
    for name, call in calls.items():
        call()

        def many(call=call):
            for _ in range(n_py):
                call()

        med, _, _ = _timed(many, reps)
        res["rhs_python_call_us"][name] = med / n_py * 1e6
    res["rhs_calls_per_rep"] = n_calls
    res["rhs_python_calls_per_rep"] = n_py
    return res


# ------------------------------------------------------------------------------------------
# 2. One closed-loop run
# ------------------------------------------------------------------------------------------


def bench_run(reps: int) -> dict:
    """Wall time of ``run_scenario`` for the item-2 scenario at the default integrator settings.

    Also times the same run with fixed-step RK4 at 1 ms (``run_s_rk4_1ms``) and breaks the default
    run down into setpoint preparation + compiled kernel (``simulate``) and metrics.
    """
    from ballplate_cli.loop import simulation as sim
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.runner import run_scenario, trajectory_metrics

    scn = make_scenario(kind=RUN_KIND, period=RUN_PERIOD)
    run_scenario(scn)  # warm-up (loads or compiles the kernel)
    med, mn, _ = _timed(lambda: run_scenario(scn), reps)
    traj, m = run_scenario(scn)
    t_sim, _, _ = _timed(lambda: sim.simulate(scn), reps)
    t_metrics, _, _ = _timed(lambda: trajectory_metrics(traj, scn), reps)
    steps = int(traj.meta.get("steps", len(traj.t) - 1))
    scn_rk4 = make_scenario(kind=RUN_KIND, period=RUN_PERIOD, method="rk4", dt=RUN_DT)
    run_scenario(scn_rk4)
    t_rk4, _, _ = _timed(lambda: run_scenario(scn_rk4), reps)
    _, m_rk4 = run_scenario(scn_rk4)
    return {
        "run_method": scn.method,
        "run_rtol": scn.rtol,
        "run_atol": scn.atol,
        "run_s": med,
        "run_s_min": mn,
        "run_lsed_normalized": m["lsed_normalized"],
        "run_status": m["status"],
        "run_steps": steps,
        "run_s_rk4_1ms": t_rk4,
        "run_lsed_normalized_rk4_1ms": m_rk4["lsed_normalized"],
        "run_breakdown_s": {"simulate": t_sim, "metrics": t_metrics,
                            "other": max(med - t_sim - t_metrics, 0.0)},
        "_scenario": scn,
    }


# ------------------------------------------------------------------------------------------
# 3. The "without this tool" baseline
# ------------------------------------------------------------------------------------------


class SympyBaseline:
    """The coupled model from sympy (lambdify of M and F, numbers substituted) + solve per call.

    ``plant_rhs(s, u)`` is ds/dt of the 8 plant states; ``closed_loop(t, z)`` the feed-forward
    closed loop (3.51) over the extended state z = [8 states, int e_x, int e_y], written as plain
    Python/numpy, for ``scipy.integrate.solve_ivp``.
    """

    def __init__(self, params: PlantParameters | None = None, axle_order: str = "beta_outer"):
        import sympy as sp

        from ballplate_cli.model import derivation as d
        from ballplate_cli.model.codegen import STATE_NAMES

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
        traj = SimpleNamespace(t=sol.t, state=Z[:, :8], torque=self.torques(scn, sol.t, Z),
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


# ------------------------------------------------------------------------------------------
# 4. Sweep throughput
# ------------------------------------------------------------------------------------------


#: Rose curves (n, d) of the item-4 sweep.
SWEEP_CURVES = ((2, 1), (3, 1))


def sweep_configs(periods, controllers=("integral", "sliding_mode", "feedforward"),
                  curves=SWEEP_CURVES) -> list[dict]:
    """Resolved config dicts: every curve x controller x period on the coupled plant."""
    from ballplate_cli.config.schema import config_from_dict

    out = []
    for n, d in curves:
        for kind in controllers:
            for T in periods:
                raw = {"name": f"bench_{n}_{d}_{kind}_{T:g}", "plant": {"model": "coupled"},
                       "controller": {"kind": kind, "tau": None},
                       "setpoint": {"kind": "rose", "n": n, "d": d, "r": 0.15, "period": float(T)}}
                out.append(config_from_dict(raw, source="<bench>").resolved())
    return out


def _sweep_once(configs, backend: str, jobs: int) -> float:
    from ballplate_cli.runner import run_config
    from ballplate_cli.study.sweep import run_sweep

    with tempfile.TemporaryDirectory(prefix="ballplate_bench_sweep_") as tmp:
        t0 = time.perf_counter()
        df = run_sweep(configs, run_config, Path(tmp) / "out", jobs=jobs, backend=backend,
                       progress="off", csv_interval=1e9)
        wall = time.perf_counter() - t0
    if len(df) != len(configs):
        raise RuntimeError(f"sweep produced {len(df)} rows for {len(configs)} configs")
    return wall


def bench_sweep(periods, reps: int, with_loky1: bool) -> dict:
    configs = sweep_configs(periods)
    n = len(configs)
    # Warm-up: this process (serial) and the two loky workers (joblib reuses its executor).
    _sweep_once(configs[:1], "serial", 1)
    _sweep_once(configs[: min(4, n)], "loky", 2)
    w1 = [_sweep_once(configs, "serial", 1) for _ in range(reps)]
    w2 = [_sweep_once(configs, "loky", 2) for _ in range(reps)]
    res = {
        "sweep_runs": n,
        "sweep_periods": list(periods),
        "sweep_wall_s_jobs1": statistics.median(w1),
        "sweep_wall_s_jobs2": statistics.median(w2),
        "sweep_runs_per_s_jobs1": n / statistics.median(w1),
        "sweep_runs_per_s_jobs2": n / statistics.median(w2),
    }
    res["scaling_2_workers"] = res["sweep_runs_per_s_jobs2"] / res["sweep_runs_per_s_jobs1"]
    if with_loky1:
        _sweep_once(configs[:2], "loky", 1)
        wl = [_sweep_once(configs, "loky", 1) for _ in range(reps)]
        res["sweep_runs_per_s_loky_jobs1"] = n / statistics.median(wl)
    return res


#: Thread-count variables that make OpenBLAS/OpenMP/MKL single-threaded.
BLAS1_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def bench_sweep_blas1(periods, reps: int) -> dict:
    """:func:`bench_sweep` in a fresh interpreter with BLAS threads pinned to one.

    With the default environment a serial sweep runs the tiny LQR solves of every run's gain
    design with multi-threaded OpenBLAS (two threads fighting over two busy cores), while joblib
    pins each of two loky workers to one thread; that alone makes jobs=2 look more than twice
    as fast. Pinning both sides to one thread measures the parallel machinery like for like.
    """
    cmd = [sys.executable, "-m", "ballplate_cli.bench", "--sweep-only",
           "--sweep-periods", ",".join(f"{T:g}" for T in periods), "--sweep-reps", str(reps)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO_ROOT,
                       env={**os.environ, **BLAS1_ENV})
    if r.returncode != 0:
        return {"sweep_blas1_note": "failed: " + (r.stderr or r.stdout)[-400:]}
    sub = json.loads(r.stdout.strip().splitlines()[-1])
    return {f"{k}_blas1": v for k, v in sub.items()
            if k.startswith(("sweep_runs_per_s", "sweep_wall_s", "scaling"))}


# ------------------------------------------------------------------------------------------
# 5. Studies end to end
# ------------------------------------------------------------------------------------------


def _study_command() -> list[str]:
    script = Path(sys.executable).parent / "ballplate"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "ballplate_cli.cli"]


def studies_available() -> str | None:
    """None if the studies can run, else the reason they cannot."""
    missing = [f for f in STUDY_FILES if not (REPO_ROOT / f).is_file()]
    if missing:
        return f"study files missing: {', '.join(missing)}"
    if importlib.util.find_spec("ballplate_cli.study.spec") is None:
        return "ballplate_cli.study.spec is not there yet"
    r = subprocess.run(_study_command() + ["study", "--help"], capture_output=True, text=True,
                       cwd=REPO_ROOT)
    if r.returncode != 0:
        return "the `ballplate study` command is not available: " + (r.stderr or r.stdout)[-300:]
    return None


def numba_cache_files() -> list[Path]:
    """The package's numba cache files (``__pycache__/*.nbi``, ``*.nbc`` under ballplate_cli/)."""
    return sorted(p for pat in ("*.nbi", "*.nbc") for p in PACKAGE_DIR.rglob(pat)
                  if "__pycache__" in p.parts)


def _studies_once() -> float:
    """Both studies as subprocesses into a temp dir; wall time [s]."""
    cmd = _study_command()
    with tempfile.TemporaryDirectory(prefix="ballplate_bench_study_") as tmp:
        t0 = time.perf_counter()
        for f in STUDY_FILES:
            out = Path(tmp) / Path(f).stem
            r = subprocess.run(cmd + ["study", f, "--out", str(out)], capture_output=True,
                               text=True, cwd=REPO_ROOT)
            if r.returncode != 0:
                raise RuntimeError(f"`ballplate study {f}` failed (exit {r.returncode}): "
                                   + (r.stderr or r.stdout)[-500:])
        return time.perf_counter() - t0


def bench_studies(reps: int, verbose: bool) -> dict:
    reason = studies_available()
    if reason is not None:
        return {"studies_warm_s": None, "studies_cold_s": None, "studies_note": "skipped: " + reason}
    try:
        _log(verbose, "  studies: warming the numba cache")
        if not numba_cache_files():
            _studies_once()  # nothing cached at all: the first pass fills the cache
        warm = []
        for k in range(reps):
            warm.append(_studies_once())
            _log(verbose, f"  studies warm {k + 1}/{reps}: {warm[-1]:.1f} s")
        cold, deleted = [], []
        for k in range(reps):
            files = numba_cache_files()
            for p in files:
                p.unlink(missing_ok=True)
            deleted.append(len(files))
            cold.append(_studies_once())
            _log(verbose, f"  studies cold {k + 1}/{reps}: {cold[-1]:.1f} s "
                          f"({len(files)} cache files deleted)")
    except RuntimeError as exc:
        return {"studies_warm_s": None, "studies_cold_s": None, "studies_note": f"failed: {exc}"}
    return {
        "studies_warm_s": statistics.median(warm),
        "studies_cold_s": statistics.median(cold),
        "studies_warm_all_s": warm,
        "studies_cold_all_s": cold,
        "studies_cache_files_deleted": deleted,
        "studies_note": "ballplate study " + " + ".join(STUDY_FILES) + " (default --jobs)",
    }


# ------------------------------------------------------------------------------------------
# Driver, verdicts, table
# ------------------------------------------------------------------------------------------


def verdicts(res: dict) -> dict:
    out = {}
    for key, (op, thr, desc) in TARGETS.items():
        v = res.get(key)
        if v is None:
            out[key] = {"target": f"{op} {thr:g}", "verdict": "n/a", "margin": None, "what": desc}
            continue
        ok = v >= thr if op == ">=" else v < thr
        margin = v / thr if op == ">=" else thr - v  # ratio to target / seconds to spare
        out[key] = {"target": f"{op} {thr:g}", "verdict": "PASS" if ok else "MISS",
                    "margin": margin, "what": desc}
    return out


def run_benchmarks(quick: bool = False, skip_studies: bool = False, out: str | os.PathLike | None = DEFAULT_OUT,
                   study_reps: int | None = None, verbose: bool = True) -> dict:
    """Run every benchmark, write ``out`` (JSON; None = don't write) and return the results."""
    reps = {
        "rhs": 3 if quick else 7,
        "run": 3 if quick else 9,
        "baseline": 1 if quick else 3,
        "sweep": 1 if quick else 3,
        "studies": 0 if (quick or skip_studies) else (study_reps or 2),
    }
    n_calls = 20_000 if quick else 200_000
    periods = (3.0, 3.5) if quick else tuple(5.0 + 0.5 * k for k in range(11))
    t_start = time.perf_counter()
    res: dict = {
        "quick": quick,
        "repetitions": reps,
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},
    }
    _log(verbose, "1/5 right-hand sides")
    res.update(bench_rhs(n_calls, reps["rhs"]))
    _log(verbose, "2/5 one closed-loop run")
    run = bench_run(reps["run"])
    scn = run.pop("_scenario")
    res.update(run)
    _log(verbose, "3/5 solve_ivp + sympy baseline (tolerance search, then timing)")
    res.update(bench_baseline(scn, res["run_lsed_normalized"], reps["baseline"], quick))
    # Ours again, right after the baseline, so the ratio compares like with like.
    from ballplate_cli.runner import run_scenario

    ours_again, _, _ = _timed(lambda: run_scenario(scn), reps["run"])
    res["run_s_after_baseline"] = ours_again
    res["speedup_vs_baseline"] = res["baseline_run_s"] / statistics.median([res["run_s"], ours_again])
    # Like for like solver settings: our dopri5 at the baseline's chosen tolerances.
    from ballplate_cli.loop.scenario import make_scenario

    b = res["baseline"]
    scn_tol = make_scenario(kind=RUN_KIND, period=RUN_PERIOD, rtol=b["rtol"], atol=b["atol"])
    _, m_tol = run_scenario(scn_tol)
    t_tol, _, _ = _timed(lambda: run_scenario(scn_tol), reps["run"])
    res["run_s_baseline_tolerance"] = t_tol
    res["run_lsed_normalized_baseline_tolerance"] = m_tol["lsed_normalized"]
    res["speedup_same_tolerance"] = res["baseline_run_s"] / t_tol
    _log(verbose, "4/5 sweep throughput")
    res.update(bench_sweep(periods, reps["sweep"], with_loky1=not quick))
    if not quick:
        _log(verbose, "    again with BLAS threads pinned to 1 (subprocess)")
        res.update(bench_sweep_blas1(periods, reps["sweep"]))
    if reps["studies"]:
        _log(verbose, "5/5 studies end to end")
        res.update(bench_studies(reps["studies"], verbose))
    else:
        why = "--quick" if quick else "--skip-studies"
        res.update({"studies_warm_s": None, "studies_cold_s": None, "studies_note": f"skipped ({why})"})
    res["machine"]["loadavg_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    res["bench_wall_s"] = time.perf_counter() - t_start
    res["targets"] = verdicts(res)
    res = _clean(res)
    if out is not None:
        Path(out).write_text(json.dumps(res, indent=2) + "\n")
    return res


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def format_table(res: dict) -> str:
    r = res["repetitions"]
    b = res["baseline"]
    bd = res["run_breakdown_s"]
    lines = []
    add = lines.append
    m = res["machine"]
    add(f"ballplate bench ({'quick' if res['quick'] else 'full'}; {m['cpu_count']} CPUs; load avg "
        f"{m['loadavg_start'][0]:.2f} -> {m['loadavg_end'][0]:.2f}). Values are medians of the "
        "repetitions shown.")
    add("")
    add(f"{'measurement':<52} {'value':>14}  {'unit':<10} reps")
    add("-" * 86)

    def row(name, value, spec, unit, reps=""):
        add(f"{name:<52} {_fmt(value, spec):>14}  {unit:<10} {reps}")

    nc = res["rhs_calls_per_rep"]
    for k, model in enumerate(("coupled", "decoupled", "linear")):
        row(f"{'1.' if k == 0 else '  '} RHS {model}, compiled loop", res["rhs_us"][model], ".4f",
            "us/call", f"{r['rhs']} x {nc} calls")
    if "rhs_us_ws" in res:
        row("   RHS coupled, scratch-array form (coupled_rhs_ws)", res["rhs_us_ws"]["coupled"],
            ".4f", "us/call", f"{r['rhs']} x {nc} calls")
    row("   loop overhead (no call)", res["rhs_loop_overhead_us"], ".4f", "us/iter", f"{r['rhs']}")
    for model in ("coupled", "decoupled", "linear"):
        row(f"   RHS {model}, one call from Python", res["rhs_python_call_us"][model], ".3f",
            "us/call", f"{r['rhs']} x {res['rhs_python_calls_per_rep']} calls")
    row(f"2. one closed-loop run (ff, coupled, T_r=6 s, {res['run_method']} default)", res["run_s"], ".4f", "s", f"{r['run']}")
    row(f"   - simulate ({res['run_steps']} accepted steps)", bd["simulate"], ".4f", "s", f"{r['run']}")
    row("   - metrics", bd["metrics"], ".4f", "s", f"{r['run']}")
    row("   same run, fixed-step rk4 at dt = 1 ms", res["run_s_rk4_1ms"], ".4f", "s", f"{r['run']}")
    row("   run again, after the baseline", res["run_s_after_baseline"], ".4f", "s", f"{r['run']}")
    row(f"3. baseline solve_ivp RK45 rtol={b['rtol']:g} atol={b['atol']:g}", res["baseline_run_s"],
        ".3f", "s", f"{r['baseline']}")
    row("   baseline RHS evaluations", b["nfev"], "d", "calls")
    row("   baseline cost per RHS evaluation", b["us_per_rhs_call"], ".1f", "us/call")
    row("   one-time: derive_coupled_kane (sympy)", b["derive_s"], ".2f", "s", "1")
    row("   one-time: subs + lambdify (excluded)", b["lambdify_s"], ".2f", "s", "1")
    row(f"   LSED_norm ours ({res['run_method']})", b["ours_lsed_normalized"] * 1e3, ".6f", "mm")
    row("   LSED_norm baseline", b["lsed_normalized"] * 1e3, ".6f", "mm")
    row("   relative difference (required <= 0.5 %)", b["lsed_rel_diff"] * 100, ".4f", "%")
    row("   speedup baseline / ours", res["speedup_vs_baseline"], ".1f", "x")
    if "speedup_same_tolerance" in res:
        row(f"   ours (dopri5) at the baseline's rtol={b['rtol']:g}, atol={b['atol']:g}",
            res["run_s_baseline_tolerance"], ".4f", "s", f"{r['run']}")
        row("   speedup at the same tolerances", res["speedup_same_tolerance"], ".1f", "x")
    row(f"4. sweep, {res['sweep_runs']} runs, jobs=1 (serial)", res["sweep_runs_per_s_jobs1"],
        ".2f", "runs/s", f"{r['sweep']}")
    if "sweep_runs_per_s_loky_jobs1" in res:
        row("   sweep, jobs=1 (loky, for reference)", res["sweep_runs_per_s_loky_jobs1"], ".2f",
            "runs/s", f"{r['sweep']}")
    row(f"   sweep, {res['sweep_runs']} runs, jobs=2 (loky)", res["sweep_runs_per_s_jobs2"], ".2f",
        "runs/s", f"{r['sweep']}")
    row("   scaling rate(2) / rate(1)", res["scaling_2_workers"], ".2f", "x")
    if "scaling_2_workers_blas1" in res:
        row("   jobs=1 (serial), BLAS threads pinned to 1", res["sweep_runs_per_s_jobs1_blas1"],
            ".2f", "runs/s", f"{r['sweep']}")
        row("   jobs=2 (loky), BLAS threads pinned to 1", res["sweep_runs_per_s_jobs2_blas1"],
            ".2f", "runs/s", f"{r['sweep']}")
        row("   scaling, BLAS threads pinned to 1", res["scaling_2_workers_blas1"], ".2f", "x")
    row("5. studies chapter4 + appendix_a, warm cache", res["studies_warm_s"], ".1f", "s",
        f"{r['studies'] or ''}")
    row("   same, cold (numba cache deleted)", res["studies_cold_s"], ".1f", "s",
        f"{r['studies'] or ''}")
    add(f"   note: {res['studies_note']}")
    add("")
    add("baseline tolerance search (atol = 1e-3 rtol; loosest that agrees within 0.5 % is used):")
    for s in b["search"]:
        add(f"   rtol={s['rtol']:<7g} LSED_norm={s['lsed_normalized'] * 1e3:.6f} mm  "
            f"diff={s['rel_diff'] * 100:8.4f} %  nfev={s['nfev']:6d}  {s['wall_s']:.3f} s"
            f"  {'agrees' if s['agrees'] else 'DISAGREES'}")
    add("")
    add("targets:")
    for key, v in res["targets"].items():
        if v["margin"] is None:
            margin = ""
        elif v["target"].startswith(">="):
            margin = f"(value is {v['margin']:.2f} x the target)"
        elif v["margin"] >= 0:
            margin = f"({v['margin']:.1f} s to spare)"
        else:
            margin = f"({-v['margin']:.1f} s over)"
        add(f"   {v['verdict']:<5} {v['what']:<58} {margin}")
    add("")
    add(f"total bench time {res['bench_wall_s']:.0f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ballplate_cli.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, smaller sweep, no studies")
    ap.add_argument("--skip-studies", action="store_true", help="skip item 5 (studies end to end)")
    ap.add_argument("--study-reps", type=int, default=None, help="repetitions of warm and of cold studies (default 2)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"JSON output (default {DEFAULT_OUT})")
    ap.add_argument("--sweep-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--sweep-periods", default="3,4,5,6,7,8", help=argparse.SUPPRESS)
    ap.add_argument("--sweep-reps", type=int, default=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.sweep_only:  # internal: item 4 alone, one JSON line on stdout
        periods = [float(v) for v in args.sweep_periods.split(",")]
        print(json.dumps(_clean(bench_sweep(periods, args.sweep_reps, with_loky1=False))))
        return 0
    res = run_benchmarks(quick=args.quick, skip_studies=args.skip_studies, out=args.out,
                         study_reps=args.study_reps)
    print(format_table(res))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
