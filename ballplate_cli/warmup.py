"""Compile (or load from numba's on-disk cache) every simulation kernel once, and say so.

The first run on a machine compiles the kernels (tens of seconds); numba caches them on disk
(the package's ``__pycache__`` and the assembled loops in ``~/.cache/ballplate/kernels``, see
:mod:`ballplate_cli.loop.assemble`) so every later process, including sweep workers, loads them
in a fraction of a second. :func:`warm_up` is called by the CLI before any simulation: on a cold cache
it tells the user what is happening instead of going silent, and in a sweep it compiles once in
the parent so the workers do not all compile at the same time.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterable


def _default_echo(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def warm_up(echo: Callable[[str], None] = _default_echo, threshold: float = 0.5,
            kinds: Iterable[str] | None = None, methods: Iterable[str] = ("dopri5",)) -> float:
    """Run a tiny simulation through the loops that ``kinds`` x ``methods`` use (default: every
    registered controller with the default integrator); print a notice if that takes longer than
    ``threshold`` s. Returns the time taken [s].
    """
    done = threading.Event()

    def notice() -> None:
        if not done.wait(threshold):
            echo("ballplate: compiling the simulation kernels (first run on this machine or after an "
                 "update; cached on disk afterwards, usually 10-40 s) ...")

    th = threading.Thread(target=notice, daemon=True)
    th.start()
    t0 = time.perf_counter()
    from ballplate_cli.control import registry
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import simulate

    for kind in (registry.kinds() if kinds is None else kinds):
        for method in methods:
            simulate(make_scenario(kind=kind, period=1.0, duration=0.004, method=method))
    done.set()
    th.join()
    dt = time.perf_counter() - t0
    if dt > threshold:
        echo(f"ballplate: kernels ready ({dt:.1f} s)")
    return dt
