"""Execution backends of a sweep: ``serial`` (this process), ``loky`` (worker processes), ``dask``.

Every backend yields ``(index, run_id, result)`` as runs finish, every run exactly once, and
turns every way a run can end into a result row (:func:`ballplate_cli.sweep_engine.pool.execute`):

``serial``
    Runs in this process, one after the other. With a time limit, each run goes to one child
    process (:class:`~ballplate_cli.sweep_engine.pool.IsolatedRunner`) so it can be stopped.
``loky``
    Our own pool of worker processes (:func:`~ballplate_cli.sweep_engine.pool.run_pool`, started with
    loky's process context): a run whose worker dies is retried once on a fresh worker, then
    recorded ``crashed``; a run past ``run_timeout`` is stopped (its worker killed and
    replaced) and recorded ``timeout``.
``dask``
    One future per run on a ``dask.distributed`` cluster. What Dask does by itself: when a
    worker is lost, the scheduler resubmits the tasks it was running to other workers; a task
    that was running on ``distributed.scheduler.allowed-failures + 1`` workers that died is
    marked erred with ``KilledWorker``. What we add: the temporary local cluster is started
    with ``allowed-failures = 1`` (retried once, as with ``loky``; an external scheduler keeps
    its own setting, default 3), a ``KilledWorker`` becomes a ``crashed`` row instead of
    aborting the sweep, and with a time limit each Dask worker runs its runs in one child
    process of its own (:class:`~ballplate_cli.sweep_engine.pool.IsolatedRunner`), so a hung run is
    stopped and a crashing run costs the child, not the Dask worker.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from ballplate_cli.sweep_engine import BACKENDS
from ballplate_cli.sweep_engine.pool import MAX_ATTEMPTS, IsolatedRunner, execute, run_pool

__all__ = ["BACKENDS", "execute", "iter_results"]

_RUNNERS: dict[Any, IsolatedRunner] = {}

#: Scheduler settings of the temporary local cluster: a task is retried once after a worker
#: died running it, and a worker holds one task at a time, so that a worker's death makes only
#: the task it was running suspicious (with Dask's default queueing a second, innocent task
#: waiting on the same worker would be blamed as well).
DASK_SETTINGS = {"distributed.scheduler.allowed-failures": MAX_ATTEMPTS - 1,
                 "distributed.scheduler.worker-saturation": 1.0}


def _dask_task(run_fn: Callable, index: int, rid: str, cfg: dict,
               run_timeout: float | None) -> tuple[int, str, dict]:
    """Unit of work on a Dask worker; with a time limit it runs in the worker's own child."""
    if run_timeout is None:
        return index, rid, execute(run_fn, cfg)
    runner = _RUNNERS.get(run_fn)
    if runner is None:
        runner = _RUNNERS[run_fn] = IsolatedRunner(run_fn)
    return index, rid, runner.run(index, rid, cfg, run_timeout)


def _serial(todo, run_fn, run_timeout) -> Iterator[tuple[int, str, dict]]:
    if run_timeout is None:
        for index, rid, cfg in todo:
            yield index, rid, execute(run_fn, cfg)
        return
    runner = IsolatedRunner(run_fn)
    try:
        for index, rid, cfg in todo:
            yield index, rid, runner.run(index, rid, cfg, run_timeout)
    finally:
        runner.close()


def _dask(todo, run_fn, n_jobs, scheduler, run_timeout, notify) -> Iterator[tuple[int, str, dict]]:
    import dask
    from dask.distributed import Client
    from distributed.scheduler import KilledWorker

    owned = None
    if isinstance(scheduler, Client):
        client = scheduler
    elif scheduler is None:
        with dask.config.set(DASK_SETTINGS):
            client = owned = Client(
                n_workers=max(1, n_jobs if n_jobs > 0 else os.cpu_count() or 1),
                threads_per_worker=1, processes=True, dashboard_address=None)
    else:
        client = owned = Client(scheduler, set_as_default=False)
    tag = uuid.uuid4().hex[:8]
    remaining = {}
    lost: dict[str, int] = {}

    def submit(index, rid, cfg):
        n = lost.get(rid, 0)
        fut = client.submit(_dask_task, run_fn, index, rid, cfg, run_timeout,
                            key=f"ballplate-run-{rid}-{tag}-{n}", pure=False)
        remaining[fut.key] = (fut, index, rid, cfg)

    try:
        for index, rid, cfg in todo:
            submit(index, rid, cfg)
        while remaining:
            # poll the futures' states: distributed.wait needs a default client, which an
            # explicitly passed or address-given client need not be
            done = [v[0] for v in remaining.values() if v[0].done()]
            if not done:
                time.sleep(0.05)
                continue
            for fut in done:
                _, index, rid, cfg = remaining.pop(fut.key)
                try:
                    result = fut.result()
                except KilledWorker as exc:
                    if notify:
                        notify(f"sweep: run {rid} killed its Dask workers; recorded as crashed")
                    yield index, rid, {"status": "crashed",
                                       "error": f"KilledWorker: {str(exc).strip()[:300]}"}
                except Exception as exc:  # _dask_task never raises: the cluster lost it
                    lost[rid] = lost.get(rid, 0) + 1
                    if lost[rid] < MAX_ATTEMPTS:
                        submit(index, rid, cfg)
                        continue
                    msg = str(exc).strip() or "(no message)"
                    yield index, rid, {"status": "error", "error": f"{type(exc).__name__}: {msg}"}
                else:
                    yield result
                finally:
                    fut.release()
    finally:
        for fut, *_ in remaining.values():
            fut.cancel()
        if owned is not None:
            owned.close()


def iter_results(
    todo: Sequence[tuple[int, str, dict]],
    run_fn: Callable[[dict], Mapping],
    backend: str,
    n_jobs: int,
    scheduler: Any = None,
    run_timeout: float | None = None,
    notify: Callable[[str], None] | None = None,
) -> Iterator[tuple[int, str, dict]]:
    """Run every ``(index, run_id, config)`` of ``todo``; yield ``(index, run_id, result)``.

    Parameters
    ----------
    todo : sequence of (int, str, dict)
        The runs to do.
    run_fn : callable
        ``run_fn(config) -> dict``; module-level for ``loky`` and ``dask``.
    backend : {"serial", "loky", "dask"}
        See the module docstring.
    n_jobs : int
        Worker processes (``loky``), local workers (``dask`` without a scheduler; -1 = CPUs).
    scheduler : str or dask.distributed.Client, optional
        For ``dask``: address or client; ``None`` starts a temporary local cluster.
    run_timeout : float, optional
        Time limit of one run [s].
    notify : callable, optional
        Receives one line per lost worker or stopped run.
    """
    if not todo:
        return
    if backend == "serial":
        yield from _serial(todo, run_fn, run_timeout)
    elif backend == "loky":
        yield from run_pool(todo, run_fn, n_jobs, run_timeout, notify)
    else:
        yield from _dask(todo, run_fn, n_jobs, scheduler, run_timeout, notify)
