"""Driver of ``make bench``: runs items 1-8, judges the targets, keeps the history, prints a table.

``bench.json`` keeps a ``history`` list: each time it is rewritten, the previous file's headline
numbers (``run_s``, ``run_s_min``, ``floor_run_s``, ``overhead_vs_floor``, ``studies_warm_s``, ...)
are appended with its ``created`` date and ``git_commit`` (a file from before the history
existed is labelled ``before engine rework``). ``run_speedup_vs_first`` is the first history
entry's ``run_s`` divided by today's.

Two probes whose code does not change between benches measure the machine as much as
anything: the floor (a bare loop) and the compiled coupled right-hand side (item 1, timed
again at the bench's end, ``rhs_us_end``). ``floor_vs_recent``, ``rhs_vs_recent`` and
``rhs_end_vs_recent`` are their times against their medians over the recent benches
(:func:`floor_vs_recent`, :func:`rhs_vs_recent`); a probe well above its median reports a busy
machine, whose other figures are then not to be compared with earlier benches'. The probes can
disagree: a neighbour's work on the other half of a core slows some code far more than other
code (a bench that read the floor at 1.11x read the right-hand side at 1.7x), and a machine
quiet at the start of a bench can be busy four minutes later.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

from benchmarks.baseline import bench_baseline
from benchmarks.common import (
    DEFAULT_OUT,
    REPO_ROOT,
    RUN_KIND,
    RUN_PERIOD,
    _clean,
    _log,
    _timed,
)
from benchmarks.compile import bench_compile
from benchmarks.rhs import bench_rhs, coupled_us_per_call
from benchmarks.run import bench_run
from benchmarks.startup import bench_startup
from benchmarks.studies import bench_studies
from benchmarks.summary import update_tables
from benchmarks.sweep import SHORT_PERIODS, bench_sweep, bench_sweep_blas1, bench_sweep_short

#: Targets: (key, comparison, threshold, description).
TARGETS = {
    "speedup_vs_baseline": (">=", 100.0, "one run at least 100x faster than the solve_ivp baseline"),
    "studies_warm_s": ("<=", 10.0, "Chapter 4 + Appendix A studies, warm cache, at most 10 s"),
    "scaling_2_workers": (">=", 1.8, "sweep throughput with 2 workers at least 1.8x of 1"),
    "scaling_2_workers_blas1": (">=", 1.8, "the same, BLAS threads pinned to 1 (like for like)"),
    "overhead_vs_floor": ("<=", 1.3, "one run at most 1.3x the bare RK4 floor"),
    "studies_warm_vs_reference": ("<=", 2.0, "studies warm at most 2x the hand-written loop, same runs"),
    "run_vs_reference": ("<=", 1.5, "one run at most 1.5x the hand-written loop, equal accuracy"),
    "scaling_2_workers_short": (">=", 1.8, "1,000 short runs: 2 workers at least 1.8x of 1"),
    "sweep_vs_reference": ("<=", 1.3, "the same within 1.3x of the hand-written loop's rate"),
    "compile_fresh_s": ("<=", 20.0, "compiling what the thesis studies need from empty caches"),
    "compile_new_combination_s": ("<=", 2.0, "a new combination of compiled components"),
    "compile_new_component_s": ("<=", 15.0, "one new component"),
    "startup_simulate_s": ("<=", 1.0, "warm `ballplate simulate`, whole command, no figures"),
    "startup_simulate_figures_s": ("<=", 1.5, "the same with its figures"),
    "mpc_sample_max_us": ("<=", 1000.0, "worst orbit-MPC controller sample at most 1 ms"),
    "mpc_replan_sample_max_us": ("<=", 1000.0, "the same with the re-planned recovery"),
}

#: Keys of a bench.json copied into the next file's history.
HISTORY_KEYS = ("run_s", "run_s_min", "run_method", "run_steps", "run_lsed_normalized",
                "floor_run_s", "overhead_vs_floor", "baseline_run_s", "speedup_vs_baseline",
                "studies_warm_s", "studies_cold_s", "sweep_runs_per_s_jobs1", "run_vs_reference",
                "studies_warm_vs_reference", "sweep_vs_reference", "quick")
LEGACY_LABEL = "before engine rework"
#: Recent history entries the floor is compared with, the fewest that make a median, and the
#: ratio above which the machine is reported busy (the floor's spread on a quiet machine over
#: a day of benches: 4.84-5.32 ms, 1.10x).
RECENT_BENCHES, RECENT_MIN, BUSY_RATIO = 8, 3, 1.15


def history_entry(previous: dict) -> dict:
    """The history row of a previous ``bench.json``: its headline numbers, date and commit."""
    row = {"label": previous.get("label") or (LEGACY_LABEL if "created" not in previous
                                               else "previous bench"),
           "created": previous.get("created"), "git_commit": previous.get("git_commit")}
    row.update({k: previous[k] for k in HISTORY_KEYS if k in previous})
    rhs = previous.get("rhs_us")
    if isinstance(rhs, dict) and rhs.get("coupled"):
        row["rhs_us_coupled"] = rhs["coupled"]
    return row


def _vs_recent(value, recent: list[float], unit: str) -> dict | None:
    """``value`` against the median of ``recent`` (the comparable values of the last
    :data:`RECENT_BENCHES` history entries): ``{"ratio", "median_<unit>", "benches", "busy"}``;
    None with fewer than :data:`RECENT_MIN` of them."""
    if not value or len(recent) < RECENT_MIN:
        return None
    median = statistics.median(recent)
    ratio = value / median
    return {"ratio": ratio, f"median_{unit}": median, "benches": len(recent), "busy": ratio > BUSY_RATIO}


def floor_vs_recent(res: dict, history: list[dict]) -> dict | None:
    """The floor's time against the median floor of the last :data:`RECENT_BENCHES` history
    entries of the same run (method and accepted steps, so the floor made as many
    evaluations): ``{"ratio", "median_s", "benches", "busy"}``; None with fewer than
    :data:`RECENT_MIN` such entries."""
    same = [h["floor_run_s"] for h in history[-RECENT_BENCHES:]
            if h.get("floor_run_s") and h.get("run_steps") == res.get("run_steps")
            and h.get("run_method") == res.get("run_method")]
    return _vs_recent(res.get("floor_run_s"), same, "s")


def rhs_vs_recent(res: dict, history: list[dict], value: float | None = None) -> dict | None:
    """The compiled coupled right-hand side's time per call (item 1; or ``value``, the same
    timed at the bench's end) against its median over the last :data:`RECENT_BENCHES`
    history entries that have it: ``{"ratio", "median_us", "benches", "busy"}``; None with
    fewer than :data:`RECENT_MIN` of them."""
    same = [h["rhs_us_coupled"] for h in history[-RECENT_BENCHES:] if h.get("rhs_us_coupled")]
    return _vs_recent(value if value is not None else (res.get("rhs_us") or {}).get("coupled"), same, "us")


#: The probes of the machine: (what, the key of its check in a bench's results).
PROBES = (("the floor", "floor_vs_recent"), ("the coupled right-hand side", "rhs_vs_recent"),
          ("the coupled right-hand side timed again at the end", "rhs_end_vs_recent"))


def probe_checks(res: dict) -> list[tuple[str, dict]]:
    """The machine probes ``res`` could check against recent benches: ``(what, check)``."""
    return [(what, res[key]) for what, key in PROBES if res.get(key)]


def busy_probes(res: dict) -> list[tuple[str, dict]]:
    """The probes of ``res`` that read the machine as busy: ``(what, check)`` pairs."""
    return [(what, check) for what, check in probe_checks(res) if check["busy"]]


def merged_history(out: str | os.PathLike | None) -> list[dict]:
    """History for a new ``bench.json`` at ``out``: the old file's history plus the old file."""
    if out is None or not Path(out).is_file():
        return []
    try:
        previous = json.loads(Path(out).read_text())
    except (OSError, json.JSONDecodeError):
        return []
    return list(previous.get("history", [])) + [history_entry(previous)]


def _git_commit() -> str | None:
    try:
        r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                           cwd=REPO_ROOT, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def _cpu_model() -> str | None:
    """The processor's name (Linux: ``model name`` in /proc/cpuinfo), None where unknown."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip() or None
    except OSError:
        pass
    return platform.processor() or None


def verdicts(res: dict) -> dict:
    out = {}
    for key, (op, thr, desc) in TARGETS.items():
        v = res.get(key)
        if v is None:
            out[key] = {"target": f"{op} {thr:g}", "verdict": "n/a", "margin": None, "what": desc}
            continue
        ok = {">=": v >= thr, "<": v < thr, "<=": v <= thr}[op]
        margin = v / thr if op in (">=", "<=") else thr - v  # ratio / seconds to spare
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
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "quick": quick,
        "repetitions": reps,
        "machine": {"cpu_count": os.cpu_count(), "cpu_model": _cpu_model(),
                    "python": platform.python_version(),
                    "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},
    }
    _log(verbose, "1/8 right-hand sides")
    res.update(bench_rhs(n_calls, reps["rhs"]))
    _log(verbose, "2/8 one closed-loop run")
    run = bench_run(reps["run"])
    scn = run.pop("_scenario")
    res.update(run)
    _log(verbose, "3/8 solve_ivp + sympy baseline (tolerance search, then timing)")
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
    _log(verbose, "    the hand-written reference loop at equal accuracy")
    # imported here, not with the package, so `python -m benchmarks.reference` runs cleanly
    from benchmarks.reference import bench_reference_run

    res.update(bench_reference_run(scn, reps["run"]))
    _log(verbose, "4/8 sweep throughput")
    res.update(bench_sweep(periods, reps["sweep"], with_loky1=not quick))
    _log(verbose, "    short runs, and the hand-written loop over them")
    res.update(bench_sweep_short(10 if quick else SHORT_PERIODS, reps["sweep"]))
    if not quick:
        _log(verbose, "    again with BLAS threads pinned to 1 (subprocess)")
        res.update(bench_sweep_blas1(periods, reps["sweep"]))
    if reps["studies"]:
        _log(verbose, "5/8 studies end to end")
        res.update(bench_studies(reps["studies"], verbose))
    else:
        why = "--quick" if quick else "--skip-studies"
        res.update({"studies_warm_s": None, "studies_cold_s": None, "studies_note": f"skipped ({why})",
                    "reference_studies_s": None, "studies_warm_vs_reference": None})
    if quick:  # whole processes from empty caches and whole commands: not in quick mode
        res.update({"compile_note": "skipped (--quick)", "startup_note": "skipped (--quick)"})
    else:
        _log(verbose, "6/8 compile costs from empty caches")
        res.update(bench_compile())
        _log(verbose, "7/8 warm start-up of a command")
        res.update(bench_startup(5))
    _log(verbose, "8/8 worst-case compute time of an orbit-MPC controller sample")
    from benchmarks.mpc_realtime import bench_mpc_realtime

    res.update(bench_mpc_realtime(calls=400 if quick else 2000))
    res["rhs_us_end"] = coupled_us_per_call(n_calls, reps["rhs"])  # the machine probe again
    res["machine"]["loadavg_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    res["bench_wall_s"] = time.perf_counter() - t_start
    res["targets"] = verdicts(res)
    res["history"] = merged_history(out)
    res["floor_vs_recent"] = floor_vs_recent(res, res["history"])
    res["rhs_vs_recent"] = rhs_vs_recent(res, res["history"])
    res["rhs_end_vs_recent"] = rhs_vs_recent(res, res["history"], res["rhs_us_end"])
    first = next((h.get("run_s") for h in res["history"] if h.get("run_s")), None)
    res["run_speedup_vs_first"] = first / res["run_s"] if first else None
    res = _clean(res)
    if out is not None:
        Path(out).write_text(json.dumps(res, indent=2) + "\n")
    return res


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def _agreement_text(a: dict | None) -> str:
    """One line of :func:`benchmarks.reference.compare_lsed`'s result."""
    if not a:
        return "no agreement check"
    rd = a["rel_diff"]
    text = (f"{a['n_same_stability']}/{a['n_matched']} runs agree on stability "
            f"({a['n_same_status']} on the status), {a['n_within']}/{a['n_stable_both']} stable "
            f"runs within {a['rtol']:g} relative LSED")
    if rd["max"] is not None:
        text += f" (median {rd['median']:.1e}, max {rd['max']:.1e})"
    return text + (f"; {len(a['outliers'])} outliers" if a["outliers"] else "")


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
    for key, when in (("rhs_vs_recent", ""), ("rhs_end_vs_recent", ", at the bench's end")):
        recent = res.get(key)
        if recent:
            row(f"   RHS coupled{when} / its median in the last {recent['benches']} benches",
                recent["ratio"], ".2f", "x")
    for model in ("coupled", "decoupled", "linear"):
        row(f"   RHS {model}, one call from Python", res["rhs_python_call_us"][model], ".3f",
            "us/call", f"{r['rhs']} x {res['rhs_python_calls_per_rep']} calls")
    row(f"2. one closed-loop run (ff, coupled, T_r=6 s, {res['run_method']} default)", res["run_s"], ".4f", "s", f"{r['run']}")
    row(f"   - simulate ({res['run_steps']} accepted steps)", bd["simulate"], ".4f", "s", f"{r['run']}")
    row("   - metrics", bd["metrics"], ".4f", "s", f"{r['run']}")
    row(f"   floor: bare RK4, {res['floor_rk4_steps']} steps = {res['floor_rhs_evaluations']} RHS "
        "evaluations", res["floor_run_s"], ".4f", "s", f"{r['run']}")
    add(f"   (our run: {res['run_rhs_evaluations']} RHS evaluations, "
        f"{res['run_rhs_evaluations_source']})")
    row("   floor LSED_norm", res["floor_lsed_normalized"] * 1e3, ".6f", "mm")
    row("   overhead: our run / floor", res["overhead_vs_floor"], ".2f", "x")
    recent = res.get("floor_vs_recent")
    if recent:
        row(f"   floor / its median in the last {recent['benches']} benches ({recent['median_s'] * 1e3:.2f} ms)",
            recent["ratio"], ".2f", "x")
    row("   same run, fixed-step rk4 at dt = 1 ms", res["run_s_rk4_1ms"], ".4f", "s", f"{r['run']}")
    if "run_vs_reference" in res:
        row(f"   hand-written loop: RK4, dt = {res['reference_run_dt'] * 1e3:.3f} ms, "
            f"{res['reference_run_steps']} steps", res["reference_run_s"], ".4f", "s", f"{r['run']}")
        row(f"   our run in turn with it ({res['run_accepted_steps']} dopri5 steps, "
            f"{res['run_nfev']} RHS)", res["run_s_paired"], ".4f", "s", f"{r['run']}")
        row("   LSED_norm error vs converged: ours", res["run_lsed_error"] * 100, ".2e", "%")
        row("   LSED_norm error vs converged: hand-written loop", res["reference_run_lsed_error"] * 100,
            ".2e", "%")
        row("   our run / hand-written loop (equal accuracy)", res["run_vs_reference"], ".2f", "x")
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
    if "sweep_short_runs" in res:
        ns = res["sweep_short_runs"]
        row(f"   short runs: sweep of {ns}, jobs=1 (serial)", res["sweep_short_runs_per_s_jobs1"],
            ".1f", "runs/s", f"{r['sweep']}")
        row(f"   short runs: sweep of {ns}, jobs=2 (loky)", res["sweep_short_runs_per_s_jobs2"],
            ".1f", "runs/s", f"{r['sweep']}")
        row("   short runs: scaling rate(2) / rate(1)", res["scaling_2_workers_short"], ".2f", "x")
        row(f"   short runs: hand-written loop, 2 threads ({res['reference_sweep_steps']} steps)",
            res["reference_sweep_runs_per_s"], ".1f", "runs/s", f"{r['sweep']}")
        row("   short runs: hand-written loop, 1 thread", res["reference_sweep_runs_per_s_jobs1"],
            ".1f", "runs/s", f"{r['sweep']}")
        row("   short runs: hand-written loop rate / ours (2 workers)", res["sweep_vs_reference"],
            ".2f", "x")
        add(f"   note: {res['sweep_short_note']}; {_agreement_text(res['reference_sweep_agreement'])}")
    row("5. studies chapter4 + appendix_a, warm cache", res["studies_warm_s"], ".1f", "s",
        f"{r['studies'] or ''}")
    row("   same, cold (numba cache deleted)", res["studies_cold_s"], ".1f", "s",
        f"{r['studies'] or ''}")
    add(f"   note: {res['studies_note']}")
    if res.get("reference_studies_s") is not None:
        row(f"   hand-written loop over the same {res['reference_studies_runs']} runs, 2 threads",
            res["reference_studies_s"], ".2f", "s", f"{r['studies'] or ''}")
        row("   studies warm / hand-written loop", res["studies_warm_vs_reference"], ".2f", "x")
        add(f"   hand-written loop: RK4, dt = {res['reference_studies_dt'] * 1e3:.3f} ms, "
            f"{res['reference_studies_steps']} steps in all; "
            f"{_agreement_text(res['reference_studies_agreement'])}")
    row("6. compile from empty caches: what the thesis studies need", res.get("compile_fresh_s"), ".1f", "s", "1")
    row("   then a new combination of compiled components", res.get("compile_new_combination_s"), ".2f", "s", "1")
    row("   then one new component (DC motor actuator)", res.get("compile_new_component_s"), ".2f", "s", "1")
    add(f"   note: {res.get('compile_note')}")
    reps7 = "" if res["quick"] else 5
    row("7. warm `ballplate simulate`, whole command, no figures", res.get("startup_simulate_s"), ".2f", "s", f"{reps7}")
    row("   the same with its figures", res.get("startup_simulate_figures_s"), ".2f", "s", f"{reps7}")
    add(f"   note: {res.get('startup_note')}")
    row("8. orbit MPC, worst controller sample (warm-started)", res.get("mpc_sample_max_us"), ".0f", "us")
    row("   p99 / median", res.get("mpc_sample_p99_us"), ".0f", "us")
    add(f"   median {res.get('mpc_sample_median_us', float('nan')):.0f} us; worst without warm start "
        f"{res.get('mpc_sample_cold_max_us', float('nan')):.0f} us; {res.get('mpc_cap_hits')} of the "
        f"calls stopped at the iteration cap; horizon {res.get('mpc_horizon')}, "
        f"{res.get('mpc_phases')} phases (quadrifolium, T_r = 2 s, 200 Hz)")
    row("   with the re-planned recovery, worst sample", res.get("mpc_replan_sample_max_us"), ".0f", "us")
    add(f"   median {res.get('mpc_replan_sample_median_us', float('nan')):.0f} us; "
        f"{res.get('mpc_replans')} of the calls started a plan")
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
        elif v["target"].startswith((">=", "<=")):
            margin = f"(value is {v['margin']:.2f} x the target)"
        elif v["margin"] >= 0:
            margin = f"({v['margin']:.1f} s to spare)"
        else:
            margin = f"({-v['margin']:.1f} s over)"
        add(f"   {v['verdict']:<5} {v['what']:<58} {margin}")
    add("")
    busy = busy_probes(res)
    if busy:
        took = " and ".join(f"{what} took {check['ratio']:.2f}x its median in the last "
                            f"{check['benches']} benches" for what, check in busy)
        add(f"note: {took}: the machine was busy (other work on its cores); compare this bench's "
            "ratios, measured in turn, not its times with earlier benches'")
        add("")
    for h in res.get("history", []):
        add(f"history: {h.get('label')} ({h.get('created') or 'date unknown'}, commit "
            f"{h.get('git_commit') or '?'}): run_s {_fmt(h.get('run_s'), '.4f')} s")
    if res.get("run_speedup_vs_first"):
        add(f"run_s speed-up against the first history entry: {res['run_speedup_vs_first']:.2f} x")
    add(f"total bench time {res['bench_wall_s']:.0f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n")[0])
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
    full = not (args.quick or args.skip_studies)
    if full and Path(args.out).resolve() == Path(DEFAULT_OUT).resolve():
        for path in update_tables(res):
            print(f"updated the performance table in {path}")
    return 0
