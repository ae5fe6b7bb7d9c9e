"""Tests of ballplate_cli.analysis.metrics against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.analysis.metrics import (
    hermite_resample,
    lsed,
    lsed_normalized,
    max_error,
    peak_torque,
    saturated_fraction,
    steady_state_times,
)

# --------------------------------------------------------------------------- tracking metrics


def test_lsed_three_four_five_constant_offset():
    n = 7
    a = np.zeros((n, 2))
    b = np.tile([3.0, 4.0], (n, 1))  # every sample 5 m away
    assert lsed(a, b) == pytest.approx(5.0 * math.sqrt(n), rel=1e-15)
    assert lsed_normalized(a, b) == pytest.approx(5.0, rel=1e-15)
    assert max_error(a, b) == pytest.approx(5.0, rel=1e-15)


def test_lsed_mixed_errors_by_hand():
    a = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    b = np.array([[3.0, 4.0], [1.0, 1.0], [2.0, -0.5]])  # errors 5, 0, 0.5
    assert lsed(a, b) == pytest.approx(math.sqrt(25 + 0 + 0.25))
    assert lsed_normalized(a, b) == pytest.approx((5 + 0 + 0.5) / 3)
    assert max_error(a, b) == pytest.approx(5.0)
    # symmetric in its arguments
    assert lsed(b, a) == lsed(a, b)


def test_lsed_normalized_is_time_average_of_error():
    # e(t) = (t, 0) on [0, 1]: (1/T) * integral |e| dt = 1/2; on a uniform inclusive grid
    # the mean of k/(n-1) is exactly 1/2.
    t = np.linspace(0.0, 1.0, 1001)
    ref = np.column_stack([np.cos(t), np.sin(t)])
    ball = ref + np.column_stack([t, np.zeros_like(t)])
    assert lsed_normalized(ball, ref) == pytest.approx(0.5, rel=1e-12)
    # integral of |e|^2 = 1/3 -> LSED^2 ~ n/3 (trapezoid-free check with the exact sum)
    assert lsed(ball, ref) ** 2 == pytest.approx(np.sum(t**2), rel=1e-12)
    # circle error of constant radius r: every sample is r away
    r = 0.02
    circle = ref + r * np.column_stack([np.cos(5 * t), np.sin(5 * t)])
    assert lsed_normalized(circle, ref) == pytest.approx(r, rel=1e-12)
    assert max_error(circle, ref) == pytest.approx(r, rel=1e-12)


def test_lsed_one_dimensional_and_identical():
    a = np.array([1.0, 2.0, 3.0])
    assert lsed(a, a) == 0.0
    assert lsed_normalized(a, a + 2) == pytest.approx(2.0)
    assert lsed(np.zeros((0, 2)), np.zeros((0, 2))) == 0.0


def test_lsed_shape_errors():
    with pytest.raises(ValueError, match="same shape"):
        lsed(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(n, d\)"):
        lsed(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="empty"):
        lsed_normalized(np.zeros((0, 2)), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="empty"):
        max_error(np.zeros((0, 2)), np.zeros((0, 2)))


def test_nan_propagates():
    a = np.array([[0.0, 0.0], [np.nan, 0.0]])
    assert math.isnan(lsed_normalized(a, np.zeros((2, 2))))
    assert math.isnan(max_error(a, np.zeros((2, 2))))


# --------------------------------------------------------------------------- torque metrics


def test_peak_torque_both_axes_and_sign():
    torque = np.array([[0.1, -0.2], [-1.33, 0.5], [0.7, 1.0]])
    assert peak_torque(torque) == pytest.approx(1.33)
    assert peak_torque([[0.0, 0.0]]) == 0.0
    with pytest.raises(ValueError):
        peak_torque(np.zeros((0, 2)))


def test_saturated_fraction_either_axis():
    tmax = 1.33
    torque = np.array(
        [
            [0.0, 0.0],  # no
            [tmax, 0.0],  # x at limit
            [0.2, -tmax],  # y at negative limit
            [tmax, -tmax],  # both: counts once
            [tmax * (1 - 1e-6), 0.0],  # just below: no
            [tmax * (1 - 1e-12), 0.0],  # rounding of a clipped value: yes
            [0.5, 0.5],  # no
            [-2.0, 0.0],  # beyond the limit: yes
        ]
    )
    assert saturated_fraction(torque, tmax) == pytest.approx(5 / 8)
    assert saturated_fraction(torque, tmax, rtol=0.0) == pytest.approx(4 / 8)
    assert saturated_fraction(np.zeros((10, 2)), tmax) == 0.0
    assert saturated_fraction(np.full((10, 2), tmax), tmax) == 1.0


def test_saturated_fraction_validation():
    with pytest.raises(ValueError, match="torque_max"):
        saturated_fraction(np.zeros((3, 2)), 0.0)
    with pytest.raises(ValueError, match="rtol"):
        saturated_fraction(np.zeros((3, 2)), 1.0, rtol=1.5)


# --------------------------------------------------------------------------- time grid


def test_steady_state_times_period_6_inclusive():
    t = steady_state_times(6.0)  # window 12 s .. 24 s at 30 Hz
    assert t.size == 12 * 30 + 1 == 361
    assert t[0] == 12.0
    assert t[-1] == 24.0
    # exact k / 30 values: no accumulated drift
    np.testing.assert_array_equal(t, np.arange(360, 721) / 30.0)
    assert np.all(np.diff(t) > 0)


@pytest.mark.parametrize("period", [3.0, 3.25, 4.1, 7.75, 10.0])
def test_steady_state_times_on_grid_periods(period):
    t = steady_state_times(period, n_periods=4, discard_periods=2, sample_rate=30.0)
    k = round(2 * period * 30)
    assert t.size == k + 1
    assert t[0] == pytest.approx(2 * period, abs=1e-12)
    assert t[-1] == pytest.approx(4 * period, abs=1e-12)


def test_steady_state_times_off_grid_ends_and_options():
    # 1/3 s period at 10 Hz: window [2/3, 4/3] s -> grid points 0.7 .. 1.3 (7 samples)
    t = steady_state_times(1 / 3, n_periods=4, discard_periods=2, sample_rate=10.0)
    np.testing.assert_allclose(t, np.arange(7, 14) / 10.0)
    assert t[0] >= 2 / 3 and t[-1] <= 4 / 3
    # no discard: starts at t = 0
    t0 = steady_state_times(2.0, n_periods=1, discard_periods=0, sample_rate=4.0)
    np.testing.assert_array_equal(t0, [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(period=0.0),
        dict(period=-1.0),
        dict(period=math.nan),
        dict(period=6.0, sample_rate=0.0),
        dict(period=6.0, n_periods=2, discard_periods=2),
        dict(period=6.0, discard_periods=-1),
    ],
)
def test_steady_state_times_validation(kwargs):
    with pytest.raises(ValueError):
        steady_state_times(**kwargs)


# --------------------------------------------------------------------------- Hermite


def _cubic(t):
    return 0.3 - 1.2 * t + 0.7 * t**2 - 0.05 * t**3


def _cubic_dot(t):
    return -1.2 + 1.4 * t - 0.15 * t**2


def test_hermite_exact_on_cubics_nonuniform_grid():
    rng = np.random.default_rng(0)
    t = np.sort(np.concatenate([[0.0, 10.0], rng.uniform(0, 10, 15)]))
    y = np.column_stack([_cubic(t), 2.0 - 3.0 * t**3, np.full_like(t, 4.0)])
    ydot = np.column_stack([_cubic_dot(t), -9.0 * t**2, np.zeros_like(t)])
    t_new = np.concatenate([rng.uniform(0, 10, 200), t, [0.0, 10.0]])
    out = hermite_resample(t, y, ydot, t_new)
    assert out.shape == (t_new.size, 3)
    expected = np.column_stack([_cubic(t_new), 2.0 - 3.0 * t_new**3, np.full_like(t_new, 4.0)])
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-10)


def test_hermite_equals_scipy_cubic_hermite_spline_bit_for_bit():
    """The numpy evaluation does scipy's arithmetic: values and derivatives equal
    CubicHermiteSpline's exactly, at random instants, at the knots and at both ends."""
    from scipy.interpolate import CubicHermiteSpline

    from ballplate_cli.loop.trajectory import _spline

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(1e-3, 0.2, 400))
    y, ydot = rng.normal(size=(t.size, 4)), rng.normal(size=(t.size, 4)) * 30
    tq = np.concatenate([rng.uniform(t[0], t[-1], 3000), t, [t[0], t[-1]]])
    value, deriv = _spline(t, y, ydot, tq, derivative=True)
    ref = CubicHermiteSpline(t, y, ydot, axis=0, extrapolate=False)
    np.testing.assert_array_equal(value, ref(tq))
    np.testing.assert_array_equal(deriv, ref(tq, 1))
    np.testing.assert_array_equal(_spline(t, y, ydot, tq, derivative=False)[0], ref(tq))


def test_hermite_reproduces_knots_and_1d_shape():
    t = np.array([0.0, 0.5, 2.0])
    y = np.array([1.0, -1.0, 3.0])
    ydot = np.array([10.0, 0.0, -5.0])
    np.testing.assert_array_equal(hermite_resample(t, y, ydot, t), y)
    out = hermite_resample(t, y, ydot, [[0.25, 1.0]])
    assert out.shape == (1, 2)
    assert hermite_resample(t, y, ydot, 0.5).shape == ()


def test_hermite_uses_derivatives():
    # same samples, different slopes -> different midpoint value (h=1: y(0.5) = ... + (m0 - m1)/8)
    t = np.array([0.0, 1.0])
    y = np.array([0.0, 0.0])
    mid_up = hermite_resample(t, y, np.array([1.0, 1.0]), [0.5])
    mid_flat = hermite_resample(t, y, np.array([0.0, 0.0]), [0.5])
    assert mid_flat[0] == 0.0
    assert mid_up[0] == pytest.approx(0.0)  # m0 = m1: symmetric terms cancel
    assert hermite_resample(t, y, np.array([1.0, -1.0]), [0.5])[0] == pytest.approx(0.25)


def test_hermite_resample_onto_steady_state_grid():
    # typical use: variable-step solver samples -> common 30 Hz grid
    # jittered ~0.1 s steps, as from a variable-step solver; Hermite error <= h^4 w^4 / 384 ~ 2e-6 for h <= 0.16 s
    t = np.linspace(0.0, 24.0, 241)
    t[1:-1] += np.random.default_rng(1).uniform(-0.03, 0.03, t.size - 2)
    w = 2 * np.pi / 6.0
    y = np.column_stack([np.sin(w * t), np.cos(w * t)])
    ydot = np.column_stack([w * np.cos(w * t), -w * np.sin(w * t)])
    grid = steady_state_times(6.0)
    out = hermite_resample(t, y, ydot, grid)
    np.testing.assert_allclose(
        out, np.column_stack([np.sin(w * grid), np.cos(w * grid)]), atol=5e-6
    )


def test_hermite_range_and_input_errors():
    t = np.array([0.0, 1.0, 2.0])
    y = np.zeros((3, 2))
    with pytest.raises(ValueError, match="outside"):
        hermite_resample(t, y, y, [2.1])
    with pytest.raises(ValueError, match="outside"):
        hermite_resample(t, y, y, [-0.5, 1.0])
    # solver rounding of the end time is tolerated (clamped)
    assert hermite_resample(t, y, y, [2.0 + 1e-12]).shape == (1, 2)
    with pytest.raises(ValueError, match="finite"):
        hermite_resample(t, y, y, [np.nan])
    with pytest.raises(ValueError, match="strictly increasing"):
        hermite_resample(np.array([0.0, 1.0, 1.0]), y, y, [0.5])
    with pytest.raises(ValueError, match="ydot"):
        hermite_resample(t, y, np.zeros((3, 3)), [0.5])
    with pytest.raises(ValueError, match="y must"):
        hermite_resample(t, np.zeros((4, 2)), np.zeros((4, 2)), [0.5])


def _hermite_by_formula(t, y, ydot, tq):
    """The cubic Hermite basis written out (h00, h10, h01, h11), an independent implementation."""
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    h = t[i + 1] - t[i]
    s = (tq - t[i]) / h
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return (h00[:, None] * y[i] + (h10 * h)[:, None] * ydot[i] + h01[:, None] * y[i + 1]
            + (h11 * h)[:, None] * ydot[i + 1])


def test_hermite_matches_basis_formula_on_solver_like_samples():
    """scipy's CubicHermiteSpline gives the hand-written basis's values within 1e-9 m."""
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(4e-4, 1e-2, 3000))
    y = np.column_stack([0.15 * np.cos(3 * t), 0.15 * np.sin(t)])
    ydot = np.column_stack([-0.45 * np.sin(3 * t), 0.15 * np.cos(t)])
    tq = np.concatenate([np.linspace(t[0], t[-1], 997), t[::37], [t[-1]]])
    np.testing.assert_allclose(hermite_resample(t, y, ydot, tq), _hermite_by_formula(t, y, ydot, tq),
                               rtol=0, atol=1e-9)


def test_tracking_gives_what_the_measures_give_one_by_one():
    """``tracking`` computes the pointwise errors once; its three values are those of
    ``lsed_normalized``, ``lsed`` and ``max_error`` to the last bit (NaN samples included)."""
    from ballplate_cli.analysis import metrics as M

    rng = np.random.default_rng(5)
    a = rng.normal(0.0, 0.1, (361, 2))
    b = a + rng.normal(0.0, 1e-3, (361, 2))
    c = b.copy()
    c[17, 1] = np.nan
    for ref in (b, c, b[:, 0]):
        resp = a if ref.ndim == 2 else a[:, 0]
        got = M.tracking(resp, ref)
        want = {"lsed_normalized": M.lsed_normalized(resp, ref), "lsed": M.lsed(resp, ref),
                "max_error": M.max_error(resp, ref)}
        assert got.keys() == want.keys()
        for k in want:
            assert got[k] == want[k] or (np.isnan(got[k]) and np.isnan(want[k])), k
    with pytest.raises(ValueError, match="empty"):
        M.tracking(np.zeros((0, 2)), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="same shape"):
        M.tracking(a, b[:10])


@pytest.mark.parametrize("hold", [False, True])
def test_effort_gives_what_the_measures_give_one_by_one(hold):
    """``effort`` checks the instants once and shares their intervals; every value is the one
    the separate measures give, to the last bit, for a scalar limit, a per-sample limit and a
    history of one instant."""
    from ballplate_cli.analysis import metrics as M

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(1e-4, 2e-2, 400))
    tq = np.clip(rng.normal(0.0, 1.0, (400, 2)), -1.33, 1.33)
    cmd = rng.normal(0.0, 2.0, (400, 2))
    limits = (1.33, np.where(rng.uniform(size=(400, 2)) < 0.1, np.inf, 1.2))
    for lim in limits:
        for n in (400, 1):
            got = M.effort(tq[:n], cmd[:n], t[:n], lim if np.ndim(lim) == 0 else lim[:n], hold=hold)
            want = {"peak_torque": M.peak_torque(tq[:n]),
                    "saturated_fraction": M.saturated_fraction(tq[:n], lim if np.ndim(lim) == 0 else lim[:n],
                                                               t=t[:n], hold=hold),
                    "torque_rms": M.torque_rms(tq[:n], t[:n], hold=hold),
                    "torque_tv_per_s": M.torque_tv_per_s(tq[:n], t[:n]),
                    "torque_cmd_rms": M.torque_rms(cmd[:n], t[:n], hold=hold)}
            assert got.keys() == want.keys()
            for k in want:
                assert got[k] == want[k] or (np.isnan(got[k]) and np.isnan(want[k])), (k, lim, n)
    with pytest.raises(ValueError, match="torque_cmd"):
        M.effort(tq, cmd[:10], t, 1.33)
