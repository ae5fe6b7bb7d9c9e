"""Closed-loop simulation: Section 3.3.2-3.3.3 behaviour, convergence, reference agreement, failures."""

import numpy as np
import pytest

from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate, simulate_reference
from ballplate_cli.loop.trajectory import ARRAY_FIELDS, Trajectory
from ballplate_cli.runner import run_scenario, trajectory_metrics


def _consistent_x0(kind="feedforward", **kw):
    s = make_scenario(kind=kind, model="linear", smoothing="none", **kw)
    tab = s.setpoint.table(np.array([0.0]))[0]
    return [tab[0, 0], tab[0, 1], tab[0, 3], tab[0, 4], tab[1, 0], tab[1, 1], tab[1, 3], tab[1, 4]]


def test_linear_plant_feedforward_tracks_asymptotically_others_do_not():
    """Section 3.3.3, Figs 3.34-3.35: only the feed-forward controller tracks exactly."""
    x0 = _consistent_x0()
    ff = simulate(make_scenario(kind="feedforward", model="linear", smoothing="none", x0=x0, method="rk4", dt=1e-3))
    late = ff.t >= 18.0
    assert ff.status == "stable"
    assert np.abs(ff.error_xy[late]).max() < 1e-9
    off = simulate(make_scenario(kind="feedforward_off", model="linear", smoothing="none", x0=x0, method="rk4"))
    assert off.status == "stable"
    assert np.abs(off.error_xy[off.t >= 18.0]).max() > 1e-4
    integ = simulate(make_scenario(kind="integral", model="linear"))
    assert integ.status == "stable"
    assert np.abs(integ.error_xy[integ.t >= 18.0]).max() > 1e-3
    # with the thesis's smoothing the feed-forward error decays like exp(-0.5 t) (ERRATA)
    ff_s = simulate(make_scenario(kind="feedforward", model="linear"))
    e = np.abs(ff_s.error_xy[:, 0])
    assert 1e-7 < e[ff_s.t >= 12.0].max() < 1e-4
    assert e[ff_s.t >= 20.0].max() < e[(ff_s.t >= 12) & (ff_s.t < 16)].max() * 0.5


def test_feedforward_off_torque_feedback_approaches_t_hat():
    """Fig 3.32/3.36: with T_hat off, the feedback torque supplies (nearly) T_hat."""
    x0 = _consistent_x0()
    off = simulate(make_scenario(kind="feedforward_off", model="linear", smoothing="none", x0=x0, method="rk4"))
    on = simulate(make_scenario(kind="feedforward", model="linear", smoothing="none", x0=x0, method="rk4"))
    late = off.t >= 18
    t_hat = on.torque_ff[late, 0]
    diff = off.torque[late, 0] - t_hat
    assert np.abs(diff).max() < 0.1 * np.abs(t_hat).max()
    assert np.abs(diff).max() > 1e-4


def test_regulation_responses_of_integral_and_feedforward_coincide():
    a = simulate(make_scenario(kind="integral", setpoint="regulation", method="rk4"))
    b = simulate(make_scenario(kind="feedforward", setpoint="regulation", method="rk4"))
    assert np.abs(a.state - b.state).max() < 1e-10
    assert np.abs(a.torque - b.torque).max() < 1e-8


@pytest.mark.parametrize("kind", ["integral", "feedforward"])
@pytest.mark.parametrize("setpoint,target", [("regulation", (0.0, 0.0)), ("step", (-0.15, 0.0))])
def test_step_and_regulation_settle(kind, setpoint, target):
    tr = simulate(make_scenario(kind=kind, setpoint=setpoint, step_x=target[0], step_y=target[1], duration=25.0))
    assert tr.status == "stable"
    np.testing.assert_allclose(tr.state[-1, [0, 4]], target, atol=2e-4)
    assert np.abs(tr.state[-1, [2, 6]]).max() < 1e-3


@pytest.mark.parametrize("kind", ["feedforward", "integral", "sliding_mode"])
def test_halving_the_step_changes_steady_state_lsed_by_less_than_half_a_percent(kind):
    m = []
    for dt in (2e-3, 1e-3):
        scn = make_scenario(kind=kind, period=6.0, dt=dt, method="rk4")
        _, met = run_scenario(scn)
        assert met["status"] == "stable"
        m.append(met["lsed_normalized"])
    assert abs(m[1] - m[0]) / m[1] < 5e-3


@pytest.fixture(scope="module")
def tight_reference():
    """{method: (scenario, compiled run, tight solve_ivp run at the compiled run's times)}; one
    solve_ivp run (the closed loop does not depend on the method) serves both methods."""
    scns = {m: make_scenario(kind="feedforward", period=6.0, duration=12.0, method=m)
            for m in ("rk4", "dopri5")}
    fast = {m: simulate(s) for m, s in scns.items()}
    t_all = np.union1d(fast["rk4"].t, fast["dopri5"].t)
    ref = simulate_reference(scns["rk4"], rtol=1e-9, atol=1e-12, t_eval=t_all)
    out = {}
    for m, f in fast.items():
        idx = np.searchsorted(t_all, f.t)
        assert np.array_equal(t_all[idx], f.t)
        rows = {k: getattr(ref, k)[idx] for k in ARRAY_FIELDS}
        out[m] = (scns[m], f, Trajectory(**rows, status=ref.status, failure_time=ref.failure_time,
                                         meta=ref.meta))
    return out


@pytest.mark.parametrize("method", ["rk4", "dopri5"])
def test_compiled_kernel_agrees_with_tight_scipy_reference(method, tight_reference):
    scn, fast, ref = tight_reference[method]
    assert ref.status == "stable"
    # fixed-step RK4 at 2 ms is accurate to ~1e-7; dopri5 at rtol 1e-5 to ~1e-5 of each state's scale
    tol = 1e-6 if method == "rk4" else 1e-4 * np.abs(ref.state).max(axis=0)
    assert np.all(np.abs(fast.state - ref.state).max(axis=0) < tol)
    assert np.abs(fast.state[:, [0, 4]] - ref.state[:, [0, 4]]).max() < (1e-6 if method == "rk4" else 2e-5)
    mf = trajectory_metrics(fast, scn, discard_periods=1)
    mr = trajectory_metrics(ref, scn, discard_periods=1)
    assert abs(mf["lsed_normalized"] - mr["lsed_normalized"]) / mr["lsed_normalized"] < 5e-3


@pytest.mark.parametrize("method", ["rk4", "dopri5"])
def test_sliding_mode_agrees_with_reference_over_a_short_run(method):
    scn = make_scenario(kind="sliding_mode", period=6.0, duration=3.0, method=method)
    fast = simulate(scn)
    ref = simulate_reference(scn, rtol=1e-8, atol=1e-10, t_eval=fast.t)
    assert np.abs(fast.state[:, [0, 4]] - ref.state[:, [0, 4]]).max() < 1e-5


@pytest.mark.parametrize("kind", ["feedforward", "integral", "sliding_mode"])
@pytest.mark.parametrize("n,d,period", [(2, 1, 6.0), (1, 2, 4.5), (3, 1, 3.75)])
def test_adaptive_default_agrees_with_fine_fixed_step(kind, n, d, period):
    """The default dopri5 (rtol 1e-5) gives the LSED of RK4 at 1 ms within 0.5 %, same status;
    tightening its tolerances tenfold changes the LSED by less than 0.5 %."""
    _, fine = run_scenario(make_scenario(kind=kind, n=n, d=d, period=period, method="rk4", dt=1e-3))
    _, ad = run_scenario(make_scenario(kind=kind, n=n, d=d, period=period))
    assert (ad["status"] == "stable") == (fine["status"] == "stable")
    if fine["status"] == "stable":
        assert abs(ad["lsed_normalized"] / fine["lsed_normalized"] - 1) < 5e-3
        _, tight = run_scenario(make_scenario(kind=kind, n=n, d=d, period=period, rtol=1e-6, atol=1e-9))
        assert abs(ad["lsed_normalized"] / tight["lsed_normalized"] - 1) < 5e-3


def test_failures_are_classified_not_raised():
    tr = simulate(make_scenario(kind="integral", period=3.0))
    assert tr.status in ("off_plate", "diverged")
    assert tr.failure_time is not None and 0 < tr.failure_time < 12.0
    assert tr.t[-1] == pytest.approx(tr.failure_time)
    # without the plate edge the same run blows up instead
    tr2 = simulate(make_scenario(kind="integral", period=3.0, plate_edge=False))
    assert tr2.status == "diverged"
    _, met = run_scenario(make_scenario(kind="integral", period=3.0))
    assert np.isnan(met["lsed_normalized"]) and met["status"] == tr.status


def test_torque_is_saturated_at_the_limit():
    tr = simulate(make_scenario(kind="feedforward", period=3.75))
    assert np.abs(tr.torque).max() <= 1.33 + 1e-12
    assert np.abs(tr.torque_cmd).max() > 1.33


def test_sliding_mode_stays_in_boundary_layer_at_6s():
    """Fig 3.14: s1 stays within about BL_size of zero once on the surface."""
    tr = simulate(make_scenario(kind="sliding_mode", period=6.0))
    assert tr.status == "stable"
    late = tr.t > 6.0
    assert np.abs(tr.sliding[late]).max() < 2e-3


def test_trajectory_round_trip(tmp_path):
    tr = simulate(make_scenario(kind="sliding_mode", period=6.0, duration=2.0))
    p = tr.save(tmp_path / "run.npz")
    back = Trajectory.load(p)
    np.testing.assert_array_equal(back.state, tr.state)
    np.testing.assert_array_equal(back.sliding, tr.sliding)
    assert back.status == tr.status and back.meta["controller"] == "sliding_mode"


def test_what_consistent_smoothing_changes():
    """Smoothing mode (b): same steady state, different transient (see README, Conventions)."""
    res = {}
    for mode in ("componentwise", "consistent"):
        scn = make_scenario(kind="feedforward", period=6.0, smoothing=mode)
        tr, met = run_scenario(scn)
        assert met["status"] == "stable"
        res[mode] = (tr, met)
    a, b = res["componentwise"][1], res["consistent"][1]
    # the steady state is the same curve: LSEDs within a few percent
    assert abs(a["lsed_normalized"] / b["lsed_normalized"] - 1) < 0.05
    # the transient differs: consistent mode's first-order smoothing of x_s makes the velocity
    # setpoint jump at t = 0 ((x_d(0) - x0)/tau), so the feedback briefly saturates
    tr_c = res["consistent"][0]
    assert tr_c.setpoint[0, 1] == pytest.approx((0.15 - 0.075) / 1.0)
    assert res["componentwise"][0].setpoint[0, 1] == 0.0
    assert b["peak_torque"] == pytest.approx(1.33) and a["peak_torque"] < 1.0
