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
