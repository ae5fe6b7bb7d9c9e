"""``controller.kind: orbit_mpc``: periodic Riccati solution, compiled box QP and closed loop.

The compiled active-set QP is checked against OSQP on the controller's own QPs (random
deviations from the orbit, with bounds from the orbit's torque, many of them active); the
periodic Riccati solution for periodicity and for a stable closed-loop monodromy; the closed
loop for its torque bound (the command itself, before the actuator's saturation) and for
tracking the quadrifolium at least as well as optimal_tracking.
"""

from __future__ import annotations

import numpy as np
import pytest

from ballplate_cli.control.optimal_tracking.design import TrackingDesign
from ballplate_cli.control.optimal_tracking.solver import solve_reference
from ballplate_cli.control.optimal_tracking.table import reference_at, reference_table
from ballplate_cli.control.orbit_mpc import controller as mpc
from ballplate_cli.control.orbit_mpc.periodic import closed_loop_monodromy
from ballplate_cli.control.orbit_mpc.qp import box_qp
from ballplate_cli.control.orbit_mpc.settings import MpcSettings
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.runner import run_scenario

TMAX = PlantParameters().torque_max
#: QP solutions of the compiled solver and OSQP agree to this [N m] (OSQP at 1e-10, polished).
QP_TOL = 1e-6


@pytest.fixture(scope="module")
def tables():
    """The design tables at T_r = 2.5 s (the torque bound is active along the orbit)."""
    s = MpcSettings()
    orbit = solve_reference(TrackingDesign(period=2.5, margin=s.margin, n_intervals=s.n_intervals))
    assert orbit.ok
    table = reference_table(orbit)
    return table, mpc.build_tables(table, s, PlantParameters(), "beta_outer", "coupled", None)


def _qp_case(tables, rng):
    table, tb = tables
    M, N, h = tb["M"], tb["N"], tb["h"]
    k = int(rng.integers(M))
    dx = rng.normal(size=8) * np.array([0.02, 0.1, 0.03, 0.3] * 2)
    ur = np.empty(2)
    xr = np.empty(8)
    lo, hi = np.empty(2 * N), np.empty(2 * N)
    for j in range(N):
        reference_at((k + j) * h, table, xr, ur)
        lo[2 * j:2 * j + 2] = -TMAX - ur
        hi[2 * j:2 * j + 2] = TMAX - ur
    return tb["H"][k], tb["G"][k] @ dx, lo, hi


def _solve_compiled(H, g, lo, hi, v0=None, act0=None):
    n = g.size
    v = np.zeros(n) if v0 is None else v0.copy()
    act = np.zeros(n) if act0 is None else act0.copy()
    it = box_qp(np.ascontiguousarray(H), g, lo, hi, v, act, 200, np.empty(n * n), np.empty(n),
                np.empty(n), np.empty(n))
    return v, act, it


def test_compiled_qp_equals_osqp(tables):
    osqp = pytest.importorskip("osqp")
    import scipy.sparse as sps

    rng = np.random.default_rng(0)
    active_cases = 0
    for _ in range(40):
        H, g, lo, hi = _qp_case(tables, rng)
        v, act, it = _solve_compiled(H, g, lo, hi)
        assert it > 0
        solver = osqp.OSQP()
        solver.setup(P=sps.csc_matrix(np.triu(H)), q=g, A=sps.identity(g.size, format="csc"), l=lo, u=hi,
                     eps_abs=1e-11, eps_rel=1e-11, polishing=True, max_iter=200000, verbose=False)
        ref = solver.solve().x
        scale = max(1.0, np.abs(ref).max())
        assert np.abs(v - ref).max() <= QP_TOL * scale
        assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)
        active_cases += bool(np.any(act != 0))
    assert active_cases >= 10  # the bound is active in many of the cases, not only the free ones


def test_warm_start_gives_the_same_solution(tables):
    """From a shifted earlier solution (as the law warm-starts) the solver finds the same optimum."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        H, g, lo, hi = _qp_case(tables, rng)
        cold, _, _ = _solve_compiled(H, g, lo, hi)
        guess = np.clip(cold + rng.normal(size=cold.size) * 0.3, lo, hi)
        act = np.where(rng.random(cold.size) < 0.3, np.sign(rng.normal(size=cold.size)), 0.0)
        warm, _, it = _solve_compiled(H, g, lo, hi, guess, act)
        assert it > 0
        assert np.abs(warm - cold).max() <= 1e-9


def test_periodic_riccati_is_periodic_and_stabilising(tables):
    _, tb = tables
    om, ric = tb["orbit"], tb["riccati"]
    Q, R = tb["Q"], tb["R"]
    # one more backward period from P_0 returns P_0 (P_M = P_0)
    P = ric.P[0]
    for k in range(om.phases - 1, -1, -1):
        A, B = om.Ad[k], om.Bd[k]
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A - B @ K)
        if k in (0, om.phases // 2):
            assert np.abs(P - ric.P[k]).max() <= 1e-8 * np.abs(ric.P[k]).max()
            assert np.abs(K - ric.K[k]).max() <= 1e-8 * np.abs(ric.K[k]).max()
    assert np.all(np.linalg.eigvalsh(ric.P[0]) > 0)
    open_loop = closed_loop_monodromy(om, np.zeros_like(ric.K))
    assert np.abs(np.linalg.eigvals(open_loop)).max() > 1.0  # the plant alone is unstable
    assert np.abs(tb["floquet"]).max() < 1.0
    assert np.allclose(tb["floquet"], np.linalg.eigvals(closed_loop_monodromy(om, ric.K)))


def test_unconstrained_first_move_is_the_periodic_lqr(tables):
    _, tb = tables
    for k in (0, tb["M"] // 3, tb["M"] - 1):
        np.testing.assert_allclose(tb["Kv"][k][:2], -tb["riccati"].K[k], rtol=1e-7,
                                   atol=1e-9 * np.abs(tb["riccati"].K[k]).max())


def test_command_never_exceeds_the_torque_limit():
    """T_r = 2 s: the box is active along much of the orbit; the command itself stays inside."""
    scn = make_scenario(kind="orbit_mpc", period=2.0)
    traj, m = run_scenario(scn)
    stats = mpc.workspace_stats(scn.design.cp)
    assert traj.status == "stable"
    assert stats["constrained"] > 0 and stats["cap_hits"] == 0
    assert np.abs(traj.torque_cmd).max() <= TMAX * (1 + 1e-12)
    # it uses the torque the orbit leaves for feedback (the orbit keeps |T| <= T_max (1 - margin))
    assert np.abs(traj.torque_cmd).max() > TMAX * (1 - MpcSettings().margin) + 1e-4


@pytest.mark.parametrize("period", [3.0, 6.0])
def test_tracks_the_quadrifolium_at_least_as_well_as_optimal_tracking(period):
    _, ot = run_scenario(make_scenario(kind="optimal_tracking", period=period))
    scn = make_scenario(kind="orbit_mpc", period=period)
    _, m = run_scenario(scn)
    assert m["status"] == "stable"
    assert m["lsed_normalized"] <= ot["lsed_normalized"]
    assert np.abs(scn.design.info["floquet_max"]) < 1.0
    if period == 6.0:
        assert m["lsed_normalized"] < 1e-5  # exact tracking is feasible: the error is numerical


@pytest.mark.slow
def test_sampled_with_a_sample_of_delay():
    """200 Hz, one sample of delay (predicted over by the law), T_r = 3 s: with a 5 % planning
    margin the MPC stays on the plate and tracks better than optimal_tracking on the same loop."""
    from ballplate_cli.runner import run_config

    def run(kind, extra):
        return run_config({"plant": {"model": "coupled"},
                           "controller": {"kind": kind, "sample_rate": 200, "delay": 1, **extra},
                           "setpoint": {"kind": "rose", "r": 0.15, "period": 3.0}})

    ot = run("optimal_tracking", {})
    out = run("orbit_mpc", {"mpc": {"margin": 0.05}})
    assert out["status"] == "stable" and ot["status"] == "stable"
    assert out["lsed_normalized"] < ot["lsed_normalized"]
    assert out["peak_torque"] <= TMAX * (1 + 1e-12)
