"""Paths, the benchmarked scenario and small helpers shared by every benchmark module."""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import ballplate_cli

REPO_ROOT = Path(__file__).resolve().parent.parent
#: The installed package's folder (its numba cache files live under it).
PACKAGE_DIR = Path(ballplate_cli.__file__).resolve().parent
DEFAULT_OUT = REPO_ROOT / "bench.json"
STUDY_FILES = ("studies/chapter4.yaml", "studies/appendix_a.yaml")

#: The closed-loop run of items 2 and 3 (and of the floor).
RUN_KIND = "feedforward"
RUN_PERIOD = 6.0
#: Step of the fixed-step RK4 reference run of item 2 [s].
RUN_DT = 1e-3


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
