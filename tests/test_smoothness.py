"""Smoothness measures (analysis.smoothness): analytic signals, then the thesis's claim on real runs
(runner.smoothness_of_controllers)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from ballplate_cli.analysis import smoothness as SM
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.runner import smoothness_of_controllers


def _traj(beta, beta_dot, gamma, gamma_dot, t):
    st = np.zeros((t.size, 8))
    st[:, 2], st[:, 3], st[:, 6], st[:, 7] = beta, beta_dot, gamma, gamma_dot
    return SimpleNamespace(t=t, state=st)


def _solver_grid(t_end, seed=0):
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(4e-4, 4e-3, int(t_end / 1e-3)))])
    return t[t < t_end].tolist() + [t_end]


def test_sinusoid_in_sync_has_analytic_jerk_and_no_offband_energy():
    T, A = 6.0, 0.02
    w = 2 * math.pi / T * np.array([1.0, 3.0])  # the quadrifolium's two frequencies
    t = np.array(_solver_grid(4 * T))
    beta = A * np.cos(w[1] * t)
    gamma = A * np.sin(w[0] * t)
    tr = _traj(beta, -A * w[1] * np.sin(w[1] * t), gamma, A * w[0] * np.cos(w[0] * t), t)
    m = SM.smoothness(tr, w, 2 * T, 4 * T)
    assert m["rms_jerk_beta"] == pytest.approx(A * w[1] ** 3 / math.sqrt(2), rel=1e-3)
    assert m["rms_jerk_gamma"] == pytest.approx(A * w[0] ** 3 / math.sqrt(2), rel=1e-3)
    assert m["offband_energy_beta"] < 1e-6 and m["offband_energy"] < 1e-6


def test_offband_share_of_an_added_fast_oscillation():
    """A 7 Hz ripple of amplitude B on top of a setpoint-rate motion of amplitude A has the
    energy share B^2 / (A^2 + B^2)."""
    fs, T = 1000.0, 6.0
    tu = np.arange(int(2 * T * fs)) / fs
    w0 = 2 * math.pi / T
    A, B = 0.02, 0.004
    x = A * np.cos(w0 * tu) + B * np.sin(2 * math.pi * 7.0 * tu)
    share = SM.offband_energy_share(x, fs, [w0, 3 * w0])
    assert share == pytest.approx(B**2 / (A**2 + B**2), rel=1e-6)
    assert SM.offband_energy_share(np.full(100, 3.0), fs, [w0]) == 0.0


def test_setpoint_frequencies_of_the_rose():
    scn = make_scenario(kind="feedforward", period=6.0)
    w = SM.setpoint_frequencies(scn.setpoint)
    np.testing.assert_allclose(w, [2 * math.pi / 6.0, 3 * 2 * math.pi / 6.0], rtol=1e-12)
    np.testing.assert_allclose(SM.setpoint_frequencies(np.array([0, -0.5, 2j, -2j - 0.1])), [2.0])


def test_window_errors():
    t = np.linspace(0, 1, 50)
    tr = _traj(t, np.ones_like(t), t, np.ones_like(t), t)
    with pytest.raises(ValueError, match="outside the run"):
        SM.smoothness(tr, [1.0], 0.5, 2.0)
    with pytest.raises(ValueError, match="start < end"):
        SM.smoothness(tr, [1.0], 0.5, 0.5)


@pytest.fixture(scope="module")
def quadrifolium_6s():
    return smoothness_of_controllers(period=6.0)


def test_sliding_mode_has_more_high_frequency_energy(quadrifolium_6s):
    v = quadrifolium_6s
    assert all(v[k] is not None for k in ("sliding_mode", "feedforward", "integral"))
    for other in ("feedforward", "integral"):
        assert v["sliding_mode"]["offband_energy"] > 10 * v[other]["offband_energy"]
        for ax in ("beta", "gamma"):
            assert v["sliding_mode"][f"rms_jerk_{ax}"] > 5 * v[other][f"rms_jerk_{ax}"]
        assert v[other]["offband_energy"] < 0.01


def test_claim_row(quadrifolium_6s):
    row = SM.smoothness_claim(quadrifolium_6s)
    assert set(row) == {"claim", "thesis", "ours", "verdict"}
    assert row["verdict"] == "agree" and "sliding_mode" in row["ours"]
    swapped = dict(quadrifolium_6s, sliding_mode=quadrifolium_6s["feedforward"])
    assert SM.smoothness_claim(swapped)["verdict"] == "partly"  # in sync, but no difference
    missing = dict(quadrifolium_6s, integral=None)
    assert SM.smoothness_claim(missing)["verdict"] == "n/a"


def test_claim_from_a_runs_table(quadrifolium_6s):
    import pandas as pd

    rows = [{"controller.kind": k, "status": "stable", "setpoint.n": 2, "setpoint.d": 1,
             "setpoint.period": 6.0, **v} for k, v in quadrifolium_6s.items()]
    rows.append({"controller.kind": "integral", "status": "diverged", "setpoint.n": 2,
                 "setpoint.d": 1, "setpoint.period": 3.0})
    df = pd.DataFrame(rows)
    row = SM.smoothness_claim_from_runs(df)
    assert row["verdict"] == "agree" and row["claim"].endswith("at T_r = 6 s")
    assert SM.smoothness_claim_from_runs(df, period=3.0)["verdict"] == "n/a"
    assert SM.smoothness_claim_from_runs(df.drop(columns=["offband_energy"]))["verdict"] == "n/a"


# --------------------------------------------------------------------------------------------
# per-run: computed when the config asks for it (metrics.measures), not otherwise
# --------------------------------------------------------------------------------------------


def _quadrifolium_config(kind: str, measures=None) -> dict:
    cfg = {"name": "smooth", "plant": {"model": "coupled"}, "controller": {"kind": kind, "tau": None},
           "setpoint": {"kind": "rose", "r": 0.15, "n": 2, "d": 1, "period": 6.0}}
    if measures is not None:
        cfg["metrics"] = {"measures": measures}
    return cfg


def _refuse(*_args, **_kwargs):
    raise AssertionError("a measure was computed that the config did not ask for")


def test_a_run_computes_no_smoothness_or_similarity_unless_its_config_asks(monkeypatch):
    from ballplate_cli.analysis import similarity
    from ballplate_cli.runner import run_config

    monkeypatch.setattr(SM, "smoothness", _refuse)
    monkeypatch.setattr(similarity, "measures", _refuse)
    m = run_config(_quadrifolium_config("feedforward"))
    assert m["status"] == "stable" and m["lsed_normalized"] > 0
    assert not set(SM.SMOOTHNESS_KEYS) & set(m)
    assert not {"dtw_normalized", "frechet", "lcss", "edr"} & set(m)


def test_smoothness_asked_for_is_the_measure_of_the_run(quadrifolium_6s):
    """The columns a run computes when asked are exactly what smoothness() gives for its
    trajectory (as every periodic run computed them before they became opt-in), and asking for
    them leaves every other column as it was."""
    from ballplate_cli.runner import run_config

    for kind in ("feedforward", "sliding_mode"):
        plain = run_config(_quadrifolium_config(kind))
        asked = run_config(_quadrifolium_config(kind, ["lsed", "smoothness"]))
        assert {k: asked[k] for k in SM.SMOOTHNESS_KEYS} == quadrifolium_6s[kind]
        assert {k: v for k, v in asked.items() if k not in SM.SMOOTHNESS_KEYS and k != "wall_time"} \
            == {k: v for k, v in plain.items() if k != "wall_time"}


def test_smoothness_columns_follow_the_request():
    from ballplate_cli.config import config_from_dict
    from ballplate_cli.config.effect import ineffective_settings
    from ballplate_cli.runner import metric_keys

    assert not set(SM.SMOOTHNESS_KEYS) & set(metric_keys(config_from_dict(_quadrifolium_config("integral"))))
    asked = config_from_dict(_quadrifolium_config("integral", ["lsed", "smoothness"]))
    assert set(SM.SMOOTHNESS_KEYS) <= set(metric_keys(asked))
    assert asked.resolved()["metrics"]["measures"] == ["lsed", "smoothness"]
    step = config_from_dict({"setpoint": {"kind": "step"}, "metrics": {"measures": ["smoothness"]}})
    assert not set(SM.SMOOTHNESS_KEYS) & set(metric_keys(step))
    assert ("metrics.measures", "smoothness is measured for periodic setpoints (rose, path) only, "
            "not for step") in ineffective_settings(step)
