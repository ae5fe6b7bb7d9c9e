"""The hardware components in the compiled loop's slots, run end to end.

Component-level physics (Kalman gain = Riccati solution, bounce, linkage at zero angle, poke
momentum) is tested in ``test_hardware_*.py``; ``test_hardware_closed_loop.py`` checks the
compiled loop against an independent Python loop. Here: what a user of ``simulate`` relies on.
"""

import numpy as np
import pytest

from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.hardware import HardwareSpec
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import loop_inputs, simulate
from ballplate_cli.runner import run_scenario

NOISY = {"position": {"noise": 0.001}}


def _lsed(**kw):
    _, m = run_scenario(make_scenario(**kw))
    return m["status"], m["lsed_normalized"]


def test_default_hardware_is_the_ideal_loop():
    a = simulate(make_scenario(sample_rate=200.0))
    b = simulate(make_scenario(sample_rate=200.0, hardware=HardwareSpec(sensors={}, estimator={"kind": "none"})))
    assert np.array_equal(a.state, b.state) and np.array_equal(a.torque, b.torque)


def test_same_seed_same_run_other_seed_other_run():
    def run(seed, key="r"):
        hw = HardwareSpec(sensors=NOISY, estimator={"kind": "kalman"}, seed=seed, run_key=key)
        return simulate(make_scenario(sample_rate=200.0, duration=3.0, hardware=hw)).state
    a, b, c, d = run(0), run(0), run(1), run(0, "other run")
    assert np.array_equal(a, b)
    assert not np.allclose(a, c) and not np.allclose(a, d)


def test_kalman_tracks_through_1mm_noise_where_finite_differences_lose_the_ball():
    """Feed-forward, 200 Hz, quadrifolium T_r = 6 s. With the thesis's gains (about 1.2e3 N m/m)
    1 mm of position noise is already ~1.2 N m of torque noise: differencing loses the ball,
    the Kalman filter (steady-state gain) keeps the LSED within 3x of the ideal sensor's. At
    0.1 mm both are stable and the Kalman filter is better."""
    ideal = _lsed(sample_rate=200.0)
    kal = _lsed(sample_rate=200.0, hardware=HardwareSpec(sensors=NOISY, estimator={"kind": "kalman"}))
    fd = _lsed(sample_rate=200.0, hardware=HardwareSpec(sensors=NOISY, estimator={"kind": "finite_difference"}))
    assert ideal[0] == kal[0] == "stable" and kal[1] < 3 * ideal[1]
    assert fd[0] != "stable"
    small = {"position": {"noise": 1e-4}}
    kal = _lsed(sample_rate=200.0, hardware=HardwareSpec(sensors=small, estimator={"kind": "kalman"}))
    fd = _lsed(sample_rate=200.0, hardware=HardwareSpec(sensors=small, estimator={"kind": "finite_difference"}))
    assert kal[0] == fd[0] == "stable" and kal[1] < fd[1]


@pytest.mark.parametrize("seed", [0, 1])
def test_with_a_detuned_lqr_both_estimators_survive_1mm_and_kalman_tracks_better(seed):
    """Both estimators survive 1 mm of position noise and the Kalman filter tracks better, with
    the LQR weight R raised 1000x over (3.15): a slower loop (K on
    e_x 1209 -> 43 N m/m, on e_x_dot 379 -> 17.5 N m s/m; closed-loop poles within |s| < 7 1/s
    instead of down to -87 1/s). At 1 mm of position noise, 200 Hz, quadrifolium T_r = 6 s, feed
    forward with finite differences (default 20 Hz low-pass) and with the Kalman filter both stay
    stable, and the Kalman filter's LSED is lower (about 1.1 mm against 11 mm). With the
    thesis's R the differencing loses the ball (test above)."""
    from ballplate_cli.control.lqr import THESIS_R
    res = {}
    for kind in ("finite_difference", "kalman"):
        res[kind] = _lsed(sample_rate=200.0, R=1000.0 * THESIS_R,
                          hardware=HardwareSpec(sensors=NOISY, estimator={"kind": kind}, seed=seed))
    assert res["finite_difference"][0] == res["kalman"][0] == "stable", res
    assert res["kalman"][1] < 0.5 * res["finite_difference"][1], res


def test_a_noisy_sensor_needs_a_sampled_controller():
    with pytest.raises(ValueError, match="controller.sample_rate"):
        simulate(make_scenario(hardware=HardwareSpec(sensors=NOISY, estimator={"kind": "kalman"})))


@pytest.mark.parametrize("velocity, time", [((0.1, 0.0), 7.0), ((0.3, 0.0), 3.0),
                                            ((0.0, 0.3), 3.0), ((-0.2, 0.2), 7.0)])
def test_resmooth_recovers_pokes_that_diverge_without_it(velocity, time):
    """Feed forward, quadrifolium T_r = 6 s: pokes up to 0.3 m/s in any direction, in the
    transient or in steady state, are lost without recovery and recovered with it (0.5 m/s is
    lost either way; README, "Hardware realism")."""
    hw = HardwareSpec(disturbances=({"kind": "poke", "time": time, "velocity": list(velocity)},))
    assert _lsed(hardware=hw)[0] != "stable"
    status, lsed = _lsed(hardware=hw, recovery="resmooth")
    assert status == "stable" and lsed < 2e-3


def test_the_velocity_term_of_the_trigger_catches_a_poke_before_the_ball_has_moved():
    """With recovery_horizon 0 (position error alone) the 0.3 m/s poke at 3 s is detected too
    late and the ball is lost; with the default 0.2 s it is recovered (test above)."""
    hw = HardwareSpec(disturbances=({"kind": "poke", "time": 3.0, "velocity": [0.3, 0.0]},))
    assert _lsed(hardware=hw, recovery="resmooth", recovery_horizon=0.0)[0] != "stable"


@pytest.mark.parametrize("kind, curve", [("integral", (2, 1)), ("integral", (1, 1)),
                                         ("sliding_mode", (2, 1)), ("feedforward", (3, 1)),
                                         ("feedforward", (1, 1))])
def test_resmooth_never_fires_without_a_disturbance(kind, curve):
    """The trigger is the error's excess over its own running mean, so the integral
    controller's 3.7 cm tracking error and every controller's start-up transient (feed forward:
    2.2 cm) leave the run exactly as without recovery (the old absolute 2 cm trigger re-smoothed
    the integral controller until it lost the ball)."""
    kw = dict(kind=kind, model="coupled", n=curve[0], d=curve[1], r=0.15, period=6.0)
    a = simulate(make_scenario(**kw))
    b = simulate(make_scenario(recovery="resmooth", **kw))
    assert a.status == "stable"
    assert np.array_equal(a.state, b.state) and np.array_equal(a.torque, b.torque)
    # and the same trigger does fire at a lower threshold: the comparison above can fail
    c = simulate(make_scenario(recovery="resmooth", recovery_threshold=0.002, **kw))
    assert not np.array_equal(a.state[:len(c.state)], c.state[:len(a.state)])


def test_poke_jumps_the_recorded_velocity_by_the_configured_amount():
    hw = HardwareSpec(disturbances=({"kind": "poke", "time": 1.0, "velocity": [0.02, -0.01]},))
    base = simulate(make_scenario(method="rk4", dt=1e-3, duration=2.0))
    poked = simulate(make_scenario(method="rk4", dt=1e-3, duration=2.0, hardware=hw))
    i = int(np.flatnonzero(np.isclose(base.t, 1.0))[0])
    np.testing.assert_array_equal(poked.state[:i], base.state[:i])  # identical before the poke
    dv = poked.state[i, [1, 5]] - base.state[i, [1, 5]]
    np.testing.assert_allclose(dv, [0.02, -0.01], rtol=0, atol=1e-12)


#: A poke small enough that the torques do not saturate after it (a saturation kink, which
#: no integrator lands on, would cost RK4 its order and blur the comparison with dopri5).
DV = (0.005, -0.003)


def _poked(method, t_poke, dt=1e-3, duration=1.0, **kw):
    hw = HardwareSpec(disturbances=({"kind": "poke", "time": t_poke, "velocity": list(DV)},))
    return simulate(make_scenario(method=method, dt=dt, duration=duration, hardware=hw, **kw))


def _python_fixed(method, t_poke, dt=1e-3, duration=1.0):
    """An independent fixed-step loop of the same closed loop (continuous-time controller): the
    step with the poke inside is split at the poke; returns the state on the grid n dt."""
    scn = make_scenario(method=method, dt=dt, duration=duration,
                        hardware=HardwareSpec(disturbances=({"kind": "poke", "time": t_poke,
                                                             "velocity": list(DV)},)))
    slots, inputs = loop_inputs(scn)
    loop = assemble(slots)

    def f(t, z):
        dz = np.empty(10)
        loop.closed_loop_rhs(t, z, inputs, dz)
        return dz

    def step(t, z, h):
        k1 = f(t, z)
        if method == "euler":
            return z + h * k1
        k2 = f(t + 0.5 * h, z + 0.5 * h * k1)
        k3 = f(t + 0.5 * h, z + 0.5 * h * k2)
        k4 = f(t + h, z + h * k3)
        return z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    z = np.zeros(10)
    z[:8] = scn.x0
    nsteps = int(round(duration / dt))
    out, done = [], False
    for n in range(nsteps):
        t, t1 = n * dt, (n + 1) * dt
        if not done and abs(t_poke - t) <= 1e-9 * dt:
            z[[1, 5]] += DV
            done = True
        out.append(z.copy())
        if not done and t < t_poke < t1 - 1e-9 * dt:
            z = step(t, z, t_poke - t)
            z[[1, 5]] += DV
            done = True
            z = step(t_poke, z, t1 - t_poke)
        else:
            z = step(t, z, dt)
    out.append(z.copy())
    return np.array(out)


@pytest.mark.parametrize("method", ["rk4", "euler"])
@pytest.mark.parametrize("t_poke", [0.5, 0.5003])
def test_fixed_step_poke_lands_on_its_time(method, t_poke):
    """Off the grid (0.5003 s with dt = 1 ms) the step is split at the poke; on a grid point
    (0.5 s) the poke is applied there, as a poke always was. The grid stays n dt."""
    traj = _poked(method, t_poke)
    want = _python_fixed(method, t_poke)
    np.testing.assert_allclose(traj.t, np.arange(1001) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(traj.state, want[:, :8], rtol=0, atol=1e-11)
    late = _python_fixed(method, 0.501)  # the next grid point
    if t_poke != 0.5:
        assert np.abs(late[-1, :8] - traj.state[-1]).max() > 1e-6


def test_rk4_poke_between_grid_points_matches_a_tight_dopri5_run():
    """RK4 at 1 ms with the poke 0.3 ms after a grid point agrees with dopri5 at rtol 1e-10
    to RK4's error (2e-8 here); applying the poke at the next grid point (0.7 ms late) is off by
    more than 1e-5 (the ball's rates, m/s and rad/s)."""
    exact = _poked("dopri5", 0.5003, rtol=1e-10, atol=1e-12, max_step=1e-3)
    assert exact.t[-1] == pytest.approx(1.0, abs=1e-12)
    split = _poked("rk4", 0.5003)
    late = _poked("rk4", 0.501)
    err = np.abs(split.state[-1] - exact.state[-1]).max()
    err_late = np.abs(late.state[-1] - exact.state[-1]).max()
    assert err < 1e-7 and err_late > 100 * err
    # and the state at the poke's grid neighbours: before it identical to an unpoked run
    base = simulate(make_scenario(method="rk4", dt=1e-3, duration=1.0))
    np.testing.assert_array_equal(split.state[:501], base.state[:501])


def test_barrier_and_angle_stop_keep_the_ball_on_the_plate():
    """T_r = 3 s is beyond the feed-forward controller: with the thesis's edge the ball leaves
    the plate; with the barrier and a 0.25 rad u-joint stop it bounces and the run goes on."""
    stop = simulate(make_scenario(period=3.0))
    assert stop.status == "off_plate"
    traj = simulate(make_scenario(period=3.0, hardware=HardwareSpec(edge="barrier", angle_limit=0.25)))
    hw = traj.meta["params"]["half_width"]
    assert traj.status == "stable" and traj.t[-1] == pytest.approx(12.0)
    assert np.abs(traj.state[:, [0, 4]]).max() <= hw + 1e-12
    assert np.abs(traj.state[:, [2, 6]]).max() <= 0.25 + 1e-12


def test_linkage_at_small_angles_is_the_gear_ratio():
    """Near the origin the linkage's ratio is 2.21 (0.25 / 0.113): regulation with small plate
    angles gives nearly the gear-ratio run."""
    a = simulate(make_scenario(setpoint="regulation", x0=(0.01, 0, 0, 0, 0.01, 0, 0, 0), duration=5.0))
    b = simulate(make_scenario(setpoint="regulation", x0=(0.01, 0, 0, 0, 0.01, 0, 0, 0), duration=5.0,
                               hardware=HardwareSpec(actuator={"model": "linkage"})))
    assert b.status == "stable"
    n = min(len(a.t), len(b.t), 200)
    diff = np.abs(a.torque[:n] - b.torque[:n]).max()
    assert 0.0 < diff < 0.01 * np.abs(a.torque[:n]).max()
