"""Discrete-time (sample-and-hold) controllers: thesis Section 5.5 "future work"."""

import numpy as np
import pytest

from ballplate_cli.config import ConfigError, config_from_dict
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.runner import run_scenario


@pytest.mark.parametrize("kind", ["feedforward", "integral", "sliding_mode"])
def test_fast_sampling_converges_to_the_continuous_controller(kind):
    _, cont = run_scenario(make_scenario(kind=kind, period=6.0))
    _, fast = run_scenario(make_scenario(kind=kind, period=6.0, sample_rate=1000.0))
    assert fast["status"] == cont["status"] == "stable"
    assert abs(fast["lsed_normalized"] / cont["lsed_normalized"] - 1) < 5e-3
    _, slow = run_scenario(make_scenario(kind=kind, period=6.0, sample_rate=200.0))
    # slower sampling costs accuracy, monotonically here
    assert slow["lsed_normalized"] > fast["lsed_normalized"]


@pytest.mark.parametrize("method", ["dopri5", "rk4"])
def test_torque_is_held_between_samples(method):
    fs = 50.0
    tr = simulate(make_scenario(kind="feedforward", period=6.0, sample_rate=fs, duration=2.0,
                                method=method, dt=1e-3))
    k = np.floor(tr.t * fs + 1e-9).astype(int)  # sample index of each recorded instant
    for idx in np.unique(k)[:50]:
        u = tr.torque[k == idx]
        assert np.ptp(u, axis=0).max() == 0.0
    changes = np.count_nonzero(np.diff(tr.torque[:, 0]) != 0)
    assert 0.5 * 2.0 * fs <= changes <= 2.0 * fs  # it changes at the samples, and only there


def test_too_slow_a_loop_loses_the_ball():
    """The feed-forward gains have a -86.8 1/s pole: 25 Hz sampling cannot hold it, 100 Hz can."""
    _, ok = run_scenario(make_scenario(kind="feedforward", period=6.0, sample_rate=100.0))
    _, bad = run_scenario(make_scenario(kind="feedforward", period=6.0, sample_rate=25.0))
    assert ok["status"] == "stable"
    assert bad["status"] != "stable"


def test_both_integrators_agree_for_a_sampled_controller():
    _, a = run_scenario(make_scenario(kind="integral", period=6.0, sample_rate=100.0))
    _, b = run_scenario(make_scenario(kind="integral", period=6.0, sample_rate=100.0, method="rk4", dt=1e-3))
    assert abs(a["lsed_normalized"] / b["lsed_normalized"] - 1) < 5e-3


def test_config_field():
    cfg = config_from_dict({"controller": {"sample_rate": 200}})
    assert cfg.resolved()["controller"]["sample_rate"] == 200.0
    assert config_from_dict({}).resolved()["controller"]["sample_rate"] is None
    with pytest.raises(ConfigError, match="controller.sample_rate"):
        config_from_dict({"controller": {"sample_rate": 0}})
