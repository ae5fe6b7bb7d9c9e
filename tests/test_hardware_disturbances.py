"""Disturbances and recovery metrics: pokes, torque pulses, random pokes, recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.analysis.recovery import recovery_per_event
from ballplate_cli.hardware.disturbances import (
    EVENT_WIDTH,
    POKE,
    PULSE_END,
    PULSE_START,
    apply_event,
    design_disturbances,
    disturbance_torque,
    report_events,
)
from ballplate_cli.hardware.mismatch import run_rng
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import AXLE_CODES, ball_global, coupled_energy

P = PlantParameters()


def _rng():
    return run_rng(0, "d", "disturbances")


@pytest.mark.parametrize("axle", ["beta_outer", "gamma_outer"])
def test_poke_changes_the_balls_momentum_by_exactly_the_configured_amount(axle):
    dv = (0.3, -0.12)
    times, data = design_disturbances([{"kind": "poke", "time": 7.0, "velocity": list(dv)}],
                                      10.0, _rng())
    np.testing.assert_array_equal(times, [7.0])
    rng = np.random.default_rng(5)
    p = P.vector()
    for _ in range(20):
        x = rng.uniform(-1, 1, 8) * [0.2, 0.5, 0, 2.0, 0.2, 0.5, 0, 2.0]  # level plate, any rates
        before, after = np.empty(4), np.empty(4)
        ball_global(x, p, AXLE_CODES[axle], before)
        x1 = x.copy()
        apply_event(0, data, x1)
        ball_global(x1, p, AXLE_CODES[axle], after)
        # base-frame momentum of the ball (coupled model's geometry)
        np.testing.assert_allclose(P.m_b * (after[2:] - before[2:]), P.m_b * np.array(dv),
                                   rtol=0, atol=1e-15)
        changed = np.flatnonzero(x1 != x)
        assert set(changed) <= {1, 5}
        np.testing.assert_allclose(x1[[1, 5]] - x[[1, 5]], dv, rtol=0, atol=1e-15)


def test_poke_energy_change_is_the_rolling_balls():
    """At rest plate and level: energy change 7/10 m_b (|v1|^2 - |v0|^2) (rolling solid sphere)."""
    _, data = design_disturbances([{"kind": "poke", "time": 1.0, "velocity": [0.3, 0.4]}], 2.0, _rng())
    x = np.array([0.05, 0.1, 0, 0, -0.03, -0.2, 0, 0])
    x1 = x.copy()
    apply_event(0, data, x1)
    de = coupled_energy(x1, P.vector(), 0) - coupled_energy(x, P.vector(), 0)
    v0, v1 = np.hypot(0.1, -0.2), np.hypot(0.4, 0.2)
    assert de == pytest.approx(0.7 * P.m_b * (v1**2 - v0**2), rel=1e-12)


def test_torque_pulse_is_active_on_its_interval_only_and_its_edges_are_stops():
    events = [{"kind": "torque_pulse", "time": 3.0, "duration": 0.5, "torque": [0.2, -0.1]},
              {"kind": "poke", "time": 1.0, "velocity": [0.1, 0.0]},
              {"kind": "torque_pulse", "time": 3.25, "duration": 1.0, "torque": [0.05, 0.05]}]
    times, data = design_disturbances(events, 10.0, _rng())
    np.testing.assert_array_equal(times, [1.0, 3.0, 3.25, 3.5, 4.25])
    rows = data.reshape(-1, EVENT_WIDTH)
    np.testing.assert_array_equal(rows[:, 0], [POKE, PULSE_START, PULSE_START, PULSE_END, PULSE_END])
    np.testing.assert_array_equal(report_events(data), [0, 1, 2])
    for t, want in [(2.999, (0, 0)), (3.0, (0.2, -0.1)), (3.3, (0.25, -0.05)),
                    (3.5, (0.05, 0.05)), (4.25, (0, 0))]:
        tq = np.array([1.0, 1.0])
        disturbance_torque(t, data, tq)
        np.testing.assert_allclose(tq, np.array(want) + 1.0, atol=1e-15, err_msg=str(t))
    x = np.arange(8.0)
    apply_event(1, data, x)  # a pulse start does not touch the state
    np.testing.assert_array_equal(x, np.arange(8.0))


def test_random_pokes_are_seeded_poisson_with_fixed_speed():
    ev = [{"kind": "random_pokes", "rate": 2.0, "speed": 0.2, "start": 1.0}]
    t1, d1 = design_disturbances(ev, 1000.0, run_rng(1, "a", "disturbances"))
    t2, d2 = design_disturbances(ev, 1000.0, run_rng(1, "a", "disturbances"))
    t3, _ = design_disturbances(ev, 1000.0, run_rng(1, "b", "disturbances"))
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(d1, d2)
    assert len(t3) != len(t1) or not np.allclose(t3, t1)
    assert t1.min() > 1.0 and t1.max() < 1000.0
    assert len(t1) == pytest.approx(2.0 * 999.0, rel=4 / math.sqrt(2 * 999.0))
    gaps = np.diff(t1)
    assert gaps.mean() == pytest.approx(0.5, rel=0.1)
    rows = d1.reshape(-1, EVENT_WIDTH)
    np.testing.assert_allclose(np.hypot(rows[:, 3], rows[:, 4]), 0.2)


@pytest.mark.parametrize("events, match", [
    ([{"kind": "push", "time": 1.0}], "kind"),
    ([{"kind": "poke", "time": 1.0, "velocity": 0.3}], "velocity"),
    ([{"kind": "poke", "time": -1.0, "velocity": [0, 0]}], "time"),
    ([{"kind": "torque_pulse", "time": 1.0, "duration": 0, "torque": [0, 0]}], "duration"),
    ([{"kind": "random_pokes", "rate": 0, "speed": 0.1}], "rate"),
    ([{"kind": "poke", "time": 1.0, "velocity": [0, 0], "mass": 1}], "unknown"),
])
def test_bad_disturbances_are_refused(events, match):
    with pytest.raises(ValueError, match=match):
        design_disturbances(events, 10.0, _rng())


def test_events_after_the_run_are_dropped_and_none_is_empty():
    t, d = design_disturbances([{"kind": "poke", "time": 12.0, "velocity": [1, 0]}], 10.0, _rng())
    assert t.size == 0 and d.size == 0
    t, d = design_disturbances(None, 10.0, _rng())
    assert t.size == 0 and d.size == 0


def _trace(t, bumps):
    """Error traces: a bump decaying like e^{-(t - te) / tau} of height h, on a 1 mm floor."""
    e = np.full_like(t, 0.001)
    for te, h, tau in bumps:
        after = t >= te
        e[after] += h * np.exp(-(t[after] - te) / tau)
    return np.column_stack([e, np.zeros_like(e)]), np.zeros((len(t), 2))


def test_recovery_time_and_peak_match_an_exponential_decay():
    t = np.arange(0, 20, 1e-3)
    xy, xy_d = _trace(t, [(5.0, 0.05, 0.4), (12.0, 0.02, 1.0)])
    res = recovery_per_event(t, xy, xy_d, [5.0, 12.0])
    # threshold = max(2 * 1 mm, 5 mm) = 5 mm; 1 mm + h e^{-s/tau} < 5 mm after s = tau ln(h / 4 mm)
    for r, (te, h, tau) in zip(res, [(5.0, 0.05, 0.4), (12.0, 0.02, 1.0)]):
        assert r["threshold"] == pytest.approx(0.005)
        assert r["pre_error"] == pytest.approx(0.001, abs=1e-8)
        assert r["peak_deviation"] == pytest.approx(0.001 + h)
        assert r["recovery_time"] == pytest.approx(tau * math.log(h / 0.004), abs=2e-3)


def test_recovery_threshold_follows_a_large_pre_event_error_and_unrecovered_is_nan():
    t = np.arange(0, 10, 1e-2)
    e = np.where(t < 4, 0.01, 0.01 + 0.05 * np.exp(-(t - 4)))
    xy = np.column_stack([np.zeros_like(e), e])
    res = recovery_per_event(t, xy, np.zeros_like(xy), [4.0])[0]
    assert res["threshold"] == pytest.approx(0.02)  # 2 x 10 mm pre-event error
    assert res["recovery_time"] == pytest.approx(math.log(5.0), abs=1e-2)
    e2 = np.where(t < 4, 0.001, 0.05)
    xy2 = np.column_stack([e2, np.zeros_like(e2)])
    res2 = recovery_per_event(t, xy2, np.zeros_like(xy2), [4.0])[0]
    assert math.isnan(res2["recovery_time"]) and res2["peak_deviation"] == pytest.approx(0.05)


def test_recovery_measures_use_the_event_times_the_loop_applied(monkeypatch):
    """A run records the disturbance start times it applied; the recovery measures read them
    instead of designing the (random) disturbances again from the seed."""
    from ballplate_cli.analysis import recovery
    from ballplate_cli.hardware import disturbances
    from ballplate_cli.loop.hardware import HardwareSpec
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import simulate

    hw = HardwareSpec(disturbances=({"kind": "random_pokes", "rate": 0.5, "speed": 0.05},
                                    {"kind": "poke", "time": 2.0, "velocity": [0.1, 0.0]}),
                      seed=3)
    scn = make_scenario(kind="feedforward", period=6.0, hardware=hw)
    traj = simulate(scn)
    applied = traj.meta["event_times"]
    assert 2.0 in applied and applied == sorted(applied) and len(applied) >= 2
    expected = recovery.recovery_metrics(traj, scn)

    def no_redesign(*args, **kwargs):
        raise AssertionError("the disturbances were designed again")

    monkeypatch.setattr(disturbances, "design_disturbances", no_redesign)
    got = recovery.recovery_metrics(traj, scn)
    assert got == expected and math.isfinite(got["peak_deviation"])
