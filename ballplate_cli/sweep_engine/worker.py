"""The worker processes of the sweep pool (:mod:`ballplate_cli.sweep_engine.pool`) and what they run.

A :class:`Worker` is one process started with loky's ``loky`` context (a fresh interpreter, no
fork of the parent, no re-import of the parent's ``__main__``), connected to the parent by a
pipe. It receives a batch ``[(index, run_id, config), ...]``, calls ``run_fn.prepare(configs)``
if ``run_fn`` has one (the simulation loads its compiled kernels there, so a fresh worker's
loading is not counted against its first run's time limit; a ``("prepare", configs)`` message
sent ahead of any batch, by :func:`ballplate_cli.sweep_engine.pool.start_workers`, does it
earlier), sends ``("start", None)`` when it
begins and ``("done", (index, run_id, result))`` after each run, and exits on ``None`` or
when the pipe closes (the parent is gone), without the interpreter's teardown (nothing is left
to write, and it takes longer than many runs). Workers are started with SIGINT blocked and then
ignore it: Ctrl-C is the parent's business, also while a worker is still importing.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from ballplate_cli.sweep_engine.records import json_value

__all__ = ["Worker", "execute", "function_name", "new_context", "signal_text"]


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


def _exit_when_orphaned(parent: int, every: float = 0.5) -> None:
    """Thread of a worker: exit quietly as soon as the parent is gone (``kill -9``, SIGTERM),
    even in the middle of a run, instead of finishing it for no one."""
    while os.getppid() == parent:
        time.sleep(every)
    os._exit(0)


def function_name(run_fn: Callable | str) -> str:
    """``"module:qualified_name"`` of a module-level function (a name given as such is
    returned as it is): what a worker imports to run it, and what tells two run functions
    apart."""
    if isinstance(run_fn, str):
        return run_fn
    return f"{run_fn.__module__}:{run_fn.__qualname__}"


def _resolve(run_fn: Callable | str) -> Callable:
    """The function a ``"module:qualified_name"`` names (imported here, in the worker)."""
    if not isinstance(run_fn, str):
        return run_fn
    import importlib

    module, _, qualname = run_fn.partition(":")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


#: Thread counts of the linear-algebra libraries in a worker, unless the environment sets them:
#: the runs' matrices are small (designs, filters), and with one worker per core more threads
#: only compete with the other workers (a 66-run sweep on two workers: 1.74x serial with
#: OpenBLAS's default threads, 1.98x with one, measured in the same bench).
WORKER_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _by_name(run_fn: Callable | str) -> Callable | str:
    """``run_fn`` as the name a worker imports it by, when the name leads back to it (a
    module-level function); otherwise the object itself (pickled, imported while unpickling)."""
    if isinstance(run_fn, str):
        return run_fn
    try:  # its module is imported already (run_fn comes from it): nothing is loaded here
        name = function_name(run_fn)
        found = _resolve(name)
    except (AttributeError, ImportError, TypeError):
        return run_fn
    return name if found is run_fn else run_fn


def _worker_main(conn, run_fn: Callable[[dict], Mapping] | str) -> None:
    """Worker process: receive a batch ``[(index, run_id, config), ...]``; send ``("start",)``
    and then ``(index, run_id, result)`` for each run as soon as it has finished. Exits quietly
    when the parent is gone: the pipe closes, a send fails, or the parent process changes.
    ``run_fn`` may be given by name (``"module:function"``), so that the parent need not have
    imported it to start the worker; it is then imported here after :data:`WORKER_THREADS` is
    in the environment, which the linear-algebra libraries read when they load."""
    for key, value in WORKER_THREADS.items():
        os.environ.setdefault(key, value)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    threading.Thread(target=_exit_when_orphaned, args=(os.getppid(),), daemon=True).start()
    try:
        run_fn = _resolve(run_fn)
        _serve(conn, run_fn)
    except (EOFError, OSError):  # the pipe broke: the parent is gone, no one to tell
        os._exit(0)
    _exit_now()


def _exit_now() -> None:
    """Exit the worker without tearing the interpreter down: every result has been sent, and
    the teardown of numba, llvmlite, scipy and pandas takes ~0.7 s, which the parent waits
    for when it stops its workers (at its own exit)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    os._exit(0)


def _prepare(run_fn: Callable[[dict], Mapping], configs: list) -> None:
    prepare = getattr(run_fn, "prepare", None)
    if callable(prepare):  # e.g. load the compiled kernels: not part of any run's time
        try:
            prepare(configs)
        except Exception:  # noqa: BLE001 - the run itself reports what is wrong
            pass


def _serve(conn, run_fn: Callable[[dict], Mapping]) -> None:
    while True:
        batch = conn.recv()
        if batch is None:
            return
        if isinstance(batch, tuple):  # ("prepare", configs): get ready before any batch
            _prepare(run_fn, batch[1])
            continue
        _prepare(run_fn, [cfg for _, _, cfg in batch])
        conn.send(("start", None))  # the time limit counts from here, not from start-up
        for index, rid, cfg in batch:  # each run begins when the one before has been sent
            conn.send(("done", (index, rid, execute(run_fn, cfg))))


def new_context() -> Any:
    from joblib.externals.loky.backend import get_context

    return get_context("loky")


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


class Worker:
    """One worker process and the batch of runs it holds (see the module docstring)."""

    def __init__(self, ctx: Any, run_fn: Callable | str):
        #: True once the worker was given a run; one that never was has nothing to finish
        #: and can be stopped by a kill, even while it is still starting up.
        self.used = False
        parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, _by_name(run_fn)), daemon=True)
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

    def prepare(self, configs: Sequence[dict]) -> None:
        """Have the idle worker call ``run_fn.prepare(configs)`` now, ahead of its first batch
        (it answers nothing; a batch sent meanwhile waits in the pipe)."""
        self.conn.send(("prepare", list(configs)))

    def give(self, batch: Sequence[tuple[int, str, dict]]) -> None:
        self.used = True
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
