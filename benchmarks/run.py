"""Item 2: one closed-loop run through the simulator, and the floor it is measured against.

The *floor* is what a bare hand-written loop costs: fixed-step classical RK4 over the
generated coupled right-hand side (:func:`ballplate_cli.model.plant.coupled_beta_outer`, the
same code the engine calls) with the feed-forward law (3.51) written inline and the setpoint
evaluated at every stage by the same compiled evaluator
(:func:`ballplate_cli.setpoints.compiled.setpoint_eval`); no recording, no failure checks, no
saturation bookkeeping beyond the clip. It
makes as many RHS evaluations as our default (dopri5) run, so ``overhead_vs_floor`` = ``run_s`` /
``floor_run_s`` is the price of everything the simulator does besides the physics.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballplate_cli.model import plant
from ballplate_cli.setpoints.compiled import SCRATCH, setpoint_eval
from benchmarks.common import RUN_DT, RUN_KIND, RUN_PERIOD, _timed

#: Stages per dopri5 step that call the RHS (7 stages, the 7th reused as the next step's 1st).
DOPRI5_NEW_STAGES = 6


@njit(cache=False)
def _floor_rhs(t, z, p, axle, K, ff, tmax, sp, tab, u, dz, ws):
    """Closed loop dz/dt (8 plant states + 2 error integrals) with the feed-forward law inline."""
    setpoint_eval(t, sp, tab, ws)
    for i in range(2):
        o = 6 * i
        j = 4 * i
        v = ff * tab[o + 5] + K[i, 0] * z[8 + i] + K[i, 1] * (tab[o] - z[j]) \
            + K[i, 2] * (tab[o + 1] - z[j + 1]) + K[i, 3] * (tab[o + 3] - z[j + 2]) \
            + K[i, 4] * (tab[o + 4] - z[j + 3])
        u[i] = min(max(v, -tmax), tmax)
    plant.coupled_beta_outer(z, u, p, dz)
    dz[8] = tab[0] - z[0]
    dz[9] = tab[6] - z[4]


@njit(cache=False)
def floor_loop(z0, t_end, nsteps, p, axle, K, ff, tmax, sp):
    """Fixed-step RK4 from ``z0`` over ``[0, t_end]`` in ``nsteps`` steps; the final state only."""
    n = z0.shape[0]
    z = z0.copy()
    zt = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tab = np.empty(12)
    u = np.empty(2)
    ws = np.empty(SCRATCH)
    h = t_end / nsteps
    for step in range(nsteps):
        t = step * h
        _floor_rhs(t, z, p, axle, K, ff, tmax, sp, tab, u, k1, ws)
        for i in range(n):
            zt[i] = z[i] + 0.5 * h * k1[i]
        _floor_rhs(t + 0.5 * h, zt, p, axle, K, ff, tmax, sp, tab, u, k2, ws)
        for i in range(n):
            zt[i] = z[i] + 0.5 * h * k2[i]
        _floor_rhs(t + 0.5 * h, zt, p, axle, K, ff, tmax, sp, tab, u, k3, ws)
        for i in range(n):
            zt[i] = z[i] + h * k3[i]
        _floor_rhs(t + h, zt, p, axle, K, ff, tmax, sp, tab, u, k4, ws)
        for i in range(n):
            z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return z


@njit(cache=False)
def floor_trajectory(z0, t_end, nsteps, p, axle, K, ff, tmax, sp):
    """:func:`floor_loop` keeping every step's state and derivative (for its accuracy, untimed)."""
    n = z0.shape[0]
    Z = np.empty((nsteps + 1, n))
    D = np.empty((nsteps + 1, n))
    z = z0.copy()
    zt = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tab = np.empty(12)
    u = np.empty(2)
    ws = np.empty(SCRATCH)
    h = t_end / nsteps
    for step in range(nsteps + 1):
        t = step * h
        _floor_rhs(t, z, p, axle, K, ff, tmax, sp, tab, u, D[step], ws)
        Z[step] = z
        if step == nsteps:
            break
        k1 = D[step]
        for i in range(n):
            zt[i] = z[i] + 0.5 * h * k1[i]
        _floor_rhs(t + 0.5 * h, zt, p, axle, K, ff, tmax, sp, tab, u, k2, ws)
        for i in range(n):
            zt[i] = z[i] + 0.5 * h * k2[i]
        _floor_rhs(t + 0.5 * h, zt, p, axle, K, ff, tmax, sp, tab, u, k3, ws)
        for i in range(n):
            zt[i] = z[i] + h * k3[i]
        _floor_rhs(t + h, zt, p, axle, K, ff, tmax, sp, tab, u, k4, ws)
        for i in range(n):
            z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return Z, D


def floor_arguments(scn, nsteps: int) -> tuple:
    """The positional arguments of :func:`floor_loop` for a scenario (coupled plant, beta outer)."""
    if scn.model != "coupled" or scn.axle_order != "beta_outer":
        raise ValueError("the floor loop is written for the coupled plant with the beta axle outer")
    z0 = np.zeros(10)
    z0[:8] = scn.x0
    ff = 1.0 if scn.kind == "feedforward" else 0.0
    return (z0, float(scn.duration), int(nsteps), scn.params.vector(), scn.axle_code,
            np.ascontiguousarray(scn.gains.matrix(), dtype=float), ff, float(scn.params.torque_max),
            scn.setpoint.packed)


def dopri5_rhs_evaluations(traj) -> tuple[int, str]:
    """RHS evaluations of an adaptive run: ``meta['nfev']`` when the simulator reports it, else
    ``1 + 6 * accepted steps`` (a lower bound: rejected steps cost 6 more each)."""
    nfev = traj.meta.get("nfev")
    if nfev:
        return int(nfev), "simulator"
    steps = int(traj.meta.get("steps", len(traj.t) - 1))
    return 1 + DOPRI5_NEW_STAGES * steps, "1 + 6 x accepted steps (rejected steps not counted)"


def floor_lsed(scn, nsteps: int) -> float:
    """Steady-state normalized LSED of the floor loop's own trajectory (same metric as ours)."""
    from types import SimpleNamespace

    from ballplate_cli.runner import trajectory_metrics

    Z, D = floor_trajectory(*floor_arguments(scn, nsteps))
    t = np.linspace(0.0, scn.duration, nsteps + 1)
    # trajectory_metrics resamples positions with their velocities (state columns 1 and 5).
    traj = SimpleNamespace(t=t, state=Z[:, :8], torque=np.zeros((t.size, 2)),
                           torque_cmd=np.zeros((t.size, 2)), status="stable", failure_time=None)
    return float(trajectory_metrics(traj, scn)["lsed_normalized"])


def bench_floor(scn, traj, reps: int) -> dict:
    """Time :func:`floor_loop` with as many RHS evaluations as ``traj`` (our default run)."""
    nfev, source = dopri5_rhs_evaluations(traj)
    nsteps = max(1, round(nfev / 4))
    args = floor_arguments(scn, nsteps)
    floor_loop(*args)  # compile
    med, mn, _ = _timed(lambda: floor_loop(*args), reps)
    return {"floor_run_s": med, "floor_run_s_min": mn, "floor_rk4_steps": nsteps,
            "floor_rhs_evaluations": 4 * nsteps, "run_rhs_evaluations": nfev,
            "run_rhs_evaluations_source": source,
            "floor_lsed_normalized": floor_lsed(scn, nsteps)}


def bench_run(reps: int) -> dict:
    """Wall time of ``run_scenario`` for the item-2 scenario at the default integrator settings.

    Also times the same run with fixed-step RK4 at 1 ms (``run_s_rk4_1ms``), breaks the default
    run down into setpoint preparation + compiled kernel (``simulate``) and metrics, and times
    the floor (:func:`bench_floor`).
    """
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import simulate
    from ballplate_cli.runner import run_scenario, trajectory_metrics

    scn = make_scenario(kind=RUN_KIND, period=RUN_PERIOD)
    run_scenario(scn)  # warm-up (loads or compiles the kernel)
    med, mn, _ = _timed(lambda: run_scenario(scn), reps)
    traj, m = run_scenario(scn)
    t_sim, _, _ = _timed(lambda: simulate(scn), reps)
    t_metrics, _, _ = _timed(lambda: trajectory_metrics(traj, scn), reps)
    steps = int(traj.meta.get("steps", len(traj.t) - 1))
    scn_rk4 = make_scenario(kind=RUN_KIND, period=RUN_PERIOD, method="rk4", dt=RUN_DT)
    run_scenario(scn_rk4)
    t_rk4, _, _ = _timed(lambda: run_scenario(scn_rk4), reps)
    _, m_rk4 = run_scenario(scn_rk4)
    res = {
        "run_method": scn.method,
        "run_rtol": scn.rtol,
        "run_atol": scn.atol,
        "run_s": med,
        "run_s_min": mn,
        "run_lsed_normalized": m["lsed_normalized"],
        "run_status": m["status"],
        "run_steps": steps,
        "run_s_rk4_1ms": t_rk4,
        "run_lsed_normalized_rk4_1ms": m_rk4["lsed_normalized"],
        "run_breakdown_s": {"simulate": t_sim, "metrics": t_metrics,
                            "other": max(med - t_sim - t_metrics, 0.0)},
        "_scenario": scn,
    }
    res.update(bench_floor(scn, traj, reps))
    res["overhead_vs_floor"] = med / res["floor_run_s"]
    return res
