"""Item 7: how long a warm command takes, start to finish (imports, one run, files, exit).

``ballplate simulate`` of the thesis's Fig 3.28 configuration (the feed-forward controller on
the quadrifolium at T_r = 6 s), once without figures and once with them, as the user types it;
the cache is warm (a first call, not counted, loads or compiles what it needs).
"""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time

from benchmarks.common import REPO_ROOT
from benchmarks.studies import _study_command

CONFIG = "configs/fig3_28_feedforward_quadrifolium_6s.yaml"


def _once(extra: list[str]) -> float:
    with tempfile.TemporaryDirectory(prefix="ballplate_bench_startup_") as tmp:
        t0 = time.perf_counter()
        r = subprocess.run(_study_command() + ["simulate", CONFIG, "--out", tmp, *extra],
                           capture_output=True, text=True, cwd=REPO_ROOT)
        dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError((r.stderr or r.stdout)[-400:])
    return dt


def bench_startup(reps: int) -> dict:
    try:
        _once(["--no-figures"])  # warm: loads (or compiles) the loop
        plain = [_once(["--no-figures"]) for _ in range(reps)]
        figures = [_once([]) for _ in range(reps)]
    except RuntimeError as exc:
        return {"startup_note": f"failed: {exc}"}
    return {"startup_simulate_s": statistics.median(plain),
            "startup_simulate_figures_s": statistics.median(figures),
            "startup_note": f"ballplate simulate {CONFIG} (--no-figures / with figures), whole command"}
