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


# OSQP 1.x warns that solve() will raise on failure by default; the solutions are compared below
@pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning")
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


def _rig_cfg(period, **mpc_settings):
    """The noisy rig: 200 Hz, one sample of delay, 1 mm camera noise, the Kalman filter."""
    return {"plant": {"model": "coupled"},
            "controller": {"kind": "orbit_mpc", "sample_rate": 200, "delay": 1, "tau": None,
                           "mpc": mpc_settings},
            "setpoint": {"kind": "rose", "r": 0.15, "period": period},
            "sensors": {"position": {"noise": 0.001}}, "estimator": {"kind": "kalman"}}


def test_torque_spread_is_the_feedback_noise_std(tables):
    """torque_spread is the largest std of K_k e over phases and axes for e ~ N(0, cov)."""
    _, tb = tables
    K = tb["riccati"].K
    rng = np.random.default_rng(1)
    A = rng.normal(size=(8, 8)) * np.array([1e-3, 1e-2, 1e-4, 1e-2] * 2)
    cov = A @ A.T
    e = rng.multivariate_normal(np.zeros(8), cov, size=20000)
    sample = max(np.std(e @ K[k].T, axis=0).max() for k in range(0, tb["M"], 25))
    exact = mpc.torque_spread(K[::25], cov)
    assert abs(sample - exact) < 0.03 * exact


def test_noise_aware_scale_meets_its_budget(tables):
    """The chosen scale's 3-sigma noise torque fits the budget and the next larger one's not."""
    from ballplate_cli.loop.hardware import estimate_covariance
    from ballplate_cli.loop.scenario import HardwareSpec
    from ballplate_cli.model.plant import linear_matrices

    table, _ = tables
    A, B = linear_matrices(PlantParameters(), "beta_outer")
    cov = estimate_covariance(HardwareSpec(sensors={"position": {"noise": 0.001}},
                                           estimator={"kind": "kalman"}),
                              design_A=A, design_B=B, sample_rate=200.0)
    s = MpcSettings()
    scale, spread = mpc.noise_aware_scale(table, s, PlantParameters(), "beta_outer", "coupled",
                                          200.0, cov)
    budget = s.noise_budget * TMAX
    assert scale < 1.0 and s.noise_sigmas * spread <= budget
    i = mpc.WEIGHT_SCALES.index(scale)
    bigger = s.model_copy(update={"q_position": s.q_position * mpc.WEIGHT_SCALES[i - 1],
                                  "q_velocity": s.q_velocity * mpc.WEIGHT_SCALES[i - 1]})
    tb = mpc.build_tables(table, bigger, PlantParameters(), "beta_outer", "coupled", 200.0)
    assert s.noise_sigmas * mpc.torque_spread(tb["riccati"].K, cov) > budget


def test_tuning_auto_follows_the_estimator():
    """auto is noise_aware with a Kalman estimate and fixed without one; noise_aware without an
    estimate is refused."""
    from ballplate_cli.config import config_from_dict
    from ballplate_cli.loop.scenario import scenario_from_config

    info = scenario_from_config(config_from_dict(_rig_cfg(6.0), source="t")).design.info
    assert info["tuning"] == "noise_aware" and info["weight_scale"] < 1.0
    assert info["margin"] >= info["noise_reserve"] > MpcSettings().margin
    assert info["q_position"] == pytest.approx(MpcSettings().q_position * info["weight_scale"])
    assert scenario_from_config(config_from_dict(_rig_cfg(6.0), source="t")).meta["design"] == info
    plain = make_scenario(kind="orbit_mpc", period=6.0).design.info
    assert plain["tuning"] == "fixed" and plain["margin"] == MpcSettings().margin
    with pytest.raises(ValueError, match="noise_aware needs"):
        make_scenario(kind="orbit_mpc", period=6.0, settings={"tuning": "noise_aware"})


@pytest.mark.slow
@pytest.mark.parametrize("period", [3.5, 3.0])
def test_noise_aware_keeps_the_ball_on_the_noisy_rig(period):
    """On the noisy rig the fixed tuning loses the ball; the noise-aware default keeps it."""
    from ballplate_cli.runner import run_config

    fixed = run_config(_rig_cfg(period, tuning="fixed"))
    aware = run_config(_rig_cfg(period))
    assert fixed["status"] != "stable"
    assert aware["status"] == "stable"
    assert aware["peak_torque"] <= TMAX * (1 + 1e-12)


@pytest.mark.slow
def test_a_wide_planning_margin_keeps_every_mismatched_draw_on_the_noisy_rig(tmp_path):
    """studies/hardware_mismatch_mpc.yaml against its nominal twin: with 10 % mismatch on six
    parameters (20 draws) a margin of 0.4 keeps every draw at T_r = 3.5 and 3 s, the median
    LSED within 1.5 times the same design's nominal value; the noise-aware default margin
    (about 0.05) loses draws at both periods."""
    from pathlib import Path

    import pandas as pd
    from typer.testing import CliRunner

    from ballplate_cli.cli import app

    studies = Path(__file__).resolve().parents[1] / "studies"
    r = CliRunner().invoke(app, ["study", str(studies / "hardware_mismatch_mpc.yaml"),
                                 str(studies / "hardware_mismatch_mpc_nominal.yaml"), "--out", str(tmp_path),
                                 "--jobs", "2"])
    assert r.exit_code == 0, r.output
    runs = pd.read_csv(tmp_path / "hardware_mismatch_mpc" / "runs.csv")
    nominal = pd.read_csv(tmp_path / "hardware_mismatch_mpc_nominal" / "runs.csv")
    for period in (3.5, 3.0):
        at = runs[(runs["setpoint.period"] == period)]
        wide = at[at["controller.mpc.margin"] == 0.4]
        assert len(wide) == 20 and (wide["status"] == "stable").all(), wide[["seed", "status"]]
        ref = nominal[(nominal["setpoint.period"] == period) & (nominal["controller.mpc.margin"] == 0.4)]
        assert (ref["status"] == "stable").all()
        assert wide["lsed_normalized"].median() <= 1.5 * ref["lsed_normalized"].median()
        narrow = at[at["controller.mpc.margin"] == 0.05]
        assert (narrow["status"] != "stable").sum() >= 3


@pytest.mark.slow
def test_the_3_s_poke_at_3_5_s_is_beyond_the_actuator():
    """docs/orbit-mpc.md: from the state the 0.5 m/s poke at t = 3 s leaves on the T_r = 3.5 s
    orbit, even the largest tilt-back torque (T_beta = -T_max from the poke on, any T_gamma)
    lets the ball reach the plate's edge within 0.3 s, and the MPC run fails at that time."""
    from scipy.integrate import solve_ivp

    from ballplate_cli import api
    from ballplate_cli.model.plant import plant_vector, thesis_plant

    def cfg(duration, pokes):
        return api.load({"plant": {"model": "coupled"},
                         "controller": {"kind": "orbit_mpc", "tau": None, "delay": 1, "sample_rate": 200,
                                        "mpc": {"q_position": 1e4, "q_velocity": 1e2, "margin": 0.05}},
                         "setpoint": {"kind": "rose", "n": 2, "d": 1, "r": 0.15, "period": 3.5},
                         "estimator": {"kind": "kalman"}, "duration": duration,
                         "metrics": {"discard_periods": 0}, "disturbances": pokes})

    before = api.simulate(cfg(3.0, [])).trajectory
    x0 = before.state[-1, :8].copy()
    x0[1] += 0.5  # the poke
    p = PlantParameters()
    pp = plant_vector("coupled", p, "beta_outer")
    edge = p.half_width

    def leaves(t_gamma):
        def f(t, s):
            dx = np.empty(8)
            thesis_plant(np.ascontiguousarray(s), np.array([-p.torque_max, t_gamma]), pp, dx)
            return dx

        def at_edge(t, s):
            return edge - abs(s[0])
        at_edge.terminal = True
        sol = solve_ivp(f, (0.0, 1.0), x0, events=at_edge, rtol=1e-10, atol=1e-12, max_step=1e-3)
        return sol.t_events[0]

    for t_gamma in (-p.torque_max, 0.0, p.torque_max):
        hit = leaves(t_gamma)
        assert hit.size == 1 and hit[0] < 0.3, (t_gamma, hit)
    run = api.simulate(cfg(14.0, [{"kind": "poke", "time": 3.0, "velocity": [0.5, 0.0]}]))
    assert run.metrics["status"] == "off_plate"
    assert abs(run.metrics["failure_time"] - 3.0 - leaves(0.0)[0]) < 0.02


def test_needed_torque_of_the_nominal_plant_is_the_orbits_own():
    """The mismatch-aware design's measure: the nominal plant needs exactly the orbit's torques
    (forward and inverse dynamics agree); a plate 20 % heavier needs more."""
    spec = dict(n=2, d=1, r=0.15, period=6.0, params=PlantParameters(), model="coupled",
                axle_order="beta_outer", margin=0.01, n_intervals=100)
    orbit = solve_reference(TrackingDesign(**spec))
    P = PlantParameters()
    peaks = mpc.needed_torque_peaks(orbit, P, [P, P.replace(I_p=1.2 * P.I_p)], "beta_outer", "coupled")
    assert peaks[0] == pytest.approx(np.max(np.abs(orbit.torque)), rel=1e-9)
    assert peaks[1] > peaks[0] * 1.01


def test_mismatch_margin_takes_the_first_margin_every_draw_fits(monkeypatch):
    """The ladder is walked from the design's own margin up; the first whose orbit every drawn
    plant can follow within T_max (1 - reserve) is kept (the needed torques stubbed: falling by
    0.1 T_max per step of the ladder)."""
    from ballplate_cli.control.orbit_mpc.settings import MpcSettings

    P = PlantParameters()
    td = TrackingDesign(n=2, d=1, r=0.15, period=6.0, params=P, model="coupled", axle_order="beta_outer",
                        margin=0.01, n_intervals=100)
    solved = []
    monkeypatch.setattr(mpc, "solve_reference", lambda d: solved.append(d.margin) or solve_reference(td))
    monkeypatch.setattr(mpc, "needed_torque_peaks",
                        lambda orbit, params, draws, axle, model: np.full(len(draws), (1.2 - 2 * len(solved) * 0.05) * 1.33))
    s = MpcSettings(mismatch={"I_p": 0.1}, mismatch_draws=5, mismatch_reserve=0.15)
    td2, _, info = mpc.mismatch_margin(td, solve_reference(td), s, P, "beta_outer", "coupled")
    # peaks 1.2, 1.1, 1.0, 0.9, 0.8 T_max for margins 0.01, 0.05, 0.1, 0.15, 0.2: 0.8 <= 0.85 first at 0.2
    assert solved == [0.05, 0.1, 0.15, 0.2] and td2.margin == 0.2
    assert info["mismatch_fits"] and info["mismatch_margin"] == 0.2 and info["mismatch_draws"] == 5


@pytest.mark.slow
def test_the_mismatch_aware_design_keeps_every_mismatched_draw_on_the_noisy_rig():
    """controller.mpc.mismatch states the 10 % uncertainty the study draws from; the design picks
    its margin (0.4 at T_r = 3.5 and 3 s) and keeps all 20 draws of each."""
    from ballplate_cli.config import config_from_dict
    from ballplate_cli.runner import run_config

    six = {k: 0.1 for k in ("r_b", "m_b", "z_b", "z_p", "m_p", "I_p")}
    for period in (3.5, 3.0):
        statuses = []
        for seed in range(20):
            cfg = {"plant": {"model": "coupled", "randomize": six}, "seed": seed,
                   "controller": {"kind": "orbit_mpc", "tau": None, "delay": 1, "sample_rate": 200,
                                  "mpc": {"mismatch": six}},
                   "setpoint": {"kind": "rose", "n": 2, "d": 1, "r": 0.15, "period": period},
                   "estimator": {"kind": "kalman"}, "sensors": {"position": {"noise": 0.001}},
                   "duration": 4 * period}
            statuses.append(run_config(config_from_dict(cfg).resolved())["status"])
        assert statuses == ["stable"] * 20, (period, statuses)


def _poke_rig(period, recovery, poke_time=3.0, noise=0.0, pn=None, **mpc_settings):
    """The rig of the hardware frontier (200 Hz, one sample of delay, Kalman filter, ``pn`` its
    ball process noise [m/s^2], None = default), poked with 0.5 m/s along x."""
    est = {"kind": "kalman", **({} if pn is None else {"process_noise": {"ball": pn}})}
    return {"plant": {"model": "coupled"},
            "controller": {"kind": "orbit_mpc", "sample_rate": 200, "delay": 1, "tau": None,
                           "recovery": recovery, "mpc": mpc_settings},
            "setpoint": {"kind": "rose", "r": 0.15, "period": period},
            "sensors": {"position": {"noise": noise}}, "estimator": est,
            "duration": 14.0,
            "disturbances": [{"kind": "poke", "time": poke_time, "velocity": [0.5, 0.0]}]}


def _plan(cp):
    """(t_0, h, states (n x 8), held torques (n x 2)) of the last plan in ``cp``."""
    o = int(cp[mpc._O_PLAN])
    n = int(cp[o + mpc._P_BUILT])
    r = int(cp[mpc._O_PROWS])
    rows = cp[r:r + mpc.PLAN_ROW * n].reshape(n, mpc.PLAN_ROW)
    return float(cp[o + mpc._P_T0]), float(cp[mpc._H]), rows[:, :8].copy(), rows[:, 8:].copy()


def test_replan_recovers_the_poke_the_orbit_tracker_loses():
    """T_r = 6 s, exact readings: without recovery the MPC loses the 0.5 m/s poke; re-planning
    brings the ball back, never commands more than T_max, and names its law in the outputs."""
    from ballplate_cli import api

    lost = api.simulate(_poke_rig(6.0, "none"))
    assert lost.status in ("off_plate", "diverged")
    run = api.simulate(_poke_rig(6.0, "replan"))
    assert run.status == "stable"
    assert run.metrics["recovery_time"] < 2.5
    assert run.metrics["lsed_normalized"] < 1e-4  # back on the orbit: exact tracking again
    assert np.abs(run.trajectory.torque_cmd).max() <= TMAX * (1 + 1e-12)
    assert run.trajectory.meta["recovery"] == "replan"
    assert run.trajectory.meta["design"]["recovery"] == "replan"


def test_the_plan_is_a_torque_feasible_trajectory_of_the_design_model():
    """The last plan of a recovery, integrated again from its first state under its own held
    torques by an accurate solver, gives its own states (RK4 at h = 10 ms: within 0.1 mm and
    1 mrad); its torques stay within T_max (1 - reserve)."""
    from scipy.integrate import solve_ivp

    from ballplate_cli.loop.simulation import simulate
    from ballplate_cli.model.plant import plant_vector, thesis_plant

    scn = make_scenario(kind="orbit_mpc", period=6.0, sample_rate=200, recovery="replan",
                        duration=5.0, hardware=_hardware_poke(3.0))
    traj = simulate(scn)
    cp = scn.design.cp
    assert traj.status == "stable" and mpc.workspace_stats(cp)["replans"] >= 1
    t0, h, X, U = _plan(cp)
    assert X.shape[0] == int(cp[mpc._NPLAN]) == round(scn.design.info["replan_horizon"] / h) + 1
    assert np.abs(U).max() <= TMAX * (1 + 1e-12)
    p = PlantParameters()
    pp = plant_vector("coupled", p, "beta_outer")

    def f(t, s):
        dx = np.empty(8)
        j = min(int(np.floor(t / h + 1e-9)), U.shape[0] - 1)
        thesis_plant(np.ascontiguousarray(s), np.ascontiguousarray(U[j]), pp, dx)
        return dx

    n = X.shape[0] - 1
    sol = solve_ivp(f, (0.0, n * h), X[0], t_eval=np.arange(n + 1) * h, rtol=1e-10, atol=1e-12,
                    max_step=h / 4)
    err = np.abs(sol.y.T - X)
    assert err[:, [0, 4]].max() < 1e-4 and err[:, [2, 6]].max() < 1e-3, err.max(axis=0)


def test_a_linear_design_plans_on_the_linear_model():
    """On the linear plant the controller is designed on (1.20), and so is its plan: integrated
    again with dx/dt = A x + B u under its own torques it gives its own states."""
    from scipy.integrate import solve_ivp

    from ballplate_cli.loop.simulation import simulate
    from ballplate_cli.model.plant import linear_matrices

    scn = make_scenario(kind="orbit_mpc", model="linear", period=6.0, sample_rate=200,
                        recovery="replan", duration=4.0, hardware=_hardware_poke(3.0))
    traj = simulate(scn)
    cp = scn.design.cp
    assert scn.design.info["model"] == "linear" and mpc.workspace_stats(cp)["replans"] >= 1
    assert traj.status == "stable"
    t0, h, X, U = _plan(cp)
    A, B = linear_matrices(PlantParameters(), "beta_outer")

    def f(t, s):
        return A @ s + B @ U[min(int(np.floor(t / h + 1e-9)), U.shape[0] - 1)]

    n = X.shape[0] - 1
    sol = solve_ivp(f, (0.0, n * h), X[0], t_eval=np.arange(n + 1) * h, rtol=1e-10, atol=1e-12,
                    max_step=h / 4)
    assert np.abs(sol.y.T - X)[:, [0, 4]].max() < 1e-4


def _hardware_poke(time):
    from ballplate_cli.loop.scenario import HardwareSpec

    return HardwareSpec(disturbances=({"kind": "poke", "time": time, "velocity": [0.5, 0.0]},))


def test_replan_only_where_the_controller_has_it(tmp_path):
    """A setpoint tracker has no re-planning (one line, exit 2, naming the values it accepts);
    orbit_mpc runs re-planning for resmooth, since it tracks its own plan."""
    import yaml
    from cli_in_process import run_cli

    cfg = tmp_path / "ff.yaml"
    cfg.write_text(yaml.safe_dump({"controller": {"kind": "feedforward", "recovery": "replan"}}))
    out = run_cli("simulate", cfg, "--out", tmp_path / "o")
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "controller.recovery" in out.stderr and "none, resmooth" in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()
    for field in ("margin", "replan_reserve"):  # a share of T_max that must leave something
        cfg.write_text(yaml.safe_dump({"controller": {"kind": "orbit_mpc", "mpc": {field: 1.0}}}))
        out = run_cli("simulate", cfg, "--out", tmp_path / "o")
        assert out.returncode == 2 and f"controller.mpc.{field}: must be < 1" in out.stderr
    scn = make_scenario(kind="orbit_mpc", period=6.0, sample_rate=200, recovery="resmooth",
                        duration=0.1)
    assert scn.recovery == "replan" and scn.meta["recovery"] == "replan"
    assert scn.recovery_vector()[0] == 0.0  # the loop's re-smoothing stays off


@pytest.mark.slow
@pytest.mark.parametrize("period, poke_time", [(3.0, 3.0), (3.0, 7.0), (3.5, 7.0), (6.0, 7.0)])
def test_replan_recovers_every_poke_within_the_actuator_on_exact_readings(period, poke_time):
    """docs/orbit-mpc.md's poke table, exact readings with the default design: re-planning
    recovers every 0.5 m/s poke but the one beyond the actuator (3 s at T_r = 3.5 s)."""
    from ballplate_cli import api

    run = api.simulate(_poke_rig(period, "replan", poke_time))
    assert run.status == "stable", run.metrics
    assert run.metrics["recovery_time"] < 2.5


@pytest.mark.slow
@pytest.mark.parametrize("period, poke_time, pn, margin", [
    (6.0, 3.0, None, 0.01), (3.5, 7.0, None, 0.01), (6.0, 3.0, 1.0, 0.01), (3.5, 7.0, 1.0, 0.01),
    (3.0, 3.0, 1.0, 0.01), (3.0, 7.0, 1.0, 0.01), (3.0, 3.0, None, 0.4)])
def test_replan_recovers_pokes_on_the_noisy_camera(period, poke_time, pn, margin):
    """The same on the 1 mm camera: with the Kalman filter's ball process noise at 1 m/s^2 the
    default design recovers every poke within the actuator; at its default 0.1 it recovers those
    at T_r = 6 s and the 7 s one at 3.5 s, and at T_r = 3 s only with a planning margin of 0.4."""
    from ballplate_cli import api

    run = api.simulate(_poke_rig(period, "replan", poke_time, noise=0.001, pn=pn, margin=margin))
    assert run.status == "stable", run.metrics
    assert run.metrics["recovery_time"] < 2.5
