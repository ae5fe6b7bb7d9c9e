"""Execution backends of a sweep: ``serial`` (this process), ``loky`` and ``dask``.

Every backend yields ``(index, run_id, result)`` as runs finish. A worker calls
:func:`execute`, which turns the outcome of one ``run_fn(config)`` call into a JSON-safe result
dict and never raises ``Exception``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from ballplate_cli.study.records import json_value

__all__ = ["BACKENDS", "execute", "iter_results"]

#: Accepted values of ``run_sweep(backend=...)``.
BACKENDS = ("serial", "loky", "dask")


def execute(run_fn: Callable[[dict], Mapping], cfg: dict) -> dict:
    """Call ``run_fn`` and turn its outcome into a JSON-safe result dict. Never raises Exception."""
    t0 = time.perf_counter()
    try:
        result = run_fn(cfg)
        if not isinstance(result, Mapping):
            raise TypeError(f"run_fn must return a dict, got {type(result).__name__}")
        out = {str(k): json_value(v) for k, v in result.items()}
        out.setdefault("status", "ok")
    except Exception as exc:  # any failure of one run becomes an error row
        message = str(exc).strip() or "(no message)"
        out = {"status": "error", "error": f"{type(exc).__name__}: {message}"}
    out.setdefault("wall_time", time.perf_counter() - t0)
    return out


def _task(run_fn: Callable[[dict], Mapping], index: int, rid: str, cfg: dict) -> tuple:
    """Unit of work shipped to a worker; returns ``(index, run_id, result)``."""
    return index, rid, execute(run_fn, cfg)



def iter_results(
    todo: Sequence[tuple[int, str, dict]],
    run_fn: Callable,
    backend: str,
    n_jobs: int,
    scheduler: Any,
) -> Iterator[tuple[int, str, dict]]:
    if not todo:
        return
    if backend == "serial":
        for index, rid, cfg in todo:
            yield _task(run_fn, index, rid, cfg)
        return

    from joblib import Parallel, delayed, parallel_config

    tasks = (delayed(_task)(run_fn, index, rid, cfg) for index, rid, cfg in todo)
    options = dict(return_as="generator_unordered", batch_size=1, pre_dispatch="2*n_jobs")
    if backend == "loky":
        yield from Parallel(n_jobs=n_jobs, backend="loky", **options)(tasks)
        return

    from dask.distributed import Client

    owned = None
    if isinstance(scheduler, Client):
        client = scheduler
    elif scheduler is None:
        client = owned = Client(
            n_workers=max(1, n_jobs if n_jobs > 0 else os.cpu_count() or 1),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
    else:
        client = owned = Client(scheduler, set_as_default=False)
    try:
        with parallel_config(backend="dask", client=client):
            yield from Parallel(n_jobs=n_jobs, **options)(tasks)
    finally:
        if owned is not None:
            owned.close()

