"""A pool of worker processes that survives its workers: crashes are retried, hangs are stopped.

Each worker is its own process (started with loky's ``loky`` context: a fresh interpreter, no
fork of the parent, no re-import of the parent's ``__main__``) connected to the parent by a
pipe. It receives a *batch* of runs, runs them one after the other and sends each result as
soon as that run has finished, so the parent records every run at once and always knows which
run of the batch is running (the one after the last result). Batches are sized from the
measured run times (:func:`batch_size`, about :data:`BATCH_SECONDS` of work), so a worker does
not sit idle while the parent writes a record and hands out the next run. Because the parent
knows which run each worker holds, it can tell exactly which run a dead worker was running and
stop exactly the run that is too slow:

* **worker loss** -- a worker that dies (``kill -9``, the OOM killer, a segfault in compiled
  code, ``os._exit``) is replaced by a fresh one and its run is retried once on the fresh
  worker; a run that kills a worker a second time is given up and reported ``crashed`` with the
  exit signal (or exit code) in ``error``. The runs of its batch that had finished are already
  recorded; those it had not started are handed out again (they are not blamed);
* **time limit** -- a run still running ``run_timeout`` seconds after its worker began it is
  stopped by killing that worker (a compiled numba kernel cannot be interrupted any other
  way) and reported ``timeout``; a fresh worker takes its place and the unstarted runs of the
  batch are handed out again.

The other runs never notice. Workers are started with SIGINT blocked and then ignore it, so
Ctrl-C in a terminal (which signals the whole process group) reaches only the parent, which
stops the workers itself, even when it arrives while a worker is still starting up.

**Reuse.** Starting a worker costs seconds (a fresh interpreter imports numpy, scipy and numba
and loads the compiled kernels), more than a short sweep's work. After a sweep that ran to the
end, its workers are kept idle for the next sweep of this process with the same ``run_fn``,
environment and ``sys.path`` (a changed environment gets fresh workers, which see it), for at
most :data:`KEEP_IDLE_S` seconds; then they are stopped, as at exit. A command that knows a
sweep is coming starts its workers early (:func:`start_workers`), so that they start up while it
still expands and checks the runs. After an interruption or an
error the workers are stopped at once. The worker processes are in :mod:`.worker`.
"""

from __future__ import annotations

import atexit
import collections
import os
import statistics
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from multiprocessing.connection import wait
from typing import Any

from ballplate_cli.sweep_engine.worker import (
    Worker,
    execute,
    function_name,
    new_context,
    signal_text,
)

__all__ = ["BATCH_SECONDS", "KEEP_IDLE_S", "MAX_ATTEMPTS", "IsolatedRunner", "batch_size",
           "execute", "idle_workers", "prepare_workers", "run_pool", "signal_text",
           "start_workers", "stop_idle_workers"]

#: Worker deaths a run may cause before it is recorded ``crashed`` (1 = retried once).
MAX_ATTEMPTS = 2

#: Work per batch handed to a worker [s of measured run time].
BATCH_SECONDS = 0.5

#: Most runs in one batch.
MAX_BATCH = 32

#: How long the workers of a finished sweep are kept for the next sweep [s].
KEEP_IDLE_S = 300.0

_parked: dict[tuple, list[Worker]] = {}
_parked_lock = threading.Lock()
_timers: dict[tuple, threading.Timer] = {}


def _reuse_key(run_fn: Callable | str) -> tuple:
    """What reused workers must share with a new sweep: run_fn (by its name; a callable
    without one, such as a ``functools.partial``, by itself), environment, import path."""
    try:
        fn: Any = function_name(run_fn)
    except AttributeError:
        fn = run_fn
    return (fn, tuple(sorted(os.environ.items())), tuple(sys.path))


def idle_workers(run_fn: Callable) -> int:
    """How many live workers an earlier sweep of this process kept for ``run_fn``."""
    with _parked_lock:
        kept = list(_parked.get(_reuse_key(run_fn), []))
    return sum(1 for w in kept if w.proc.is_alive())


def _stop_all(workers: Sequence[Worker]) -> None:
    for w in [w for w in workers if not w.used]:  # never given a run: nothing to finish
        w.kill()
    workers = [w for w in workers if w.used]
    for w in workers:  # ask everyone at once, then collect
        try:
            w.conn.send(None)
        except (OSError, ValueError):
            pass
    for w in workers:
        w.proc.join(timeout=2)
        w.kill()


def stop_idle_workers(key: tuple | None = None) -> None:
    """Stop the workers kept from earlier sweeps (those of ``key``, or all)."""
    with _parked_lock:
        keys = [key] if key is not None else list(_parked)
        stopped = [w for k in keys for w in _parked.pop(k, [])]
        for k in keys:
            timer = _timers.pop(k, None)
            if timer is not None:
                timer.cancel()
    _stop_all(stopped)


atexit.register(stop_idle_workers)


def _take_workers(ctx: Any, run_fn: Callable, n: int) -> list[Worker]:
    """``n`` workers: the idle ones of an earlier sweep with the same key, then fresh ones."""
    key = _reuse_key(run_fn)
    with _parked_lock:
        kept = _parked.pop(key, [])
        timer = _timers.pop(key, None)
        if timer is not None:
            timer.cancel()
        others = [k for k in _parked if k != key]
    for k in others:  # kept for another function or environment: not needed any more
        stop_idle_workers(k)
    alive = [w for w in kept if w.proc.is_alive()]
    _stop_all([w for w in kept if w not in alive[:n]])
    return alive[:n] + [Worker(ctx, run_fn) for _ in range(n - len(alive[:n]))]


def _park(run_fn: Callable, workers: Sequence[Worker]) -> None:
    """Keep idle, live workers for the next sweep; stop them after :data:`KEEP_IDLE_S`."""
    key = _reuse_key(run_fn)
    keep = [w for w in workers if w.task is None and w.proc.is_alive()]
    _stop_all([w for w in workers if w not in keep])
    if not keep:
        return
    timer = threading.Timer(KEEP_IDLE_S, stop_idle_workers, args=(key,))
    timer.daemon = True
    with _parked_lock:
        old = [w for w in _parked.pop(key, []) if w not in keep]
        _parked[key] = keep
        previous = _timers.pop(key, None)
        _timers[key] = timer
    if previous is not None:
        previous.cancel()
    _stop_all(old)
    timer.start()


def start_workers(run_fn: Callable | str, n: int, configs: Sequence[dict] = ()) -> int:
    """Start workers for the next sweep of this process now, so that their start-up (seconds:
    a fresh interpreter's imports, then ``run_fn.prepare(configs)``, which loads the compiled
    kernels) runs while the caller still prepares the sweep.

    ``run_fn`` may be given by name (``"module:function"``): then this process need not have
    imported it yet. The workers are kept like those of a finished sweep (:data:`KEEP_IDLE_S`);
    the next :func:`run_pool` with the same function and environment takes them. Returns how
    many workers are now kept for ``run_fn`` (at least ``n``; the live ones kept already count).
    """
    key = _reuse_key(run_fn)
    with _parked_lock:
        kept = [w for w in _parked.get(key, []) if w.proc.is_alive()]
        others = [k for k in _parked if k != key]
    for k in others:  # kept for another function or environment: not needed any more
        stop_idle_workers(k)
    fresh = [Worker(new_context(), run_fn) for _ in range(max(0, n - len(kept)))]
    for w in fresh:
        if configs:
            w.prepare(configs)
    if fresh:
        _park(run_fn, kept + fresh)
    return len(kept) + len(fresh)


def prepare_workers(run_fn: Callable | str, configs: Sequence[dict], n: int) -> int:
    """Keep at most ``n`` of the idle workers kept for ``run_fn`` (those never given a run
    are stopped at once, even while still starting up), and have each call
    ``run_fn.prepare(configs)`` before its first batch. Returns how many are kept."""
    key = _reuse_key(run_fn)
    with _parked_lock:
        kept = [w for w in _parked.get(key, []) if w.proc.is_alive()]
        extra = kept[n:]
        if extra:
            _parked[key] = kept[:n]
    _stop_all(extra)
    for w in kept[:n]:
        if configs:
            w.prepare(configs)
    return len(kept[:n])


def batch_size(run_times: Sequence[float], n_pending: int, n_workers: int) -> int:
    """How many runs to hand to a worker at once.

    Parameters
    ----------
    run_times : sequence of float
        Wall times of recently finished runs [s]; empty before the first result (then 1).
    n_pending : int
        Runs not yet handed out.
    n_workers : int
        Worker processes.

    Returns
    -------
    int
        About :data:`BATCH_SECONDS` of work (from the median run time), at most
        :data:`MAX_BATCH`, and at most an even share of a quarter of the pending runs per
        worker so that the last batches end together; at least 1.
    """
    if not run_times or n_pending <= 0:
        return 1
    typical = statistics.median(run_times)
    by_time = int(BATCH_SECONDS / typical) if typical > 0 else MAX_BATCH
    fair = n_pending // (4 * max(1, n_workers))
    return max(1, min(by_time, fair, MAX_BATCH))


def _crashed(deaths: int, how: str, elapsed: float) -> dict:
    return {"status": "crashed",
            "error": f"worker process died {deaths} times running this run; last: {how}",
            "wall_time": elapsed}


def _timed_out(elapsed: float, run_timeout: float) -> dict:
    return {"status": "timeout",
            "error": f"stopped after {elapsed:.1f} s (run timeout {run_timeout:g} s)",
            "wall_time": elapsed}


def run_pool(
    todo: Sequence[tuple[int, str, dict]],
    run_fn: Callable[[dict], Mapping],
    n_workers: int,
    run_timeout: float | None = None,
    notify: Callable[[str], None] | None = None,
) -> Iterator[tuple[int, str, dict]]:
    """Run ``run_fn`` on every ``(index, run_id, config)`` of ``todo`` in worker processes.

    Parameters
    ----------
    todo : sequence of (int, str, dict)
        The runs, in the order they are handed out.
    run_fn : callable
        Module-level (picklable by reference) ``run_fn(config) -> dict``.
    n_workers : int
        Worker processes (>= 1); never more than there are runs.
    run_timeout : float, optional
        Time limit of one run [s], from when its worker begins it (the first run of a batch:
        when the worker says it started; a later one: when the run before it was reported).
        ``None``: no limit.
    notify : callable, optional
        Receives one line for every worker lost or run stopped (for the progress output).

    Yields
    ------
    tuple of (int, str, dict)
        ``(index, run_id, result)`` in completion order; every run of ``todo`` exactly once.
        A run that killed :data:`MAX_ATTEMPTS` workers gives ``status="crashed"``, one past
        ``run_timeout`` gives ``status="timeout"``, both with an ``error`` text.
    """
    if not todo:
        return
    ctx = new_context()
    pending = collections.deque(todo)
    deaths: dict[str, int] = collections.Counter()
    run_times: collections.deque[float] = collections.deque(maxlen=20)
    workers = _take_workers(ctx, run_fn, max(1, min(n_workers, len(todo))))
    say = notify or (lambda _line: None)
    complete = False

    def finished(results):
        for result in results:
            wall = result[2].get("wall_time")
            if isinstance(wall, (int, float)) and wall == wall:
                run_times.append(float(wall))
        return results

    def hand_back(w):  # the runs of a lost worker's batch that it never began
        rest = w.unstarted()
        pending.extendleft(reversed(rest))
        return f"; {len(rest)} unstarted runs of its batch handed out again" if rest else ""

    try:
        while True:
            for i, w in enumerate(workers):
                if w.task is None and pending:
                    if not w.proc.is_alive():  # died while idle (no run to blame): replace
                        w.kill()
                        w = workers[i] = Worker(ctx, run_fn)
                    size = batch_size(run_times, len(pending), len(workers))
                    w.give([pending.popleft() for _ in range(min(size, len(pending)))])
            busy = [w for w in workers if w.task is not None]
            if not busy:
                complete = True
                return
            wait_s = 1.0
            if run_timeout is not None:
                now = time.monotonic()
                wait_s = max(0.0, min([wait_s] + [w.started + run_timeout - now
                                                  for w in busy if w.running]))
            handles = {}
            for w in busy:
                handles[w.conn] = w
                handles[w.proc.sentinel] = w
            ready = wait(list(handles), timeout=wait_s)
            handled: set[int] = set()
            for h in ready:
                w = handles[h]
                if id(w) in handled:
                    continue
                handled.add(id(w))
                dead = not w.proc.is_alive()  # first: then all it sent is in the pipe
                yield from finished(w.poll())
                if not dead or w.task is None:
                    continue
                # the worker died while holding a run: the first of what is left of its batch
                index, rid, cfg = w.task
                elapsed = time.monotonic() - w.started
                again = hand_back(w)
                how = signal_text(w.kill())
                workers[workers.index(w)] = Worker(ctx, run_fn)
                deaths[rid] += 1
                if deaths[rid] < MAX_ATTEMPTS:
                    say(f"sweep: worker lost ({how}) running {rid}; retrying it on a fresh "
                        f"worker{again}")
                    pending.appendleft((index, rid, cfg))
                    continue
                say(f"sweep: run {rid} killed its worker {deaths[rid]} times ({how}); "
                    f"recorded as crashed{again}")
                yield index, rid, _crashed(deaths[rid], how, elapsed)
            if run_timeout is not None:
                now = time.monotonic()
                for i, w in enumerate(workers):
                    if not w.overdue(run_timeout, now):
                        continue
                    yield from finished(w.poll())  # what finished just in time
                    if not w.overdue(run_timeout, now):
                        continue
                    index, rid, _cfg = w.task
                    again = hand_back(w)
                    w.kill()
                    workers[i] = Worker(ctx, run_fn)
                    say(f"sweep: run {rid} exceeded the time limit of {run_timeout:g} s; "
                        f"worker stopped and replaced{again}")
                    yield index, rid, _timed_out(now - w.started, run_timeout)
    finally:
        if complete:  # every run done: keep the workers for the next sweep
            _park(run_fn, workers)
        else:  # interrupted or failed: stop them now (a busy one is killed)
            for w in workers:
                if w.task is not None:
                    w.kill()
            _stop_all([w for w in workers if w.task is None])


class IsolatedRunner:
    """One persistent child process that runs one run at a time, with the pool's guarantees.

    Used where the runs cannot be spread over our own pool: on a Dask worker with a time limit
    (the Dask worker keeps one child; a hung or crashing run costs the child, not the Dask
    worker) and for ``serial`` with a time limit. :meth:`run` retries a run whose child died
    once on a fresh child, and stops a run past ``run_timeout`` by killing the child.

    Parameters
    ----------
    run_fn : callable
        Module-level ``run_fn(config) -> dict``.
    """

    def __init__(self, run_fn: Callable[[dict], Mapping]):
        self.run_fn = run_fn
        self._ctx = new_context()
        self._worker: Worker | None = None

    def run(self, index: int, rid: str, cfg: dict, run_timeout: float | None) -> dict:
        """Result dict of one run (``crashed``/``timeout`` results as in :func:`run_pool`)."""
        for attempt in range(1, MAX_ATTEMPTS + 1):
            if self._worker is None:
                self._worker = Worker(self._ctx, self.run_fn)
            w = self._worker
            w.give([(index, rid, cfg)])
            while True:
                timeout = None
                if run_timeout is not None and w.running:
                    timeout = max(0.0, w.started + run_timeout - time.monotonic())
                ready = wait([w.conn, w.proc.sentinel], timeout=timeout)
                results = w.poll()
                if results:
                    return results[0][2]
                elapsed = time.monotonic() - w.started
                if w.proc.is_alive():
                    if ready:  # it only said that it began the run
                        continue
                    w.kill()
                    self._worker = None
                    return _timed_out(elapsed, run_timeout)
                how = signal_text(w.kill())
                self._worker = None
                if attempt == MAX_ATTEMPTS:
                    return _crashed(attempt, how, elapsed)
                break
        raise AssertionError("unreachable")  # pragma: no cover

    def close(self) -> None:
        """Stop the child process."""
        if self._worker is not None:
            self._worker.stop()
            self._worker = None
