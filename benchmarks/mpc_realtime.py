"""Worst-case compute time of one ``orbit_mpc`` controller sample (target: <= 1 ms).

The controller is designed for the quadrifolium at T_r = 2 s sampled at 200 Hz (the torque bound
is active along much of the orbit, so many samples solve a constrained QP). The law's compiled
:func:`ballplate_cli.control.orbit_mpc.controller.command` is then timed, one call at a time,
on states of a closed-loop run plus random deviations of up to 2 cm, 0.1 m/s, 0.03 rad and
0.3 rad/s (which make the box active), each call both warm-started (as in the loop) and cold
(the workspace reset first: no warm start, the active-set solver's worst case). A call's time
includes the Python call overhead (~1 us), so the figures are upper bounds.

The same controller with the re-planned recovery (``controller.recovery: replan``) is timed on
the same deviations: the calls that start a plan (the deviation exceeds the trigger) build the
MPC's horizon of it at once, the others extend it by a few steps, so ``mpc_replan_sample_max_us``
is the worst sample of a recovery.
"""

from __future__ import annotations

import time

import numpy as np


def bench_mpc_realtime(period: float = 2.0, sample_rate: float = 200.0, calls: int = 2000,
                       seed: int = 0) -> dict:
    """Per-sample compute time of the orbit MPC [us] and the active-set iterations.

    Returns
    -------
    dict
        ``mpc_sample_max_us``, ``mpc_sample_p99_us``, ``mpc_sample_median_us`` (warm-started),
        ``mpc_sample_cold_max_us`` (no warm start), ``mpc_max_iterations``, ``mpc_cap_hits``,
        ``mpc_constrained_share`` (calls whose unconstrained solution left the box),
        ``mpc_horizon``, ``mpc_phases``, ``mpc_target_us`` (1000).
    """
    from ballplate_cli.control.orbit_mpc import controller as mpc
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import simulate

    scn = make_scenario(kind="orbit_mpc", period=period, sample_rate=sample_rate)
    traj = simulate(scn)
    cp = scn.design.cp
    rng = np.random.default_rng(seed)
    scale = np.array([0.02, 0.1, 0.03, 0.3] * 2)
    u = np.empty(2)
    aux = np.empty(6)
    z = np.zeros(10)
    mpc.command(0.0, z, cp, u, aux)  # compile (or load) before timing
    mpc.reset_workspace(cp)
    warm, cold, iters = [], [], []
    picks = rng.integers(traj.t.size, size=calls)
    for i in picks:
        t = float(traj.t[i])
        z[:8] = traj.state[i] + rng.uniform(-1, 1, 8) * scale
        t0 = time.perf_counter_ns()
        it = mpc.command(t, z, cp, u, aux)
        warm.append(time.perf_counter_ns() - t0)
        iters.append(abs(it))
    stats = mpc.workspace_stats(cp)
    for i in picks[: calls // 4]:
        mpc.reset_workspace(cp)
        z[:8] = traj.state[i] + rng.uniform(-1, 1, 8) * scale
        t0 = time.perf_counter_ns()
        mpc.command(float(traj.t[i]), z, cp, u, aux)
        cold.append(time.perf_counter_ns() - t0)
    warm_us = np.asarray(warm) / 1e3
    replan = _replan_times(period, sample_rate, traj, picks, rng, scale)
    return {**replan, "mpc_sample_max_us": float(warm_us.max()),
            "mpc_sample_p99_us": float(np.percentile(warm_us, 99)),
            "mpc_sample_median_us": float(np.median(warm_us)),
            "mpc_sample_cold_max_us": float(np.max(cold) / 1e3),
            "mpc_max_iterations": int(max(iters)), "mpc_cap_hits": int(stats["cap_hits"]),
            "mpc_constrained_share": stats["constrained"] / max(stats["solves"], 1.0),
            "mpc_horizon": int(cp[1]), "mpc_phases": int(cp[0]), "mpc_target_us": 1000.0}


def _replan_times(period, sample_rate, traj, picks, rng, scale) -> dict:
    """Worst and median call [us] of the re-planning controller on deviated states, and how many
    of the calls started a plan."""
    from ballplate_cli.control.orbit_mpc import controller as mpc
    from ballplate_cli.loop.scenario import make_scenario

    cp = make_scenario(kind="orbit_mpc", period=period, sample_rate=sample_rate,
                       recovery="replan").design.cp
    u = np.empty(2)
    aux = np.empty(6)
    z = np.zeros(10)
    mpc.command(0.0, z, cp, u, aux)
    mpc.reset_workspace(cp)
    times = []
    for i in picks:
        z[:8] = traj.state[i] + rng.uniform(-1, 1, 8) * scale
        t0 = time.perf_counter_ns()
        mpc.command(float(traj.t[i]), z, cp, u, aux)
        times.append(time.perf_counter_ns() - t0)
    us = np.asarray(times) / 1e3
    return {"mpc_replan_sample_max_us": float(us.max()),
            "mpc_replan_sample_median_us": float(np.median(us)),
            "mpc_replans": int(mpc.workspace_stats(cp)["replans"])}


if __name__ == "__main__":
    import json

    print(json.dumps(bench_mpc_realtime(), indent=2))
