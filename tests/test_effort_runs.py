"""Effort measures of simulated runs: independent of the integrator's step count, larger for a
noisy camera than for the ideal loop, saturation time-weighted and against the limit the
actuator applied, and present in every run record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.analysis import metrics as M
from ballplate_cli.config import config_from_dict, load_raw_config
from ballplate_cli.runner import EFFORT_KEYS, METRIC_KEYS, run_config, run_simulation_config

ROSE = {"kind": "rose", "r": 0.15, "n": 2, "d": 1, "period": 6.0}


def _run(raw):
    _, traj, m = run_simulation_config(config_from_dict(raw))
    return traj, m


def _cfg(kind="feedforward", **extra):
    raw = {"plant": {"model": "coupled"}, "controller": {"kind": kind}, "setpoint": dict(ROSE)}
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(raw.get(key), dict):
            raw[key] = {**raw[key], **value}
        else:
            raw[key] = value
    return raw


def test_effort_columns_are_standard_metrics():
    assert set(EFFORT_KEYS) <= set(METRIC_KEYS)
    m = run_config(_cfg())
    for key in EFFORT_KEYS:
        assert isinstance(m[key], float) and math.isfinite(m[key]), key


@pytest.mark.parametrize("kind", ["feedforward", "sliding_mode"])
def test_halving_max_step_leaves_the_effort_of_a_smooth_run_alone(kind):
    # the integrator's step limit binds at 4 ms (its own steps are ~8 ms): halving it doubles
    # the samples, and moves the measures by what the solution itself moves (~2e-4 at most)
    (ta, a), (tb, b) = (_run(_cfg(kind, integrator={"max_step": h})) for h in (0.004, 0.002))
    assert tb.t.size > 1.9 * ta.t.size
    for key in ("torque_rms", "torque_tv_per_s", "torque_cmd_rms"):
        assert b[key] == pytest.approx(a[key], rel=1e-3), key


def test_a_sampled_run_counts_its_hold_jumps_not_its_integrator_points():
    # 200 Hz controller: with max_step 1 ms the integrator records 5 points per hold interval
    # instead of 1; the held torque and its jumps are the same
    (ta, a), (tb, b) = (_run(_cfg(controller={"sample_rate": 200}, integrator={"max_step": h}))
                        for h in (0.05, 0.001))
    assert tb.t.size > 4 * ta.t.size
    for key in ("torque_rms", "torque_tv_per_s", "torque_cmd_rms"):
        assert b[key] == pytest.approx(a[key], rel=1e-6), key


def test_a_noisy_camera_with_a_kalman_filter_chatters():
    # the setting of studies/hardware_noise.yaml: 200 Hz, Kalman filter, 2 mm camera noise
    sampled = {"controller": {"sample_rate": 200}, "estimator": {"kind": "kalman"}}
    _, ideal = _run(_cfg(**sampled))
    _, noisy = _run(_cfg(**sampled, sensors={"position": {"noise": 0.002}}))
    assert ideal["status"] == noisy["status"] == "stable"
    assert noisy["torque_tv_per_s"] > 20 * ideal["torque_tv_per_s"]
    assert noisy["torque_rms"] > ideal["torque_rms"]


def test_saturated_fraction_is_a_fraction_of_time():
    # a run that saturates often: the adaptive integrator crowds its samples where the
    # torque saturates, so a share of samples would understate the share of time
    traj, m = _run(_cfg("sliding_mode", setpoint={"period": 5.15}))
    at = np.any(np.abs(traj.torque) >= 1.33 * (1 - 1e-9), axis=1).astype(float)
    dt = np.diff(traj.t)
    by_hand = float(np.sum(0.5 * (at[:-1] + at[1:]) * dt) / (traj.t[-1] - traj.t[0]))
    assert m["saturated_fraction"] == pytest.approx(by_hand, rel=1e-12)
    dense = M.saturated_fraction(traj.resample(20000.0).torque, 1.33)  # uniform grid
    assert abs(m["saturated_fraction"] - dense) < 0.02
    assert abs(float(np.mean(at)) - dense) > 0.05  # what counting samples gave


def test_saturation_against_the_dc_motors_current_limit():
    # a drive limited to 0.9 A delivers at most eta N K_t 0.9 A = 0.338 N m at the axle, well
    # below the nominal torque_max of 1.33 N m, which the run therefore never reaches
    raw = load_raw_config("configs/rig_dc_motor_friction.yaml")
    raw["actuator"]["dc_motor"]["current_max"] = 0.9
    traj, m = _run(raw)
    assert m["status"] == "stable"
    limit = 0.85 * 17.68 * 0.025 * 0.9
    assert m["peak_torque"] == pytest.approx(limit, rel=1e-9)
    assert M.saturated_fraction(traj.torque, 1.33, t=traj.t) == 0.0
    at = np.any(np.abs(traj.torque) >= limit * (1 - 1e-9), axis=1).astype(float)
    dt = np.diff(traj.t)
    by_hand = float(np.sum(0.5 * (at[:-1] + at[1:]) * dt) / (traj.t[-1] - traj.t[0]))
    assert m["saturated_fraction"] == pytest.approx(by_hand, rel=1e-12) and by_hand > 0.1
    assert m["torque_cmd_rms"] > m["torque_rms"]
