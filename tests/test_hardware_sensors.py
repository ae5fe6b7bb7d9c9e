"""Sensors: ideal pass-through, noise, bias, camera rate, latency, encoders, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.hardware.mismatch import run_rng
from ballplate_cli.hardware.sensors import (
    design_sensor,
    design_sensor_state,
    measure,
    measurement_std,
    sensor_init,
)

FS = 200.0
TS = 1.0 / FS


def _run(cfg, states, seed=0, run_id="r"):
    """Measure a sequence of true states (n, 8) at k = 0, 1, ...; returns (n, 8)."""
    sp = design_sensor(cfg, FS, len(states) * TS, run_rng(seed, run_id, "sensors"))
    ss = design_sensor_state(sp)
    sensor_init(sp, ss)
    out = np.empty_like(states)
    y = np.empty(8)
    for k, x in enumerate(states):
        measure(k, k * TS, x, sp, ss, y)
        out[k] = y
    return out


def _ramp(n):
    k = np.arange(n)[:, None]
    return np.hstack([0.001 * k, np.full((n, 1), 0.2), 0.0005 * k, np.full((n, 1), 0.1)] * 2)


def test_ideal_sensor_reports_the_true_state():
    states = np.random.default_rng(1).normal(size=(20, 8))
    for cfg in (None, {}, {"position": None, "angle": None}):
        np.testing.assert_array_equal(_run(cfg, states), states)


def test_position_noise_and_bias_statistics():
    n = 20000
    states = np.zeros((n, 8))
    y = _run({"position": {"noise": [0.001, 0.002], "bias": [0.003, -0.001]}}, states)
    assert abs(y[:, 0].mean() - 0.003) < 4 * 0.001 / math.sqrt(n)
    assert abs(y[:, 4].mean() + 0.001) < 4 * 0.002 / math.sqrt(n)
    assert y[:, 0].std() == pytest.approx(0.001, rel=0.03)
    assert y[:, 4].std() == pytest.approx(0.002, rel=0.03)
    assert abs(np.corrcoef(y[:, 0], y[:, 4])[0, 1]) < 0.03
    assert np.isnan(y[:, [1, 3, 5, 7]]).all()  # no velocity channel unless configured


def test_same_seed_same_noise_other_seed_or_run_different():
    states = np.zeros((500, 8))
    cfg = {"position": {"noise": 0.001}, "angle": {"noise": 1e-3}}
    a = _run(cfg, states, seed=3, run_id="run-1")
    np.testing.assert_array_equal(a, _run(cfg, states, seed=3, run_id="run-1"))
    for other in (_run(cfg, states, seed=4, run_id="run-1"), _run(cfg, states, seed=3, run_id="run-2")):
        assert not np.allclose(a[:, [0, 2, 4, 6]], other[:, [0, 2, 4, 6]])


def test_latency_delays_the_position_by_whole_samples():
    n = 50
    states = _ramp(n)
    y = _run({"position": {"latency": 0.015}}, states)  # 3 samples at 200 Hz
    np.testing.assert_allclose(y[3:, 0], states[:-3, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(y[3:, 4], states[:-3, 4], rtol=0, atol=1e-15)
    np.testing.assert_allclose(y[:3, 0], states[0, 0])  # before the first frame: initial position
    np.testing.assert_array_equal(y[:, 2], states[:, 2])  # encoders have no latency


def test_slow_camera_holds_its_last_frame():
    n = 41
    states = _ramp(n)
    y = _run({"position": {"rate": 50.0}}, states)  # a frame every 4th controller sample
    frame = (np.arange(n) // 4) * 4
    np.testing.assert_allclose(y[:, 0], states[frame, 0], rtol=0, atol=1e-15)
    y = _run({"position": {"rate": 60.0}}, states)  # frames at j / 60 s: not on the sample grid
    frame = np.ceil(np.floor(np.arange(n) * 60 / FS + 1e-9) * FS / 60 - 1e-9).astype(int)
    np.testing.assert_allclose(y[:, 0], states[frame, 0], rtol=0, atol=1e-15)


def test_encoder_quantization_rounds_to_counts():
    counts = 4096
    q = 2 * math.pi / counts
    ang = np.linspace(-0.2, 0.2, 101)
    states = np.zeros((101, 8))
    states[:, 2] = ang
    states[:, 6] = -ang
    y = _run({"angle": {"counts_per_rev": counts}}, states)
    np.testing.assert_allclose(y[:, 2] / q, np.round(y[:, 2] / q), atol=1e-9)
    assert np.abs(y[:, 2] - ang).max() <= q / 2 + 1e-15
    assert np.abs(y[:, 6] + ang).max() <= q / 2 + 1e-15
    assert y[50, 2] == 0.0  # a level plate reads zero


def test_velocity_channel_when_configured_and_measurement_std():
    states = np.tile(np.arange(8.0), (3000, 1))
    cfg = {"position": {"noise": 0.001}, "angle": {"counts_per_rev": 1000, "noise": 0.002},
           "velocity": {"noise": 0.01, "rate_noise": 0.05}}
    y = _run(cfg, states)
    assert y[:, 1].std() == pytest.approx(0.01, rel=0.05)
    assert y[:, 7].std() == pytest.approx(0.05, rel=0.05)
    sp = design_sensor(cfg, FS, 1.0, np.random.default_rng(0))
    std = measurement_std(sp)
    q = 2 * math.pi / 1000
    np.testing.assert_allclose(std, [0.001, 0.01, math.sqrt(0.002**2 + q * q / 12), 0.05] * 2)
    sp = design_sensor({"position": {"noise": 0.001}}, FS, 1.0, np.random.default_rng(0))
    assert np.isinf(measurement_std(sp)[[1, 3, 5, 7]]).all()


@pytest.mark.parametrize("cfg, match", [
    ({"position": {"noise": -1.0}}, "noise"),
    ({"position": {"rate": 0}}, "rate"),
    ({"position": {"latency": -0.1}}, "latency"),
    ({"angle": {"counts_per_rev": 10.5}}, "counts_per_rev"),
    ({"position": {"bias": [1, 2, 3]}}, "bias"),
    ({"position": {"nois": 0.1}}, "unknown"),
])
def test_bad_sensor_config_is_refused(cfg, match):
    with pytest.raises(ValueError, match=match):
        design_sensor(cfg, FS, 1.0, np.random.default_rng(0))


def test_real_sensor_needs_a_sample_rate():
    with pytest.raises(ValueError, match="sample_rate"):
        design_sensor({"position": {"noise": 0.001}}, None, 1.0, np.random.default_rng(0))
