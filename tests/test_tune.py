"""``ballplate tune``: reproducible Optuna search whose best config reproduces its objective."""

from __future__ import annotations

import math

import pandas as pd
import pytest
import yaml

from ballplate_cli.config import config_from_dict, load_raw_config
from ballplate_cli.study import tune as T

CONFIG = "configs/fig3_28_feedforward_quadrifolium_6s.yaml"
PERIODS = [3.75, 5.0]


def _specs(raw):
    resolved = config_from_dict(raw).resolved()
    return [T.parse_param("controller.gains.Q", resolved),
            T.parse_param("controller.gains.R=1:10000", resolved)]


def test_parse_param_bounds_and_scales():
    resolved = config_from_dict(load_raw_config(CONFIG)).resolved()
    q = T.parse_param("controller.gains.Q", resolved)
    assert q.vector and (q.lo, q.hi) == (0.01, 100.0) and len(q.names()) == 5
    r = T.parse_param("controller.gains.R", resolved)
    assert r.log and r.lo == pytest.approx(0.938262) and r.hi == pytest.approx(9382.62)
    tau = T.parse_param("controller.tau=2:3", resolved)  # widened to contain the default 1 s
    assert (tau.lo, tau.hi, tau.log) == (1.0, 3.0, False)
    for bad in ("controller.kind", "controller.nope", "controller.gains.R=5:1", "setpoint.r=a:b"):
        with pytest.raises(ValueError):
            T.parse_param(bad, resolved)


def test_pareto_mask():
    import numpy as np

    a = np.array([1.0, 2.0, 3.0, 2.5])
    b = np.array([3.0, 1.0, 0.5, 2.0])
    assert T.pareto_mask(a, b).tolist() == [True, True, True, False]


def test_tune_is_reproducible_and_best_config_reproduces_objective(tmp_path):
    raw = load_raw_config(CONFIG)
    specs = _specs(raw)
    tables = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        st = T.run_tuning(raw, specs, PERIODS, "mean_lsed", 3, out, seed=0)
        summary = T.write_outputs(st, raw, specs, out)
        tables.append(pd.read_csv(out / "trials.csv"))
        assert (out / "tradeoff.png").stat().st_size > 0
    pd.testing.assert_frame_equal(tables[0], tables[1])
    df = tables[0]
    assert len(df) == 3 and bool(df["thesis"].iloc[0])
    # the thesis trial is first, so the best is never worse than the thesis
    assert summary["best_value"] <= summary["thesis_value"]
    best = yaml.safe_load((tmp_path / "run1" / "best_config.yaml").read_text())
    again = T.evaluate(best, PERIODS)
    assert again["mean_lsed"] == pytest.approx(summary["best_value"], rel=1e-12)
    # the thesis trial's objective is what the untouched config gives
    assert T.evaluate(raw, PERIODS)["mean_lsed"] == pytest.approx(summary["thesis_value"], rel=1e-12)
    # resuming with more trials continues the same study
    st = T.run_tuning(raw, specs, PERIODS, "mean_lsed", 4, tmp_path / "run1", seed=0)
    assert len(T.trial_table(st)) == 4
    with pytest.raises(ValueError, match="other settings"):
        T.run_tuning(raw, specs, PERIODS, "max_lsed", 5, tmp_path / "run1", seed=0)


def test_evaluate_objectives_with_a_fake_runner():
    def run(cfg):
        p = cfg["setpoint"]["period"]
        return {"status": "stable" if p >= 4 else "diverged", "lsed_normalized": 1e-3 * p}

    ev = T.evaluate({"setpoint": {}}, [3.0, 4.0, 5.0], run)
    assert ev["fastest_stable_period"] == 4.0 and ev["n_unstable"] == 1
    assert ev["max_lsed"] == T.UNSTABLE_LSED
    assert ev["mean_lsed"] == pytest.approx((T.UNSTABLE_LSED + 4e-3 + 5e-3) / 3)
    assert not math.isnan(ev["mean_lsed"])


def _effort_runner(cfg):
    """A loop whose LSED grows slowly with R and whose effort falls fast with it."""
    L = math.log10(cfg["controller"]["gains"]["R"])
    return {"status": "stable", "lsed_normalized": 1e-3 * (1 + 0.05 * L), "torque_rms": 0.5 / (1 + L),
            "peak_torque": 1.0}


def _effort_study(tmp_path, name, **kw):
    raw = {"controller": {"gains": {"R": 10.0}}, "setpoint": {}}
    spec = T.ParamSpec("controller.gains.R", 1.0, 1000.0, True, 10.0)
    st = T.run_tuning(raw, [spec], [6.0], "mean_lsed", 12, tmp_path / name, seed=0, run=_effort_runner, **kw)
    return st, T.trial_table(st)


def test_effort_weight_zero_is_the_plain_objective(tmp_path):
    _, plain = _effort_study(tmp_path, "plain")
    _, zero = _effort_study(tmp_path, "zero", effort_weight=0.0)
    pd.testing.assert_frame_equal(plain, zero)
    assert (plain["objective"] == plain["mean_lsed"]).all()
    assert plain["mean_torque_rms"].notna().all()


def test_effort_weight_prefers_lower_effort(tmp_path):
    st0, _ = _effort_study(tmp_path, "w0")
    st1, df1 = _effort_study(tmp_path, "w1", effort_weight=0.01)
    r0 = st0.best_trial.params["controller.gains.R"]
    r1 = st1.best_trial.params["controller.gains.R"]
    assert r0 < 10.0 < r1  # without the weight a smaller R tracks better; with it, a larger R is cheaper
    best = df1.loc[df1["objective"].idxmin()]
    assert best["objective"] == pytest.approx(best["mean_lsed"] + 0.01 * best["mean_torque_rms"], rel=1e-12)
    assert _effort_runner({"controller": {"gains": {"R": r1}}})["torque_rms"] < \
        _effort_runner({"controller": {"gains": {"R": r0}}})["torque_rms"]
    # another weight is another study
    with pytest.raises(ValueError, match="other settings"):
        _effort_study(tmp_path, "w1", effort_weight=0.02)
    with pytest.raises(ValueError, match="effort-weight"):
        _effort_study(tmp_path, "bad", effort_weight=-1.0)


def test_evaluate_reports_the_runs_effort():
    raw = load_raw_config(CONFIG)
    ev = T.evaluate(raw, [6.0])
    from ballplate_cli.runner import run_config
    from ballplate_cli.sweep_engine.periods import with_period

    m = run_config(with_period(raw, 6.0))
    assert ev["mean_torque_rms"] == m["torque_rms"]
    assert T.objective_value(ev, "mean_lsed", 0.0) == ev["mean_lsed"]
    assert T.objective_value(ev, "mean_lsed", 0.5) == ev["mean_lsed"] + 0.5 * m["torque_rms"]
    # a failed run counts its peak torque
    fake = lambda cfg: {"status": "diverged", "lsed_normalized": math.nan, "torque_rms": 0.1, "peak_torque": 1.33}  # noqa: E731
    assert T.evaluate({"setpoint": {}}, [3.0], fake)["mean_torque_rms"] == 1.33
