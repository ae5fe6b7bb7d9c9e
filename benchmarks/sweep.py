"""Item 4: sweep throughput (three controllers x several periods), serial and two loky workers;
and the short-run sweep against the hand-written loop.

The short-run sweep (:func:`bench_sweep_short`) is 1,000 runs (250 in each of four
controllers, ``integral``, ``sliding_mode``, ``feedforward``, ``feedforward_off``): the
circle (rose n = d = 1, r = 0.15 m) at T_r = 3.000, 3.004, ..., 3.996 s on the coupled plant (every controller is stable there), each simulated for one
period and measured over it (``metrics.discard_periods`` 0), through the sweep engine of
``ballplate sweep`` (:func:`ballplate_cli.sweep_engine.sweep.run_sweep`, in this process: no process
start-up) serially and on two loky workers, and through the hand-written loop
(:mod:`benchmarks.reference`) on two threads, the three in turn in each repetition.
``scaling_2_workers_short`` = rate(2) / rate(1); ``sweep_vs_reference`` = the loop's rate /
the sweep's rate on two workers.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import REPO_ROOT

#: Rose curves (n, d) of the item-4 sweep.
SWEEP_CURVES = ((2, 1), (3, 1))


def sweep_configs(periods, controllers=("integral", "sliding_mode", "feedforward"),
                  curves=SWEEP_CURVES) -> list[dict]:
    """Resolved config dicts: every curve x controller x period on the coupled plant."""
    from ballplate_cli.config import config_from_dict

    out = []
    for n, d in curves:
        for kind in controllers:
            for T in periods:
                raw = {"name": f"bench_{n}_{d}_{kind}_{T:g}", "plant": {"model": "coupled"},
                       "controller": {"kind": kind, "tau": None},
                       "setpoint": {"kind": "rose", "n": n, "d": d, "r": 0.15, "period": float(T)}}
                out.append(config_from_dict(raw, source="<bench>").resolved())
    return out


def _sweep_once(configs, backend: str, jobs: int, fields=None, tables: list | None = None) -> float:
    """Wall time [s] of one sweep of ``configs``; ``fields``: its swept fields (runs.csv
    columns); with ``tables`` (a list) the runs table is appended to it."""
    from ballplate_cli.runner import run_config
    from ballplate_cli.sweep_engine.sweep import run_sweep

    with tempfile.TemporaryDirectory(prefix="ballplate_bench_sweep_") as tmp:
        t0 = time.perf_counter()
        df = run_sweep(configs, run_config, Path(tmp) / "out", jobs=jobs, backend=backend,
                       progress="off", csv_interval=1e9, swept_fields=fields)
        wall = time.perf_counter() - t0
    if len(df) != len(configs):
        raise RuntimeError(f"sweep produced {len(df)} rows for {len(configs)} configs")
    if tables is not None:
        tables.append(df)
    return wall


#: Periods per controller of the short-run sweep (4 controllers: 1,000 runs).
SHORT_PERIODS = 250


def bench_sweep_short(n_periods: int, reps: int) -> dict:
    """The short-run sweep (module docstring): 4 x ``n_periods`` runs, serial, two loky
    workers and the hand-written loop on two threads, in turn; rates [runs/s] are of medians."""
    import pandas as pd

    from ballplate_cli.study.expansion import SWEPT_FIELDS
    from benchmarks import reference as ref

    configs = ref.short_run_configs(n_periods)
    n = len(configs)
    _sweep_once(configs[:1], "serial", 1)
    _sweep_once(configs[: min(4, n)], "loky", 2)
    ref.warm_up()
    w1, w2, wr, wr1, tables, last = [], [], [], [], [], None
    for k in range(reps):
        w1.append(_sweep_once(configs, "serial", 1, SWEPT_FIELDS))
        w2.append(_sweep_once(configs, "loky", 2, SWEPT_FIELDS, tables if k == 0 else None))
        last = ref.run_many(configs, jobs=2)
        wr.append((last["wall_s"], last["prepare_s"], last["loop_s"]))
        wr1.append(ref.run_many(configs, jobs=1)["wall_s"])
    ours = pd.DataFrame([{**ref._swept(c), "status": r["status"],
                          "lsed_normalized": r["lsed_normalized"]}
                         for c, r in zip(configs, last["results"])])
    ref_wall = statistics.median(w for w, _, _ in wr)
    res = {
        "sweep_short_runs": n,
        "sweep_short_note": f"{n} runs: {len(ref.SHORT_KINDS)} controllers x {n_periods} "
                            "circle periods from 3 s by 4 ms, one period each",
        "sweep_short_wall_s_jobs1": statistics.median(w1),
        "sweep_short_wall_s_jobs2": statistics.median(w2),
        "sweep_short_runs_per_s_jobs1": n / statistics.median(w1),
        "sweep_short_runs_per_s_jobs2": n / statistics.median(w2),
        "reference_sweep_wall_s": ref_wall,
        "reference_sweep_prepare_s": statistics.median(p for _, p, _ in wr),
        "reference_sweep_loop_s": statistics.median(lp for _, _, lp in wr),
        "reference_sweep_runs_per_s": n / ref_wall,
        "reference_sweep_runs_per_s_jobs1": n / statistics.median(wr1),
        "reference_sweep_steps": last["steps"],
        "reference_sweep_agreement": ref.compare_lsed(ours, tables[0]),
    }
    res["scaling_2_workers_short"] = (res["sweep_short_runs_per_s_jobs2"]
                                      / res["sweep_short_runs_per_s_jobs1"])
    res["sweep_vs_reference"] = res["reference_sweep_runs_per_s"] / res["sweep_short_runs_per_s_jobs2"]
    return res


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


def bench_sweep_blas1(periods, reps: int) -> dict:
    """:func:`bench_sweep` in a fresh interpreter with BLAS threads pinned to one.

    With the default environment a serial sweep runs the tiny LQR solves of every run's gain
    design with multi-threaded OpenBLAS (two threads fighting over two busy cores), while each
    of the two workers runs its BLAS on one thread; that alone makes jobs=2 look more than
    twice as fast. Pinning both sides to one thread (the settings the workers use for themselves)
    measures the parallel machinery like for like.
    """
    from ballplate_cli.sweep_engine.worker import WORKER_THREADS

    cmd = [sys.executable, "-m", "benchmarks", "--sweep-only",
           "--sweep-periods", ",".join(f"{T:g}" for T in periods), "--sweep-reps", str(reps)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO_ROOT,
                       env={**os.environ, **WORKER_THREADS})
    if r.returncode != 0:
        return {"sweep_blas1_note": "failed: " + (r.stderr or r.stdout)[-400:]}
    sub = json.loads(r.stdout.strip().splitlines()[-1])
    return {f"{k}_blas1": v for k, v in sub.items()
            if k.startswith(("sweep_runs_per_s", "sweep_wall_s", "scaling"))}


