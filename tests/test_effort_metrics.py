"""Effort measures (torque RMS, total variation per second, time-weighted saturation) against
hand computations on synthetic torque histories (ballplate_cli.analysis.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.analysis.metrics import saturated_fraction, torque_rms, torque_tv_per_s


def _nonuniform_grid(t_end: float, n: int, seed: int = 0) -> np.ndarray:
    """n increasing instants from 0 to t_end, steps varying by a factor of ~10."""
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.1, 1.0, n - 1)
    return np.concatenate([[0.0], np.cumsum(steps)]) * (t_end / steps.sum())


@pytest.mark.parametrize("hold", [False, True])
def test_constant_torque(hold):
    t = _nonuniform_grid(3.0, 50)
    torque = np.tile([0.7, -0.7], (t.size, 1))
    assert torque_rms(torque, t, hold=hold) == pytest.approx(0.7, rel=1e-14)
    assert torque_tv_per_s(torque, t) == 0.0
    # one axis idle: the pooled RMS is the active axis' over sqrt(2)
    torque[:, 1] = 0.0
    assert torque_rms(torque, t, hold=hold) == pytest.approx(0.7 / math.sqrt(2), rel=1e-14)


@pytest.mark.parametrize("uniform", [True, False])
def test_sine_rms_and_total_variation(uniform):
    A, f, periods = 0.9, 2.0, 3  # 3 whole periods of a 2 Hz sine
    t_end = periods / f
    t = np.linspace(0.0, t_end, 6001) if uniform else _nonuniform_grid(t_end, 6001, seed=1)
    s = A * np.sin(2 * math.pi * f * t)
    torque = np.column_stack([s, -s])  # both axes, opposite sign
    assert torque_rms(torque, t) == pytest.approx(A / math.sqrt(2), rel=1e-5)
    # 4 A per period (0 -> A -> -A -> 0), f periods per second; the sampled peaks fall a hair
    # short of A, so the sampled TV is below 4 A f by O(h^2)
    tv = torque_tv_per_s(torque, t)
    assert tv == pytest.approx(4 * A * f, rel=1e-4) and tv <= 4 * A * f
    # one sine on one axis only: per-axis average
    assert torque_tv_per_s(np.column_stack([s, 0 * s]), t) == pytest.approx(2 * A * f, rel=1e-4)


def test_sine_rms_is_exact_for_the_linear_interpolant():
    # on a coarse non-uniform grid the linear rule integrates the interpolant exactly
    t = np.array([0.0, 0.1, 0.35, 0.4, 1.0])
    T = np.array([0.0, 1.0, -0.5, 0.25, 2.0])
    expected = sum((t[i + 1] - t[i]) * (T[i] ** 2 + T[i] * T[i + 1] + T[i + 1] ** 2) / 3
                   for i in range(4))
    assert torque_rms(T[:, None], t) == pytest.approx(math.sqrt(expected / 1.0), rel=1e-14)
    held = sum((t[i + 1] - t[i]) * T[i] ** 2 for i in range(4))
    assert torque_rms(T[:, None], t, hold=True) == pytest.approx(math.sqrt(held), rel=1e-14)
    assert torque_tv_per_s(T[:, None], t) == pytest.approx((1 + 1.5 + 0.75 + 1.75) / 1.0)


def test_square_wave_held_between_samples():
    # +-A switching every 0.25 s (2 Hz square wave, 4 switches per second) from a 100 Hz
    # controller, recorded at the controller samples plus 0..3 integrator points in between
    # (the held value repeated): the values do not depend on those extra points
    A = 1.33
    rng = np.random.default_rng(2)
    t_parts, v_parts = [], []
    for k in range(200):  # 2 s of samples at 100 Hz
        inner = np.sort(rng.uniform(0.0, 0.01, rng.integers(0, 4)))
        tk = k * 0.01 + np.concatenate([[0.0], inner])
        t_parts.append(tk)
        v_parts.append(np.full(tk.size, A if (k // 25) % 2 == 0 else -A))
    t = np.concatenate(t_parts + [[2.0]])
    v = np.concatenate(v_parts + [[A]])  # the sample at 2 s switches back to +A
    torque = np.column_stack([v, np.zeros_like(v)])
    assert torque_rms(torque, t, hold=True) == pytest.approx(A / math.sqrt(2), rel=1e-12)
    # 8 switches of 2 A in 2 s on one axis, none on the other: (8 * 2 A / 2 s) / 2 axes
    assert torque_tv_per_s(torque, t) == pytest.approx(8 * 2 * A / 2.0 / 2, rel=1e-12)
    assert saturated_fraction(torque, A, t=t, hold=True) == 1.0
    # the same square wave recorded at the samples alone gives the same values
    t0, v0 = np.arange(201) * 0.01, np.where((np.arange(201) // 25) % 2 == 0, A, -A)
    plain = np.column_stack([v0, np.zeros_like(v0)])
    assert torque_rms(plain, t0, hold=True) == pytest.approx(torque_rms(torque, t, hold=True), rel=1e-12)
    assert torque_tv_per_s(plain, t0) == pytest.approx(torque_tv_per_s(torque, t), rel=1e-12)


def test_saturated_fraction_is_time_weighted():
    tmax = 1.0
    # saturated for the first 0.2 s, sampled densely there (as an adaptive integrator does at
    # a saturation), then 0.8 s unsaturated, sampled sparsely
    t = np.concatenate([np.linspace(0.0, 0.2, 21), [0.6, 1.0]])
    v = np.concatenate([np.full(21, tmax), [0.5, 0.5]])
    torque = np.column_stack([v, 0 * v])
    assert saturated_fraction(torque, tmax) == pytest.approx(21 / 23)  # samples: misleading
    # held: the sample at 0.2 s holds the saturated value until 0.6 s
    assert saturated_fraction(torque, tmax, t=t, hold=True) == pytest.approx(0.6)
    # linear: the switch falls inside (0.2, 0.6) and counts half
    assert saturated_fraction(torque, tmax, t=t) == pytest.approx(0.2 + 0.5 * 0.4)


def test_saturated_fraction_against_a_per_sample_limit():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    torque = np.array([[0.3, 0.0], [0.3, 0.0], [0.3, 0.0], [0.0, 0.0], [0.0, 0.0]])
    limit = np.array([[0.3, np.inf], [0.5, np.inf], [0.3, np.inf], [np.inf, np.inf], [np.inf, np.inf]])
    # at the limit during [0, 1) and [2, 3) (held)
    assert saturated_fraction(torque, limit, t=t, hold=True) == pytest.approx(0.5)
    assert saturated_fraction(torque, 1.33, t=t, hold=True) == 0.0  # the nominal limit misses it
    with pytest.raises(ValueError, match="torque_max"):
        saturated_fraction(torque, -limit, t=t)


def test_validation_and_degenerate_histories():
    with pytest.raises(ValueError, match="empty"):
        torque_rms(np.zeros((0, 2)), np.zeros(0))
    with pytest.raises(ValueError, match="shape"):
        torque_tv_per_s(np.zeros((3, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="non-decreasing"):
        torque_rms(np.zeros((3, 2)), [0.0, 2.0, 1.0])
    # one instant: no duration
    assert torque_rms([[3.0, 4.0]], [0.0]) == pytest.approx(math.sqrt(12.5))
    assert math.isnan(torque_tv_per_s([[3.0, 4.0]], [0.0]))
    # a repeated instant (an event landing on a sample) weighs nothing but its jump counts
    t = np.array([0.0, 1.0, 1.0, 2.0])
    T = np.array([[0.0], [0.0], [1.0], [1.0]])
    assert torque_rms(T, t, hold=True) == pytest.approx(math.sqrt(0.5))
    assert torque_tv_per_s(T, t) == pytest.approx(0.5)
