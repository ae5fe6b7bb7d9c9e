"""Setpoints: rose curve (ERRATA item 1), smoothing modes (3.3), consistent angle (3.49), T_hat (3.47)."""

import math

import numpy as np
import pytest

from ballplate_cli.model import plant
from ballplate_cli.setpoints.setpoint import (
    AxisFilters,
    ExpSum,
    axis_setpoint,
    build_setpoint,
    rose_closing_angle,
    rose_curve,
    step_setpoint,
)


@pytest.fixture(scope="module")
def filters():
    A1, B1, A2, B2 = plant.axis_matrices()
    return AxisFilters.from_axis(A1, B1), AxisFilters.from_axis(A2, B2)


@pytest.mark.parametrize("n,d,angle", [(2, 1, 2 * math.pi), (1, 2, 4 * math.pi), (3, 1, math.pi),
                                       (1, 1, math.pi), (1, 3, 3 * math.pi), (2, 3, 6 * math.pi),
                                       (3, 5, 5 * math.pi), (4, 2, 2 * math.pi)])
def test_closing_angles(n, d, angle):
    assert rose_closing_angle(n, d) == pytest.approx(angle)


@pytest.mark.parametrize("n,d", [(2, 1), (1, 2), (3, 1), (1, 1), (1, 3), (2, 3), (3, 5)])
def test_rose_is_the_polar_rose_and_closes_after_one_period(n, d):
    r, T = 0.15, 6.0
    x, y = rose_curve(n, d, r, T)
    t = np.linspace(0, T, 2001)
    theta = rose_closing_angle(n, d) * t / T
    rho = r * np.cos(n / d * theta)
    np.testing.assert_allclose(x(t), rho * np.cos(theta), atol=1e-12)
    np.testing.assert_allclose(y(t), rho * np.sin(theta), atol=1e-12)
    # closed after T_r, with the same velocity
    np.testing.assert_allclose([x(T), y(T)], [x(0.0), y(0.0)], atol=1e-12)
    np.testing.assert_allclose([x.derivative()(T), y.derivative()(T)], [x.derivative()(0.0), y.derivative()(0.0)], atol=1e-10)
    # never farther than r from the origin, and reaches r
    rad = np.hypot(x(t), y(t))
    assert rad.max() == pytest.approx(r, rel=1e-6)


def test_circle_is_a_circle_not_a_line():
    x, y = rose_curve(1, 1, 0.15, 5.0)
    t = np.linspace(0, 5, 500)
    np.testing.assert_allclose(np.hypot(x(t) - 0.075, y(t)), 0.075, atol=1e-12)


def test_analytic_derivatives_match_finite_differences():
    x, _ = rose_curve(2, 1, 0.15, 4.0)
    t = np.linspace(0.1, 3.9, 50)
    h = 1e-5
    np.testing.assert_allclose(x.derivative()(t), (x(t + h) - x(t - h)) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(x.derivative(2)(t), (x(t + h) - 2 * x(t) + x(t - h)) / h**2, atol=1e-4)


def test_homogeneous_roots_of_3_49(filters):
    lo, hi = filters[0].homogeneous_roots()
    assert hi == pytest.approx(8.69, abs=0.01) and lo == -hi
    # (3.49) as printed: x_dd = -0.0927 beta_dd + 7.0071 beta
    assert filters[0].kappa == pytest.approx(-0.0927, abs=1e-4)
    assert filters[0].gamma0 == pytest.approx(7.0071, rel=5e-4)
    assert abs(filters[0].alpha) < 1e-12


def test_feedforward_torque_coefficients_have_the_corrected_sign(filters):
    f = filters[0]
    # T_hat = -1.175 x_dd - 2.2072 x + 4.82 beta  (ERRATA item 2)
    assert 1 / f.b2 == pytest.approx(-1.175, rel=1e-3)
    assert -f.a21 / f.b2 == pytest.approx(-2.2072, rel=1e-3)
    assert -f.a23 / f.b2 == pytest.approx(4.82, rel=1e-3)


def _linear_residuals(comps, f, t):
    pos, vel, acc, ang, rate, tq = (c(t) for c in comps)
    ang_dd = comps[4].derivative()(t)
    row2 = acc - (f.a21 * pos + f.a23 * ang + f.b2 * tq)
    row4 = ang_dd - (f.a41 * pos + f.a43 * ang + f.b4 * tq)
    ode = acc - f.kappa * ang_dd - f.alpha * pos - f.gamma0 * ang
    consistency = [vel - comps[0].derivative()(t), acc - comps[1].derivative()(t), rate - comps[3].derivative()(t)]
    return row2, row4, ode, consistency


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("mode", ["none", "consistent"])
def test_beta_s_satisfies_3_49_and_the_setpoint_obeys_the_linear_model(filters, axis, mode):
    x, y = rose_curve(2, 1, 0.15, 6.0)
    pos = (x, y)[axis]
    comps = axis_setpoint(pos, filters[axis], mode, 1.0, (0.075, 0.0, 0.0, 0.0))
    t = np.linspace(0, 24, 997)
    row2, row4, ode, cons = _linear_residuals(comps, filters[axis], t)
    scale = np.abs(comps[4].derivative()(t)).max()
    assert scale > 1e-2  # the angle setpoint is non-trivial
    for r in (row2, row4, ode, *cons):
        assert np.abs(r).max() < 1e-10 * max(1.0, scale)


def test_componentwise_smoothing_starts_at_initial_state_and_is_inconsistent_early(filters):
    x, _ = rose_curve(2, 1, 0.15, 6.0)
    init = (0.075, 0.01, 0.02, -0.03)
    comps = axis_setpoint(x, filters[0], "componentwise", 1.0, init)
    vals0 = [c(0.0) for c in comps]
    np.testing.assert_allclose(vals0, [0.075, 0.01, 0.0, 0.02, -0.03, 0.0], atol=1e-14)
    row2, row4, ode, cons = _linear_residuals(comps, filters[0], np.array([0.5, 20.0]))
    assert abs(ode[0]) > 1e-3  # not consistent during the transient
    assert abs(ode[1]) < 1e-6  # ... but converges to the consistent setpoint
    consistent = axis_setpoint(x, filters[0], "consistent", 1.0, init)
    assert consistent[0](0.0) == pytest.approx(0.075)
    assert abs(consistent[3](0.5) - comps[3](0.5)) > 1e-4


def test_step_setpoint_has_zero_angle_and_holding_torque(filters):
    sx, sy = step_setpoint(-0.15, 0.0)
    sp = build_setpoint((sx, sy), filters, "componentwise", 1.0, np.array([0.075, 0, 0, 0, 0.075, 0, 0, 0]))
    tab = sp.table(np.array([50.0]))[0]
    assert tab[0, 0] == pytest.approx(-0.15)
    assert abs(tab[0, 3]) < 1e-12
    f = filters[0]
    assert tab[0, 5] == pytest.approx(-f.a21 * -0.15 / f.b2, rel=1e-9)


def test_table_matches_direct_evaluation(filters):
    x, y = rose_curve(3, 1, 0.15, 5.0)
    sp = build_setpoint((x, y), filters, "componentwise", 2.0, np.array([0.075, 0, 0, 0, 0.075, 0, 0, 0]))
    t = np.linspace(0, 20, 333)
    tab = sp.table(t)
    for i in range(2):
        for j in range(6):
            np.testing.assert_allclose(tab[:, i, j], sp.axes[i][j](t), atol=1e-13)


def test_expsum_algebra():
    e = ExpSum.constant(2.0).times_exp(-1.0)
    assert e(1.0) == pytest.approx(2 * math.exp(-1))
    assert e.derivative()(1.0) == pytest.approx(-2 * math.exp(-1))


def test_runs_that_differ_only_in_the_controller_share_one_built_setpoint():
    """The scenario builds a rose, step or regulation setpoint once per process for the same
    curve, filters, smoothing, tau and initial state; anything else that differs gets its own,
    and the shared one is the one a fresh build gives."""
    from ballplate_cli.loop.scenario import make_scenario

    ff = make_scenario(kind="feedforward", period=5.0)
    itg = make_scenario(kind="integral", period=5.0)  # the same default tau (1 s)
    assert itg.setpoint is ff.setpoint
    assert make_scenario(kind="sliding_mode", period=5.0).setpoint is not ff.setpoint  # tau 2 s
    assert make_scenario(kind="feedforward", period=5.01).setpoint is not ff.setpoint
    assert make_scenario(kind="feedforward", period=5.0, x0=[0.01] + [0.0] * 7).setpoint is not ff.setpoint
    assert make_scenario(kind="feedforward", period=5.0, smoothing="consistent").setpoint is not ff.setpoint
    step = make_scenario(kind="feedforward", setpoint="step", step_x=0.1, step_y=0.05)
    assert make_scenario(kind="feedforward", setpoint="step", step_x=0.1, step_y=0.06).setpoint is not step.setpoint
    fresh = build_setpoint(rose_curve(2, 1, 0.15, 5.0), _filters_of(ff), "componentwise", 1.0, ff.x0)
    assert np.array_equal(fresh.packed, ff.setpoint.packed)
    assert np.array_equal(fresh.packed_desired, ff.setpoint.packed_desired)


def _filters_of(scn):
    from ballplate_cli.model.plant import axis_matrices

    A1, B1, A2, B2 = axis_matrices(scn.params, scn.axle_order)
    return AxisFilters.from_axis(A1, B1), AxisFilters.from_axis(A2, B2)
