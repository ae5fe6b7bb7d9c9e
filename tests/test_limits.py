"""Exact-tracking limits: the linear consistent trajectory and the coupled inverse dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from ballplate_cli.control import limits as L
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import axis_matrices, rhs
from ballplate_cli.setpoints.setpoint import AxisFilters, build_setpoint, rose_curve


def test_quadrifolium_needs_full_torque_near_3p5_s():
    """Exact tracking of the r = 0.15 m quadrifolium, linear model, about 1.33 N m at T_r = 3.5 s."""
    lin = L.linear_exact(2, 1, 0.15, 3.5)
    assert lin.peak_torque == pytest.approx(1.33, rel=0.02)
    res = L.limits_table(2, 1, 0.15, [3.0, 3.25, 3.5, 3.75, 4.0], n_points=128)
    assert 3.4 < res["limit_period_linear"] < 3.6
    # the nonlinear model needs a little more torque at these speeds, so its limit is slower
    assert res["limit_period_nonlinear"] > res["limit_period_linear"]
    peak = L.linear_exact(2, 1, 0.15, res["limit_period_linear"]).peak_torque
    assert peak == pytest.approx(PlantParameters().torque_max, rel=5e-3)


def test_linear_exact_is_setpoint_feedforward_and_obeys_linear_model():
    T, N = 4.0, 128
    lin = L.linear_exact(3, 1, 0.12, T, n_points=N)
    A1, B1, A2, B2 = axis_matrices()
    sp = build_setpoint(rose_curve(3, 1, 0.12, T),
                        (AxisFilters.from_axis(A1, B1), AxisFilters.from_axis(A2, B2)),
                        "none", 1.0, np.zeros(8))
    tab = sp.table(lin.t)  # (N, 2, 6): pos, vel, acc, ang, ang_rate, torque_ff
    for i in range(2):
        np.testing.assert_allclose(lin.state[:, 4 * i + 2], tab[:, i, 3], atol=1e-12)
        np.testing.assert_allclose(lin.torque[:, i], tab[:, i, 5], atol=1e-12)
    # ds/dt (spectral derivative of the periodic samples) = A s + B u of the linear model
    D1, _ = L._spectral_derivatives(N, T)
    for k in range(0, N, 7):
        f = rhs("linear", lin.state[k], lin.torque[k])
        np.testing.assert_allclose((D1 @ lin.state)[k], f, atol=1e-8)


@pytest.mark.parametrize("n,d,T", [(2, 1, 4.0), (1, 3, 5.0)])
def test_coupled_exact_obeys_the_coupled_plant(n, d, T):
    """The numba plant (an independent 4x4 solve of M q_dd = F) reproduces the accelerations."""
    N = 128
    ex = L.coupled_exact(n, d, 0.15, T, n_points=N)
    x, y = rose_curve(n, d, 0.15, T)
    np.testing.assert_allclose(ex.state[:, 0], x(ex.t), atol=1e-14)
    np.testing.assert_allclose(ex.state[:, 4], y(ex.t), atol=1e-14)
    D1, _ = L._spectral_derivatives(N, T)
    rates = D1 @ ex.state
    for k in range(0, N, 5):
        f = rhs("coupled", ex.state[k], ex.torque[k])
        np.testing.assert_allclose(f, rates[k], atol=1e-7, rtol=1e-7)
    lin = L.linear_exact(n, d, 0.15, T, n_points=N)
    assert 0.9 < ex.peak_torque / lin.peak_torque < 1.1  # close to, but not, the linear one
    assert ex.peak_torque != pytest.approx(lin.peak_torque, rel=1e-4)


def test_coupled_tends_to_linear_for_small_curves():
    ex = L.coupled_exact(2, 1, 0.005, 4.0, n_points=64)
    lin = L.linear_exact(2, 1, 0.005, 4.0, n_points=64)
    np.testing.assert_allclose(ex.torque, lin.torque, atol=2e-3 * lin.peak_torque)


def test_limit_period_bisection():
    periods = np.array([1.0, 2.0, 3.0, 4.0])
    fun = lambda T: 10.0 / T**2  # noqa: E731
    lim = L.limit_period(fun, periods, [fun(T) for T in periods], 1.33)
    assert lim == pytest.approx(np.sqrt(10 / 1.33), abs=1e-3)
    assert L.limit_period(fun, periods, [fun(T) for T in periods], 100.0) == 1.0
    assert np.isnan(L.limit_period(fun, periods, [fun(T) for T in periods], 0.1))


def test_limit_reason_says_why_no_crossing_was_found():
    periods = np.array([2.0, 3.0, 4.0])
    assert L.limit_reason(periods, [3.0, 1.5, 1.0], 1.33) is None  # a crossing: no reason
    why = L.limit_reason(periods, [9.0, 4.0, 2.5], 1.33, "linear")
    assert "above torque_max = 1.33 N m at every period of T_r = 2 to 4 s" in why
    assert "least needed: 2.5 N m, at T_r = 4 s" in why and "lies above 4 s" in why
    why = L.limit_reason(periods, [1.2, 1.0, 0.5], 1.33)
    assert "below torque_max" in why and "most needed: 1.2 N m, at T_r = 2 s" in why
    assert "at or below 2 s" in why
    why = L.limit_reason(periods, [np.nan, 4.0, 2.5], 1.33, "coupled")
    assert "least needed: 2.5 N m" in why and "no periodic solution at 1 of the periods" in why
    assert "no periodic exact-tracking solution" in L.limit_reason(periods, [np.nan] * 3, 1.33)
