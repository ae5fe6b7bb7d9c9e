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
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import statistics
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from multiprocessing.connection import wait
from typing import Any

from ballplate_cli.study.records import json_value

__all__ = ["BATCH_SECONDS", "MAX_ATTEMPTS", "IsolatedRunner", "batch_size", "execute",
           "run_pool", "signal_text"]

#: Worker deaths a run may cause before it is recorded ``crashed`` (1 = retried once).
MAX_ATTEMPTS = 2

#: Work per batch handed to a worker [s of measured run time].
BATCH_SECONDS = 0.5

#: Most runs in one batch.
MAX_BATCH = 32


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


def execute(run_fn: Callable[[dict], Mapping], cfg: dict) -> dict:
    """Call ``run_fn`` and turn its outcome into a JSON-safe result dict. Never raises Exception.

    An exception of ``run_fn`` becomes ``{"status": "error", "error": "<Type>: <message>"}``;
    a missing ``status`` defaults to ``"ok"`` and a missing ``wall_time`` is measured [s].
    """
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


def signal_text(exitcode: int | None) -> str:
    """How a worker process ended: ``"signal SIGKILL (9)"`` or ``"exit code 3"``."""
    if exitcode is None:
        return "unknown exit"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"signal {name} ({-exitcode})"
    return f"exit code {exitcode}"


def _worker_main(conn, run_fn: Callable[[dict], Mapping]) -> None:
    """Worker process: receive a batch ``[(index, run_id, config), ...]``; send ``("start",)``
    and then ``(index, run_id, result)`` for each run as soon as it has finished."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    while True:
        try:
            batch = conn.recv()
        except (EOFError, OSError):  # parent gone
            return
        if batch is None:
            return
        conn.send(("start", None))  # the time limit counts from here, not from start-up
        for index, rid, cfg in batch:  # each run begins when the one before has been sent
            conn.send(("done", (index, rid, execute(run_fn, cfg))))


def _context() -> Any:
    from joblib.externals.loky.backend import get_context

    return get_context("loky")


def _crashed(deaths: int, how: str, elapsed: float) -> dict:
    return {"status": "crashed",
            "error": f"worker process died {deaths} times running this run; last: {how}",
            "wall_time": elapsed}


def _timed_out(elapsed: float, run_timeout: float) -> dict:
    return {"status": "timeout",
            "error": f"stopped after {elapsed:.1f} s (run timeout {run_timeout:g} s)",
            "wall_time": elapsed}


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread while a worker is started, so the worker inherits the block.

    The signal mask survives fork and exec, so a Ctrl-C that reaches the process group while a
    worker interpreter is still importing (before :func:`_worker_main` ignores SIGINT) does not
    kill it with a traceback on the terminal. A SIGINT meant for the parent in that moment stays
    pending and is delivered when the block is lifted.
    """
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        yield
        return
    # start the resource trackers first: the standard library's unblocks SIGINT after it has
    # started its own process (SIG_UNBLOCK, not a restore), which would lift our block
    from multiprocessing import resource_tracker as mp_tracker

    from joblib.externals.loky.backend import resource_tracker as loky_tracker

    mp_tracker.ensure_running()
    loky_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _start_even_from_a_daemon(proc: Any) -> None:
    """Start ``proc``, also inside a daemonic process (a Dask worker by default is one).

    ``multiprocessing`` refuses children of daemonic processes only so that they are not
    orphaned when the daemon exits; our child exits by itself when its pipe closes (EOF), so the
    flag is lifted for the moment of the start.
    """
    import multiprocessing

    config = multiprocessing.current_process()._config
    daemon = config.get("daemon")
    config["daemon"] = False
    try:
        with _sigint_blocked():
            proc.start()
    finally:
        if daemon is not None:
            config["daemon"] = daemon
        else:
            config.pop("daemon", None)


class _Worker:
    def __init__(self, ctx: Any, run_fn: Callable):
        parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, run_fn), daemon=True)
        _start_even_from_a_daemon(self.proc)
        child.close()
        self.conn = parent
        #: The runs handed to the worker and not finished yet; the first is running.
        self.batch: collections.deque[tuple[int, str, dict]] = collections.deque()
        self.running = False
        self.started = 0.0

    @property
    def task(self) -> tuple[int, str, dict] | None:
        """The run the worker is on (or about to begin), ``None`` when it is idle."""
        return self.batch[0] if self.batch else None

    def give(self, batch: Sequence[tuple[int, str, dict]]) -> None:
        self.batch = collections.deque(batch)
        self.running = False
        self.started = time.monotonic()
        self.conn.send(list(batch))

    def unstarted(self) -> list[tuple[int, str, dict]]:
        """The runs of the batch after the current one (never begun), removed from it."""
        rest = list(self.batch)[1:]
        while len(self.batch) > 1:
            self.batch.pop()
        return rest

    def poll(self) -> list[tuple[int, str, dict]]:
        """Read what the worker sent: note when it began a run; return the finished results."""
        results = []
        try:
            while self.conn.poll():
                kind, payload = self.conn.recv()
                if kind == "start":
                    self.running = True
                    self.started = time.monotonic()
                else:
                    self.batch.popleft()
                    results.append(payload)
                    self.started = time.monotonic()  # the next run of the batch begins now
                    self.running = bool(self.batch)
        except (EOFError, OSError):
            pass
        return results

    def overdue(self, run_timeout: float | None, now: float) -> bool:
        return (run_timeout is not None and self.task is not None and self.running
                and now - self.started >= run_timeout)

    def kill(self) -> int | None:
        if self.proc.is_alive():
            try:  # loky's Popen has no kill(); SIGKILL cannot be ignored or delayed
                os.kill(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.join(timeout=10)
        self.conn.close()
        return self.proc.exitcode

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(timeout=2)
        self.kill()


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
        Time limit of one run [s], from when a worker receives it. ``None``: no limit.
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
    ctx = _context()
    pending = collections.deque(todo)
    deaths: dict[str, int] = collections.Counter()
    run_times: collections.deque[float] = collections.deque(maxlen=20)
    workers = [_Worker(ctx, run_fn) for _ in range(max(1, min(n_workers, len(todo))))]
    say = notify or (lambda _line: None)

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
                        w = workers[i] = _Worker(ctx, run_fn)
                    size = batch_size(run_times, len(pending), len(workers))
                    w.give([pending.popleft() for _ in range(min(size, len(pending)))])
            busy = [w for w in workers if w.task is not None]
            if not busy:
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
                workers[workers.index(w)] = _Worker(ctx, run_fn)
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
                    workers[i] = _Worker(ctx, run_fn)
                    say(f"sweep: run {rid} exceeded the time limit of {run_timeout:g} s; "
                        f"worker stopped and replaced{again}")
                    yield index, rid, _timed_out(now - w.started, run_timeout)
    finally:
        for w in workers:  # ask the idle ones to exit, all at once, then collect everyone
            if w.task is None:
                try:
                    w.conn.send(None)
                except (OSError, ValueError):
                    pass
        for w in workers:
            if w.task is None:
                w.proc.join(timeout=2)
            w.kill()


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
        self._ctx = _context()
        self._worker: _Worker | None = None

    def run(self, index: int, rid: str, cfg: dict, run_timeout: float | None) -> dict:
        """Result dict of one run (``crashed``/``timeout`` results as in :func:`run_pool`)."""
        for attempt in range(1, MAX_ATTEMPTS + 1):
            if self._worker is None:
                self._worker = _Worker(self._ctx, self.run_fn)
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
