"""Item 4: sweep throughput (three controllers x several periods), serial and two loky workers."""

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


def _sweep_once(configs, backend: str, jobs: int) -> float:
    from ballplate_cli.runner import run_config
    from ballplate_cli.sweep_engine.sweep import run_sweep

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
    cmd = [sys.executable, "-m", "benchmarks", "--sweep-only",
           "--sweep-periods", ",".join(f"{T:g}" for T in periods), "--sweep-reps", str(reps)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO_ROOT,
                       env={**os.environ, **BLAS1_ENV})
    if r.returncode != 0:
        return {"sweep_blas1_note": "failed: " + (r.stderr or r.stdout)[-400:]}
    sub = json.loads(r.stdout.strip().splitlines()[-1])
    return {f"{k}_blas1": v for k, v in sub.items()
            if k.startswith(("sweep_runs_per_s", "sweep_wall_s", "scaling"))}


