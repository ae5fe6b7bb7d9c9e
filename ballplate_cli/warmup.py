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


def _tiny_run(kind: str, method: str) -> None:
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import simulate

    simulate(make_scenario(kind=kind, period=1.0, duration=0.004, method=method))


def _cold_parts(kind: str, method: str) -> set[str]:
    """The compiled parts (components and loop entry points) a tiny run of ``kind`` with
    ``method`` would compile because the on-disk cache does not hold them."""
    from ballplate_cli.loop.assemble import assemble
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import loop_inputs

    loop = assemble(loop_inputs(make_scenario(kind=kind, period=1.0, duration=0.004, method=method))[0])
    return loop.cold_parts("run_adaptive" if method == "dopri5" else "run_fixed")


def kinds_and_methods(configs: Iterable[dict]) -> tuple[list[str], list[str]]:
    """The controller kinds and integrator methods of resolved configs (for :func:`warm_up`)."""
    kinds, methods = {}, {}
    for c in configs:
        kinds[c.get("controller", {}).get("kind", _default_kind())] = None
        methods[c.get("integrator", {}).get("method", "dopri5")] = None
    return list(kinds), list(methods)


def representative_configs(configs: Iterable[dict]) -> list[dict]:
    """The first config of each controller kind and of each integrator method: all that
    :func:`prepare_runs` needs to see of ``configs`` (a message small enough for a pipe)."""
    seen_kinds, seen_methods, out = set(), set(), []
    for c in configs:
        kinds, methods = kinds_and_methods([c])
        if kinds[0] not in seen_kinds or methods[0] not in seen_methods:
            seen_kinds.add(kinds[0])
            seen_methods.add(methods[0])
            out.append(c)
    return out


_PREPARED: set[tuple[str, str]] = set()


def _default_kind() -> str:
    from ballplate_cli.config import ControllerConfig

    return ControllerConfig.model_fields["kind"].default


def _warms_up(kind: str) -> bool:
    from ballplate_cli.control import registry

    entry = registry.find(kind)
    return entry is None or entry.warm_up


def prepare_runs(configs: Iterable[dict]) -> None:
    """Load (or compile) the kernels the runs of ``configs`` use, once per process.

    A sweep worker calls it before it starts the clock of a batch's time limit
    (``run_config.prepare``), so loading the kernels in a fresh worker, which takes seconds
    on a loaded machine, is not counted against the first run. A config whose
    ``metrics.measures`` asks for smoothness has SciPy's splines imported too
    (:func:`ballplate_cli.analysis.smoothness.load_splines`).
    """
    from ballplate_cli.config.measures import SMOOTHNESS

    configs = list(configs)
    kinds, methods = kinds_and_methods(configs)
    if any(SMOOTHNESS in ((c.get("metrics") or {}).get("measures") or ()) for c in configs):
        from ballplate_cli.analysis.smoothness import load_splines

        load_splines()
    for kind in kinds:
        for method in methods:
            if _warms_up(kind) and (kind, method) not in _PREPARED:
                _tiny_run(kind, method)
                _PREPARED.add((kind, method))


def warm_up(echo: Callable[[str], None] = _default_echo, threshold: float = 0.5,
            kinds: Iterable[str] | None = None, methods: Iterable[str] = ("dopri5",),
            configs: Iterable[dict] | None = None, load: bool = True) -> float:
    """Run a tiny simulation through the loops that ``kinds`` x ``methods`` use (or those of
    the resolved ``configs``; default: every registered controller with the default
    integrator), compiling what the on-disk cache does not hold; print a notice if that takes
    longer than ``threshold`` s. Returns the time taken [s].

    ``load=False``: when every loop is in the on-disk cache already, do nothing (a sweep whose
    runs go to worker processes: they load the loops themselves, and loading them here too
    cost ~0.8 s); a loop that must compile is still compiled here, once.

    A controller whose entry says ``warm_up=False`` (``optimal_tracking``: a tiny run would
    solve an optimal-control problem) is left to its first run; its law compiles there.
    """
    t0 = time.perf_counter()
    from ballplate_cli.control import registry

    if configs is not None:
        kinds, methods = kinds_and_methods(configs)
    jobs = [(k, m) for k in (registry.kinds() if kinds is None else kinds) for m in methods
            if _warms_up(k)]
    # announce only a real compilation: loading cached code is quiet, however long it takes
    cold = set().union(*(_cold_parts(*job) for job in jobs)) if jobs else set()
    if not cold and not load:
        return time.perf_counter() - t0
    done = threading.Event()

    def notice() -> None:
        if cold and not done.wait(threshold):
            n = len(cold)
            echo(f"ballplate: compiling {n} simulation kernel{'s' if n > 1 else ''} (first run on this "
                 "machine or after an update; cached on disk afterwards) ...")

    th = threading.Thread(target=notice, daemon=True)
    th.start()
    # the loop compiles once and each component once, whatever combines them: one process does
    # it all in the time of the loop plus a second or so a component
    for job in jobs:
        _tiny_run(*job)
    done.set()
    th.join()
    dt = time.perf_counter() - t0
    if cold and dt > threshold:
        echo(f"ballplate: kernels ready ({dt:.1f} s)")
    return dt
