"""The hand-written reference loop the performance targets are stated against.

A minimal fixed-step classical RK4 loop, written by hand for the runs of the Chapter 4 and
Appendix A studies and of the item-4 short-run sweep: the coupled plant with the beta axle
outer (the generated right-hand side :func:`ballplate_cli.model.plant.coupled_beta_outer`, the
code the engine calls), the controllers ``integral`` (3.10), ``sliding_mode`` (3.30, global
measurement; its model terms P, h, f, g from the generated code, like the engine's law),
``feedforward`` (3.51) and ``feedforward_off`` written inline, the setpoint evaluated at every
stage by the compiled evaluator (:func:`ballplate_cli.setpoints.compiled.setpoint_eval`), the
torque clipped at ``torque_max``, and the failure checks (non-finite state, plate angle beyond
90 degrees or rates beyond 1e3: diverged; the ball beyond the half-width: off the plate) after
every step. No recording, no adaptive step, no components.

The loop computes the normalized LSED (2.4) itself, as the studies report it: the step is
``1 / (30 m)`` s (``m`` steps per 30 Hz sample), so each sample instant k / 30 s of the
steady-state window (the last ``n_periods - discard_periods`` periods, both ends included) is
a step end; there the distance of the ball (x, y) from the un-smoothed rose curve (ERRATA item
1, written inline) is summed. ``m`` = :data:`STEPS_PER_SAMPLE` (h = 1/300 s) for the studies
and the sweep: the coarsest step at which the loop's LSED error against the converged value is,
over the studies' runs, on par with the project's default runs (:func:`reference_step_study`
measures both). The one-run comparison picks its step per run instead, at equal accuracy
(:func:`equal_accuracy_steps`).

The inputs of a run (setpoint coefficients, LQR gains) come from the package's scenario
builder (:func:`ballplate_cli.loop.scenario.make_scenario`), like the floor's; their cost is
timed apart (``prepare_s``) and is part of the reference's time.

:func:`reference_studies` runs every run of both studies through the loop on two threads
(joblib's threading backend; the compiled loop releases the GIL) and compares each run's
status and normalized LSED with the project's ``runs.csv`` values (:func:`compare_lsed`).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Sequence

import numpy as np
from numba import njit

from ballplate_cli.model import plant
from ballplate_cli.setpoints.compiled import SCRATCH, setpoint_eval

#: Controller codes of the loop.
KINDS = {"integral": 0, "sliding_mode": 1, "feedforward": 2, "feedforward_off": 3}
#: Metric sample rate of the studies [Hz] (``metrics.sample_rate``).
SAMPLE_RATE = 30.0
#: Steps per metric sample: h = 1 / (30 * 10) s.
STEPS_PER_SAMPLE = 10
#: Run statuses of the loop (0, 1, 2), as the project names them.
STATUSES = ("stable", "diverged", "off_plate")
#: Relative LSED agreement a run must meet to count as agreeing (:func:`compare_lsed`).
LSED_RTOL = 1e-3


@njit(cache=True, nogil=True)
def _closed_loop(t, z, kind, sp, K, smc, tmax, p, tab, u, dz, ws, wl):
    """dz/dt of the closed loop (8 plant states + 2 position-error integrals)."""
    setpoint_eval(t, sp, tab, ws)
    if kind == 1:  # sliding mode (3.30), y measured as the ball's base-frame position
        lam, k_bl, bl_sat = smc[0], smc[1], smc[2]
        plant.ball_global(z, p, 0, wl)
        gx, gy, gxd, gyd = wl[0], wl[1], wl[2], wl[3]
        for i in range(2):
            if i == 0:
                plant.sliding_terms_axis1(z[0], z[1], z[2], z[3], lam, p, wl)
            else:
                plant.sliding_terms_axis2(z[4], z[5], z[6], z[7], lam, p, wl)
            P0, P1, hh = wl[0], wl[1], wl[2]
            y, yd = (gx, gxd) if i == 0 else (gy, gyd)
            s = (tab[6 * i + 1] - yd) + lam * (tab[6 * i] - y)
            if i == 0:
                plant.decoupled_axis1(z[0], z[1], z[2], z[3], 0.0, p, wl)
            else:
                plant.decoupled_axis2(z[4], z[5], z[6], z[7], 0.0, p, wl)
            f0, f1 = wl[0], wl[1]
            if i == 0:
                plant.decoupled_axis1(z[0], z[1], z[2], z[3], 1.0, p, wl)
            else:
                plant.decoupled_axis2(z[4], z[5], z[6], z[7], 1.0, p, wl)
            pg = P0 * (wl[0] - f0) + P1 * (wl[1] - f1)
            pf = P0 * f0 + P1 * f1
            ks = min(max(k_bl * s, -bl_sat), bl_sat)
            v = -(tab[6 * i + 2] + lam * tab[6 * i + 1] + hh + pf) / pg - ks / pg
            u[i] = min(max(v, -tmax), tmax)
    else:
        for i in range(2):
            o = 4 * i
            r = 6 * i
            if kind == 0:  # integral action (3.10): the angle regulated to zero
                v = -(K[i, 0] * z[8 + i] + K[i, 1] * (tab[r] - z[o])
                      + K[i, 2] * (tab[r + 1] - z[o + 1]) + K[i, 3] * z[o + 2]
                      + K[i, 4] * z[o + 3])
            else:  # feed-forward (3.51); kind 3 drops the feed-forward torque
                v = K[i, 0] * z[8 + i] + K[i, 1] * (tab[r] - z[o]) \
                    + K[i, 2] * (tab[r + 1] - z[o + 1]) + K[i, 3] * (tab[r + 3] - z[o + 2]) \
                    + K[i, 4] * (tab[r + 4] - z[o + 3])
                if kind == 2:
                    v += tab[r + 5]
            u[i] = min(max(v, -tmax), tmax)
    plant.coupled_beta_outer(z, u, p, dz)
    dz[8] = tab[0] - z[0]
    dz[9] = tab[6] - z[4]


@njit(cache=True, nogil=True)
def _rk4_step(t, h, z, kind, sp, K, smc, tmax, p, tab, u, k1, k2, k3, k4, zt, ws, wl):
    _closed_loop(t, z, kind, sp, K, smc, tmax, p, tab, u, k1, ws, wl)
    for i in range(10):
        zt[i] = z[i] + 0.5 * h * k1[i]
    _closed_loop(t + 0.5 * h, zt, kind, sp, K, smc, tmax, p, tab, u, k2, ws, wl)
    for i in range(10):
        zt[i] = z[i] + 0.5 * h * k2[i]
    _closed_loop(t + 0.5 * h, zt, kind, sp, K, smc, tmax, p, tab, u, k3, ws, wl)
    for i in range(10):
        zt[i] = z[i] + h * k3[i]
    _closed_loop(t + h, zt, kind, sp, K, smc, tmax, p, tab, u, k4, ws, wl)
    for i in range(10):
        z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, nogil=True)
def _failed(z, half_width):
    """0 while the run goes on, 1 diverged, 2 off the plate."""
    for i in range(10):
        if not math.isfinite(z[i]):
            return 1
    if abs(z[2]) > 0.5 * math.pi or abs(z[6]) > 0.5 * math.pi:
        return 1
    if abs(z[1]) > 1e3 or abs(z[3]) > 1e3 or abs(z[5]) > 1e3 or abs(z[7]) > 1e3:
        return 1
    if abs(z[0]) > half_width or abs(z[4]) > half_width:
        return 2
    return 0


@njit(cache=True, nogil=True)
def reference_run(z0, t_end, m, fs, k0, k1, kind, sp, K, smc, tmax, p, half_width, rose):
    """One run: fixed-step RK4 from ``z0`` over [0, ``t_end``] with h = 1 / (``fs`` ``m``).

    The samples k = ``k0`` .. ``k1`` (at k / ``fs`` s, step k ``m``) are compared with the rose
    curve ``rose`` = [r, n/d, omega]: x_d = r/2 (cos((k+1) w t) + cos((k-1) w t)), y_d = r/2
    (sin((k+1) w t) - sin((k-1) w t)). Returns (status, normalized LSED (NaN unless stable),
    RK4 steps taken, time the run ended [s]).
    """
    z = z0.copy()
    zt = np.empty(10)
    k1v = np.empty(10)
    k2v = np.empty(10)
    k3v = np.empty(10)
    k4v = np.empty(10)
    tab = np.empty(12)
    u = np.empty(2)
    ws = np.empty(SCRATCH)
    wl = np.empty(8)
    h = 1.0 / (fs * m)
    n_full = int(math.floor(t_end / h + 1e-9))
    r, kk, w = rose[0], rose[1], rose[2]
    acc = 0.0
    count = 0
    status = 0
    steps = 0
    for step in range(n_full + 1):
        if step % m == 0:
            k = step // m
            if k0 <= k <= k1:
                th = w * (k / fs)
                xd = 0.5 * r * (math.cos((kk + 1.0) * th) + math.cos((kk - 1.0) * th))
                yd = 0.5 * r * (math.sin((kk + 1.0) * th) - math.sin((kk - 1.0) * th))
                acc += math.sqrt((z[0] - xd) ** 2 + (z[4] - yd) ** 2)
                count += 1
        if step == n_full:
            break
        _rk4_step(step * h, h, z, kind, sp, K, smc, tmax, p, tab, u, k1v, k2v, k3v, k4v, zt, ws, wl)
        steps += 1
        status = _failed(z, half_width)
        if status != 0:
            return status, math.nan, steps, (step + 1) * h
    rest = t_end - n_full * h
    if rest > 1e-9 * h:  # the last, shorter step to t_end (the run must survive it too)
        _rk4_step(n_full * h, rest, z, kind, sp, K, smc, tmax, p, tab, u, k1v, k2v, k3v, k4v,
                  zt, ws, wl)
        steps += 1
        status = _failed(z, half_width)
        if status != 0:
            return status, math.nan, steps, t_end
    if count == 0:
        return status, math.nan, steps, t_end
    return status, acc / count, steps, t_end


# ------------------------------------------------------------------------------------------
# A run's inputs from its resolved config
# ------------------------------------------------------------------------------------------

#: Top-level keys of a resolved config the reference understands (anything else: not its run).
_KNOWN_KEYS = {"name", "plant", "controller", "setpoint", "initial_state", "duration",
               "integrator", "metrics", "output", "seed"}


def _unsupported(cfg: dict) -> str | None:
    """Why the reference loop cannot run ``cfg`` (a resolved config), or None."""
    extra = sorted(k for k, v in cfg.items() if k not in _KNOWN_KEYS and v not in (None, [], {}))
    if extra:
        return f"config sections {extra}"
    pl, c, sp = cfg["plant"], cfg["controller"], cfg["setpoint"]
    checks = [
        (pl.get("model") == "coupled", f"plant.model {pl.get('model')!r}"),
        (pl.get("axle_order", "beta_outer") == "beta_outer", "plant.axle_order"),
        (pl.get("plate_edge", True) is True, "plant.plate_edge"),
        (not pl.get("randomize") and not pl.get("friction"), "plant randomize/friction"),
        (c.get("kind") in KINDS, f"controller.kind {c.get('kind')!r}"),
        (c.get("sample_rate") is None, "controller.sample_rate"),
        (c.get("recovery", "none") in (None, "none"), "controller.recovery"),
        (not c.get("model_params"), "controller.model_params"),
        ((c.get("sliding") or {}).get("measurement", "global") == "global",
         "controller.sliding.measurement"),
        (sp.get("kind") == "rose", f"setpoint.kind {sp.get('kind')!r}"),
        ((cfg.get("metrics") or {}).get("reference", "desired") == "desired", "metrics.reference"),
    ]
    bad = [what for ok, what in checks if not ok]
    return ", ".join(bad) if bad else None


def reference_arguments(cfg: dict, m: int = STEPS_PER_SAMPLE) -> tuple:
    """The positional arguments of :func:`reference_run` for a resolved run config."""
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.model.params import PlantParameters
    from ballplate_cli.runner import steady_state_window
    from ballplate_cli.setpoints.setpoint import rose_closing_angle

    why = _unsupported(cfg)
    if why is not None:
        raise ValueError(f"the reference loop does not run this config: {why}")
    c, sp = cfg["controller"], cfg["setpoint"]
    g = c.get("gains") or {}
    sl = c.get("sliding") or {}
    params = PlantParameters(**cfg["plant"].get("params", {}))
    scn = make_scenario(kind=c["kind"], n=sp["n"], d=sp["d"], r=sp["r"], period=sp["period"],
                        tau=c.get("tau"), smoothing=c.get("smoothing", "componentwise"),
                        x0=cfg.get("initial_state") or (0.075, 0, 0, 0, 0.075, 0, 0, 0),
                        duration=cfg.get("duration"), params=params, Q=g.get("Q"),
                        R=g.get("R"), K1=g.get("K1"), K2=g.get("K2"),
                        lam=sl.get("lam", 2.0), k_bl=sl.get("k_bl", 100.0),
                        bl_size=sl.get("bl_size", 0.001))
    metrics = cfg.get("metrics") or {}
    fs = float(metrics.get("sample_rate", SAMPLE_RATE))
    _, start, end = steady_state_window(scn, metrics.get("discard_periods", 2))
    k0 = math.ceil(start * fs * (1.0 - 1e-9))
    k1 = math.floor(min(end, scn.duration) * fs * (1.0 + 1e-9))
    rose = np.array([sp["r"], sp["n"] / sp["d"], rose_closing_angle(sp["n"], sp["d"]) / sp["period"]])
    z0 = np.zeros(10)
    z0[:8] = scn.x0
    smc = np.array([scn.smc["lam"], scn.smc["k_bl"], scn.smc["k_bl"] * scn.smc["bl_size"]])
    return (z0, float(scn.duration), int(m), fs, int(k0), int(k1), KINDS[scn.kind],
            scn.setpoint.packed, np.ascontiguousarray(scn.gains.matrix(), dtype=float), smc,
            float(params.torque_max), params.vector(), float(params.half_width), rose)


def run_reference(cfg: dict, m: int = STEPS_PER_SAMPLE) -> dict:
    """One resolved run config through the loop: status, normalized LSED, RK4 steps."""
    status, lsed, steps, t = reference_run(*reference_arguments(cfg, m))
    return {"status": STATUSES[status], "lsed_normalized": lsed, "steps": int(steps),
            "end_time": t}


# ------------------------------------------------------------------------------------------
# The studies' runs
# ------------------------------------------------------------------------------------------

def study_runs(study_files: Sequence[str], tables: dict | None = None) -> list[dict]:
    """Resolved configs of every run of the studies: the grid, and the stability-edge
    refinement runs the study adds from its grid's statuses. ``tables`` (study file ->
    the project's runs table) gives those statuses; without it (or for a study missing from
    it) the refinement follows the reference loop's own statuses."""
    import pandas as pd

    from ballplate_cli.study.expansion import refinement_configs, study_configs
    from ballplate_cli.study.spec import load_study
    from ballplate_cli.sweep_engine.guard import resolve_all

    out = []
    for f in study_files:
        st = load_study(f)
        grid, _ = study_configs(st)
        grid = resolve_all(grid, str(f))
        out += grid
        if not st.refine_edges:
            continue
        df = (tables or {}).get(f)
        if df is None:
            res = [run_reference(c) for c in grid]
            df = pd.DataFrame([{**_swept(c), "status": r["status"]} for c, r in zip(grid, res)])
        else:  # the grid's rows: the refinement was chosen from them (the table has both)
            grid_periods = np.round(np.asarray(st.periods, float), 9)
            df = df[np.isin(df["setpoint.period"].to_numpy(float).round(9), grid_periods)]
        out += resolve_all(refinement_configs(st, df), str(f))
    return out


def _swept(cfg: dict) -> dict:
    """The runs.csv columns that identify a study run."""
    return {"controller.kind": cfg["controller"]["kind"], "setpoint.n": cfg["setpoint"]["n"],
            "setpoint.d": cfg["setpoint"]["d"], "setpoint.period": float(cfg["setpoint"]["period"])}


def run_many(configs: Sequence[dict], jobs: int = 2, m: int = STEPS_PER_SAMPLE) -> dict:
    """Every config through the loop on ``jobs`` threads (joblib threading backend).

    The inputs are prepared first, in this thread (``prepare_s``), then the compiled loop runs
    them on the threads (``loop_s``; it releases the GIL). Returns the results in order, the
    two times and their sum ``wall_s``.
    """
    from joblib import Parallel, delayed

    t0 = time.perf_counter()
    args = [reference_arguments(c, m) for c in configs]
    t1 = time.perf_counter()
    if jobs <= 1:
        raw = [reference_run(*a) for a in args]
    else:
        raw = Parallel(n_jobs=jobs, backend="threading")(delayed(reference_run)(*a) for a in args)
    t2 = time.perf_counter()
    results = [{"status": STATUSES[s], "lsed_normalized": v, "steps": int(n), "end_time": t}
               for s, v, n, t in raw]
    return {"results": results, "prepare_s": t1 - t0, "loop_s": t2 - t1, "wall_s": t2 - t0,
            "steps": int(sum(r["steps"] for r in results))}


def warm_up() -> None:
    """Compile (or load) the loop and start joblib's threads: a tiny run per controller."""
    cfgs = short_run_configs(1, kinds=tuple(KINDS), duration=0.1)
    run_many(cfgs, jobs=2)


def reference_studies(study_files: Sequence[str] | None = None, tables: dict | None = None,
                      jobs: int = 2, m: int = STEPS_PER_SAMPLE, reps: int = 1) -> dict:
    """All runs of the studies through the loop on ``jobs`` threads.

    Returns ``wall_s`` (median of ``reps``; ``wall_all_s`` every repetition, with its
    ``prepare_s`` and ``loop_s`` parts), ``runs`` (the run table: swept fields, status,
    normalized LSED, steps) and, when ``tables`` holds the project's runs tables,
    ``agreement`` (:func:`compare_lsed`).
    """
    import pandas as pd

    from benchmarks.common import STUDY_FILES

    files = tuple(study_files or STUDY_FILES)
    configs = study_runs(files, tables)
    warm_up()
    walls, parts, out = [], [], None
    for _ in range(max(1, reps)):
        out = run_many(configs, jobs, m)
        walls.append(out["wall_s"])
        parts.append((out["prepare_s"], out["loop_s"]))
    rows = [{**_swept(c), "status": r["status"], "lsed_normalized": r["lsed_normalized"],
             "steps": r["steps"]} for c, r in zip(configs, out["results"])]
    runs = pd.DataFrame(rows)
    res = {"wall_s": statistics.median(walls), "wall_all_s": walls,
           "prepare_all_s": [p for p, _ in parts], "loop_all_s": [lp for _, lp in parts],
           "n_runs": len(configs), "steps": out["steps"], "steps_per_sample": m,
           "dt": 1.0 / (SAMPLE_RATE * m), "jobs": jobs, "runs": runs}
    if tables:
        project = pd.concat([tables[f] for f in files if f in tables], ignore_index=True)
        res["agreement"] = compare_lsed(runs, project)
    return res


def compare_lsed(ours, project, rtol: float = LSED_RTOL) -> dict:
    """Per-run agreement of the reference's runs table ``ours`` with the project's ``project``
    (both with the swept fields, ``status`` and ``lsed_normalized``), matched on the swept
    fields.

    Returns the number of runs matched, how many have the same status, how many agree on
    stability (stable in both or failed in both: a run both loops see fail may fail
    ``diverged`` in one and ``off_plate`` in the other, their steps ending at different
    instants of the same fall), the relative LSED differences of the runs stable in both
    (``rel_diff`` quantiles and max, ``n_within`` within ``rtol``, the five ``largest``) and
    ``outliers``: every run whose status differs or whose LSED differs by more than ``rtol``,
    with both values and ``why`` (``stability``, ``failure status`` or ``lsed``; nothing is
    dropped).
    """
    import pandas as pd

    keys = ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period"]
    a = ours.copy()
    b = project.copy()
    for df in (a, b):
        df["setpoint.period"] = df["setpoint.period"].astype(float).round(9)
        df["setpoint.n"] = df["setpoint.n"].astype(int)
        df["setpoint.d"] = df["setpoint.d"].astype(int)
        df["lsed_normalized"] = pd.to_numeric(df["lsed_normalized"], errors="coerce")
    j = a.merge(b[keys + ["status", "lsed_normalized"]], on=keys, suffixes=("_ref", "_project"))
    same = j["status_ref"] == j["status_project"]
    stable_ref = j["status_ref"] == "stable"
    same_stability = stable_ref == (j["status_project"] == "stable")
    both = same & stable_ref
    rel = ((j["lsed_normalized_ref"] - j["lsed_normalized_project"]).abs()
           / j["lsed_normalized_project"].abs())[both]
    rel_sorted = np.sort(rel.to_numpy(float))
    bad = j[~same | (both & (rel > rtol).reindex(j.index, fill_value=False))]
    def why(r):
        if (r["status_ref"] == "stable") != (r["status_project"] == "stable"):
            return "stability"
        return "failure status" if r["status_ref"] != r["status_project"] else "lsed"

    outliers = [{"kind": r["controller.kind"], "n": int(r["setpoint.n"]), "d": int(r["setpoint.d"]),
                 "period": float(r["setpoint.period"]), "why": why(r),
                 "status_ref": r["status_ref"], "status_project": r["status_project"],
                 "lsed_ref": _num(r["lsed_normalized_ref"]),
                 "lsed_project": _num(r["lsed_normalized_project"])}
                for _, r in bad.iterrows()]

    top = j[both].assign(rel=rel).nlargest(5, "rel")
    largest = [{"kind": r["controller.kind"], "n": int(r["setpoint.n"]), "d": int(r["setpoint.d"]),
                "period": float(r["setpoint.period"]), "rel_diff": float(r["rel"]),
                "lsed_ref": _num(r["lsed_normalized_ref"]),
                "lsed_project": _num(r["lsed_normalized_project"])} for _, r in top.iterrows()]

    def q(p):
        return float(np.quantile(rel_sorted, p)) if rel_sorted.size else None

    return {"n_ours": len(a), "n_project": len(b), "n_matched": len(j),
            "n_same_status": int(same.sum()), "n_same_stability": int(same_stability.sum()),
            "n_stable_both": int(both.sum()),
            "rtol": rtol, "n_within": int((rel_sorted <= rtol).sum()),
            "rel_diff": {"median": q(0.5), "p90": q(0.9), "p99": q(0.99),
                         "max": float(rel_sorted[-1]) if rel_sorted.size else None},
            "largest": largest, "outliers": outliers}


def _num(v):
    v = float(v)
    return None if math.isnan(v) else v


# ------------------------------------------------------------------------------------------
# Short runs (the 1,000-run sweep of item 4)
# ------------------------------------------------------------------------------------------

#: Controllers of the short-run sweep.
SHORT_KINDS = ("integral", "sliding_mode", "feedforward", "feedforward_off")


def short_run_configs(n_periods: int, kinds: Sequence[str] = SHORT_KINDS, t0: float = 3.0,
                      step: float = 0.004, duration: float | None = None) -> list[dict]:
    """Resolved configs of the short-run sweep: each of ``kinds`` x ``n_periods`` circle
    periods T_r = ``t0``, ``t0 + step``, ... on the coupled plant, each simulated for one
    period (``duration`` = T_r unless given) and measured over it (``discard_periods`` 0)."""
    from ballplate_cli.config import config_from_dict

    out = []
    for kind in kinds:
        for k in range(n_periods):
            T = round(t0 + k * step, 9)
            raw = {"name": f"short_{kind}_{T:g}", "plant": {"model": "coupled"},
                   "controller": {"kind": kind, "tau": None},
                   "setpoint": {"kind": "rose", "n": 1, "d": 1, "r": 0.15, "period": T},
                   "duration": float(duration or T), "metrics": {"discard_periods": 0}}
            out.append(config_from_dict(raw, source="<bench>").resolved())
    return out


# ------------------------------------------------------------------------------------------
# The step size
# ------------------------------------------------------------------------------------------

def converged_lsed(cfg: dict, rtol: float = 1e-10, atol: float = 1e-12) -> tuple[str, float]:
    """(status, normalized LSED) of the project's own loop at tight tolerances: the converged
    value the accuracies of both loops are measured against."""
    from ballplate_cli.runner import run_config

    tight = {**cfg, "integrator": {**cfg["integrator"], "method": "dopri5", "rtol": rtol,
                                   "atol": atol}}
    m = run_config(tight)
    return m["status"], float(m["lsed_normalized"])


def reference_step_study(configs: Sequence[dict], ms: Sequence[int] = (2, 3, 4, 5, 6, 8, 10, 15, 20)
                         ) -> dict:
    """How the loop's normalized LSED depends on its step: for each ``m`` (steps per 30 Hz
    sample), the relative differences from the project's default runs (``vs_project``) and from
    the converged values (``vs_converged``, :func:`converged_lsed`) over the runs of
    ``configs`` stable in all three; also the project's own default error (``project``)."""
    from ballplate_cli.runner import run_config

    rows = []
    for cfg in configs:
        proj = run_config(cfg)
        st, conv = converged_lsed(cfg)
        refs = [run_reference(cfg, m) for m in ms]
        if proj["status"] != "stable" or st != "stable" or any(r["status"] != "stable" for r in refs):
            continue
        rows.append((proj["lsed_normalized"], conv, [r["lsed_normalized"] for r in refs],
                     [r["steps"] for r in refs]))

    def stats(v):
        v = np.sort(np.abs(np.asarray(v, float)))
        return {"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9)),
                "max": float(v[-1])} if v.size else None

    out = {"n_runs": len(rows), "project": stats([p / c - 1 for p, c, _, _ in rows]), "by_m": {}}
    for j, m in enumerate(ms):
        out["by_m"][m] = {
            "dt": 1.0 / (SAMPLE_RATE * m),
            "steps_total": int(sum(s[j] for *_, s in rows)),
            "vs_project": stats([r[j] / p - 1 for p, _, r, _ in rows]),
            "vs_converged": stats([r[j] / c - 1 for _, c, r, _ in rows])}
    return out


# ------------------------------------------------------------------------------------------
# Timing against the project (the bench's items 2, 4 and 5)
# ------------------------------------------------------------------------------------------

def alternate(fa, fb, reps: int) -> tuple[list[float], list[float]]:
    """Wall times [s] of ``reps`` calls of ``fa()`` and of ``fb()``, called in turn (a, b, a,
    b, ...), so a change of the machine's load falls on both."""
    ta, tb = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        fa()
        t1 = time.perf_counter()
        fb()
        t2 = time.perf_counter()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
    return ta, tb


def bench_run_config(kind: str, period: float) -> dict:
    """The resolved config of the bench's one run (quadrifolium, coupled plant, defaults)."""
    from ballplate_cli.config import config_from_dict

    raw = {"name": f"bench_{kind}_{period:g}", "plant": {"model": "coupled"},
           "controller": {"kind": kind, "tau": None},
           "setpoint": {"kind": "rose", "n": 2, "d": 1, "r": 0.15, "period": float(period)}}
    return config_from_dict(raw, source="<bench>").resolved()


def equal_accuracy_steps(cfg: dict, target: float, m_max: int = 64, confirm: int = 3
                         ) -> tuple[int, dict]:
    """The fewest steps per 30 Hz sample ``m`` at which the loop's normalized LSED is within
    the relative error ``target`` of the converged value (:func:`converged_lsed`) and stays
    so for the next ``confirm`` values of ``m`` (an error crossing zero at a coarser step is
    luck, not accuracy); ``m_max`` when none is. Returns (m, {m: relative error})."""
    _, conv = converged_lsed(cfg)
    errs: dict[int, float] = {}
    for m in range(1, m_max + 1):
        errs[m] = abs(run_reference(cfg, m)["lsed_normalized"] / conv - 1.0)
        first = m - confirm
        if first >= 1 and all(errs[k] <= target for k in range(first, m + 1)):
            return first, errs
    return m_max, errs


def bench_reference_run(scn, reps: int) -> dict:
    """The bench's one run against the loop at equal accuracy.

    Both loops' accuracy is the relative error of the normalized LSED against the converged
    value (the project's loop at rtol 1e-10, atol 1e-12); the loop's step is the largest that
    is at least as accurate as the project's default run (:func:`equal_accuracy_steps`). The
    two are then timed in turn (:func:`alternate`): ``run_vs_reference`` = the run's median /
    the loop's median.
    """
    from ballplate_cli.runner import run_scenario

    cfg = bench_run_config(scn.kind, scn.period)
    traj, m_ours = run_scenario(scn)
    _, conv = converged_lsed(cfg)
    err_ours = abs(m_ours["lsed_normalized"] / conv - 1.0)
    m, errs = equal_accuracy_steps(cfg, err_ours)
    args = reference_arguments(cfg, m)
    status, lsed, steps, _ = reference_run(*args)
    ta, tb = alternate(lambda: run_scenario(scn), lambda: reference_run(*args), reps)
    return {"reference_run_s": statistics.median(tb), "reference_run_s_min": min(tb),
            "run_s_paired": statistics.median(ta), "run_s_paired_min": min(ta),
            "run_vs_reference": statistics.median(ta) / statistics.median(tb),
            "reference_run_steps_per_sample": m, "reference_run_dt": 1.0 / (SAMPLE_RATE * m),
            "reference_run_steps": int(steps), "reference_run_rhs_evaluations": 4 * int(steps),
            "reference_run_status": STATUSES[status], "reference_run_lsed_normalized": lsed,
            "reference_run_lsed_error": errs[m], "run_lsed_error": err_ours,
            "run_converged_lsed_normalized": conv,
            "run_accepted_steps": int(traj.meta.get("steps", len(traj.t) - 1)),
            "run_nfev": int(traj.meta.get("nfev", 0))}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmarks.reference``: the loop over the studies' runs, against a folder of
    the project's study results, and (``--step-study``) the step-size study."""
    import argparse
    import json
    from pathlib import Path

    import pandas as pd

    from benchmarks.common import STUDY_FILES, _clean

    ap = argparse.ArgumentParser(prog="python -m benchmarks.reference", description=main.__doc__)
    ap.add_argument("--results", type=Path, default=None,
                    help="folder holding <study>/runs.csv of `ballplate study` (e.g. results)")
    ap.add_argument("--reps", type=int, default=3, help="repetitions of the timed pass")
    ap.add_argument("--step-study", type=int, default=0, metavar="EVERY",
                    help="also the step-size study on every EVERY-th grid run")
    args = ap.parse_args(argv)
    tables = None
    if args.results is not None:
        tables = {f: pd.read_csv(args.results / Path(f).stem / "runs.csv") for f in STUDY_FILES}
    res = reference_studies(STUDY_FILES, tables, reps=args.reps)
    res.pop("runs")
    if args.step_study:
        from ballplate_cli.study.expansion import study_configs
        from ballplate_cli.study.spec import load_study
        from ballplate_cli.sweep_engine.guard import resolve_all

        grid = [c for f in STUDY_FILES for c in resolve_all(study_configs(load_study(f))[0], f)]
        res["step_study"] = reference_step_study(grid[::args.step_study])
    print(json.dumps(_clean(res), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
