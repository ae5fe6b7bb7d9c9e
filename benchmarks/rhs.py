"""Item 1: cost of one plant right-hand side (coupled, decoupled, linear), in a compiled loop.

Not cached on disk (``cache=False``): numba's cache does not notice changes in the functions
these loops call, so a cached loop could time stale code. Compiling them takes well under a
second.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballplate_cli.model import plant
from ballplate_cli.model.params import PlantParameters
from benchmarks.common import _timed


@njit(cache=False)
def _loop_coupled(states, inputs, p, n, out):
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.coupled_rhs(states[k], inputs[k], p, 0, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


@njit(cache=False)
def _loop_decoupled(states, inputs, p, n, out):
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.decoupled_rhs(states[k], inputs[k], p, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


@njit(cache=False)
def _loop_linear(states, inputs, A, B, n, out):
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.linear_rhs(states[k], inputs[k], A, B, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


@njit(cache=False)
def _loop_empty(states, inputs, p, n, out):
    """The same loop without the call: its per-iteration cost is the loop overhead."""
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        s = states[k]
        u = inputs[k]
        out[1] = s[0] + u[0]
        acc += out[1] + s[7]
    return acc


def _make_ws_loop(fn):
    """Loop over an allocation-free ``coupled_rhs_ws(s, u, p, axle, out, ws)``, if plant has one."""

    @njit(cache=False)
    def loop(states, inputs, p, n, out, ws):
        m = states.shape[0]
        acc = 0.0
        for i in range(n):
            k = i % m
            fn(states[k], inputs[k], p, 0, out, ws)
            acc += out[1] + out[3] + out[5] + out[7]
        return acc

    return loop


@njit(cache=False)
def _loop_slot(states, inputs, pp, n, out):
    """The engine's plant slot: :func:`plant.thesis_plant` (coupled, Cholesky solve, generated)."""
    m = states.shape[0]
    acc = 0.0
    for i in range(n):
        k = i % m
        plant.thesis_plant(states[k], inputs[k], pp, out)
        acc += out[1] + out[3] + out[5] + out[7]
    return acc


def random_states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random plant states (within the plate, angles up to 0.5 rad) and torques [N m]."""
    rng = np.random.default_rng(seed)
    lim = np.array([0.25, 1.0, 0.5, 3.0] * 2)
    return rng.uniform(-lim, lim, size=(n, 8)), rng.uniform(-1.33, 1.33, size=(n, 2))


def coupled_us_per_call(n_calls: int, reps: int) -> float:
    """Median µs per call of the coupled RHS in the compiled loop, timed alone (the first
    figure of :func:`bench_rhs`): the bench times it again at its end, to see whether the
    machine got busy while it ran."""
    p = PlantParameters().vector()
    states, inputs = random_states(1024)
    out = np.empty(8)
    _loop_coupled(states, inputs, p, 10, out)
    med, _, _ = _timed(lambda: _loop_coupled(states, inputs, p, n_calls, out), reps)
    return med / n_calls * 1e6


def bench_rhs(n_calls: int, reps: int) -> dict:
    """µs per RHS call of each model inside a compiled loop, and per call from Python."""
    params = PlantParameters()
    p = params.vector()
    A, B = plant.linear_matrices(params)
    states, inputs = random_states(1024)
    out = np.empty(8)
    loops = {
        "coupled": lambda n: _loop_coupled(states, inputs, p, n, out),
        "decoupled": lambda n: _loop_decoupled(states, inputs, p, n, out),
        "linear": lambda n: _loop_linear(states, inputs, A, B, n, out),
        "loop_overhead": lambda n: _loop_empty(states, inputs, p, n, out),
        "coupled_slot": lambda n: _loop_slot(states, inputs, plant.plant_vector("coupled", params), n, out),
    }
    res: dict = {"rhs_us": {}, "rhs_us_min": {}}
    for name, fn in loops.items():
        fn(10)  # compile / warm up
        med, mn, _ = _timed(lambda: fn(n_calls), reps)
        key = "rhs_loop_overhead_us" if name == "loop_overhead" else None
        if key:
            res[key] = med / n_calls * 1e6
        else:
            res["rhs_us"][name] = med / n_calls * 1e6
            res["rhs_us_min"][name] = mn / n_calls * 1e6
    ws_fn = getattr(plant, "coupled_rhs_ws", None)
    if ws_fn is not None:  # scratch-array form (no allocation per call), where plant provides it
        loop = _make_ws_loop(ws_fn)
        ws = np.empty(getattr(plant, "WS_SIZE", 64))
        loop(states, inputs, p, 10, out, ws)
        med, _, _ = _timed(lambda: loop(states, inputs, p, n_calls, out, ws), reps)
        res["rhs_us_ws"] = {"coupled": med / n_calls * 1e6}
    # One call from the Python interpreter (numba dispatch + argument unboxing).
    s, u = states[0].copy(), inputs[0].copy()
    n_py = max(2000, n_calls // 20)
    calls = {
        "coupled": lambda: plant.coupled_rhs(s, u, p, 0, out),
        "decoupled": lambda: plant.decoupled_rhs(s, u, p, out),
        "linear": lambda: plant.linear_rhs(s, u, A, B, out),
    }
    res["rhs_python_call_us"] = {}
    for name, call in calls.items():
        call()

        def many(call=call):
            for _ in range(n_py):
                call()

        med, _, _ = _timed(many, reps)
        res["rhs_python_call_us"][name] = med / n_py * 1e6
    res["rhs_calls_per_rep"] = n_calls
    res["rhs_python_calls_per_rep"] = n_py
    return res


