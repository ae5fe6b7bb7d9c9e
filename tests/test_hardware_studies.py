"""Grid sweep axes of study files and the issue-9 hardware studies (studies/hardware_*.yaml).

What can fail: the grid expansion (count, columns, values, names), the run ids of the studies
shipped before the grid existed (pinned from main in ``fixtures/study_run_ids.json``), the
recovery columns of a poked run (against :func:`recovery_per_event` applied to the simulated
trajectory), and a tiny grid study end to end through ``ballplate study``.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.study.commands import resolve_all
from ballplate_cli.study.expansion import SWEPT_FIELDS, study_configs
from ballplate_cli.study.spec import load_study, study_from_dict
from ballplate_cli.sweep_engine.grid import run_id

ROOT = Path(__file__).resolve().parents[1]
RUN_IDS = Path(__file__).parent / "fixtures" / "study_run_ids.json"

_BASE = {"name": "g", "periods": [5, 6], "controllers": ["integral", "feedforward"],
         "curves": [{"n": 2, "d": 1}], "base": {"setpoint": {"r": 0.15}}}


def test_grid_is_a_cartesian_product_with_its_own_columns():
    grid = {"controller.sample_rate": [25, 50, 100], "seed": [0, 1]}
    st = study_from_dict({**_BASE, "grid": grid})
    cfgs, fields = study_configs(st)
    assert fields == [*SWEPT_FIELDS, "controller.sample_rate", "seed"]
    assert len(cfgs) == 1 * 2 * 2 * 3 * 2
    got = {(c["controller"]["kind"], c["setpoint"]["period"], c["controller"]["sample_rate"],
            c["seed"]) for c in cfgs}
    want = set(itertools.product(["integral", "feedforward"], [5.0, 6.0], [25, 50, 100], [0, 1]))
    assert got == want
    assert len({c["name"] for c in cfgs}) == len(cfgs)
    assert all(c["setpoint"]["r"] == 0.15 for c in cfgs)  # base kept
    ids = {run_id(r) for r in resolve_all(cfgs, "grid")}
    assert len(ids) == len(cfgs)


@pytest.mark.parametrize("name", ["chapter4", "appendix_a", "smoke", "frontier"])
def test_run_ids_of_existing_studies_are_unchanged(name):
    want = json.loads(RUN_IDS.read_text())[name]
    st = load_study(ROOT / "studies" / f"{name}.yaml")
    cfgs, fields = study_configs(st)
    assert fields == want["fields"]
    assert [run_id(r) for r in resolve_all(cfgs, name)] == want["run_ids"]


@pytest.mark.parametrize("grid, field", [
    ({"setpoint.period": [5]}, "grid.setpoint.period"),
    ({"controller.kind": ["integral"]}, "grid.controller.kind"),
    ({"seed": []}, "grid.seed"),
    ({"seed": [1, 1]}, "grid.seed"),
    ({"setpoint.r": [0.1]}, "grid.setpoint.r"),
    ({"seed": [[1, 2]]}, "grid.seed[0]"),
    ([1, 2], "grid"),
])
def test_bad_grids_name_the_field(grid, field):
    with pytest.raises(ValueError, match=f"field '{field.replace('[', '.').replace(']', '.')}"):
        study_from_dict({**_BASE, "grid": grid})


def test_a_grid_field_set_in_base_is_refused():
    with pytest.raises(ValueError, match="also set in base"):
        study_from_dict({**_BASE, "base": {"seed": 3}, "grid": {"seed": [0, 1]}})


def test_hardware_study_files_expand():
    counts = {}
    for f in sorted((ROOT / "studies").glob("hardware_*.yaml")):
        st = load_study(f)
        cfgs, fields = study_configs(st)
        resolve_all(cfgs, str(f))  # every run config is valid
        assert set(st.grid) <= set(fields)
        counts[st.name] = len(cfgs)
    assert counts == {"hardware_mismatch": 150, "hardware_noise": 180, "hardware_poke": 6,
                      "hardware_poke_steady": 6, "hardware_poke_strength": 60,
                      "hardware_combined": 27, "hardware_frontier": 96,
                      "hardware_rate": 270, "hardware_mismatch_mpc": 160,
                      "hardware_mismatch_mpc_nominal": 24, "hardware_poke_mpc": 96}


# feed forward, quadrifolium T_r = 6 s, a 0.1 m/s poke in the second period: the ball is lost
# without recovery and recovered with resmooth (tests/test_loop_hardware.py)
_POKE = {"controller": {"kind": "feedforward", "tau": None},
         "setpoint": {"kind": "rose", "n": 2, "d": 1, "r": 0.15, "period": 6.0},
         "disturbances": [{"kind": "poke", "time": 7.0, "velocity": [0.1, 0.0]}]}


def test_recovery_columns_of_a_poked_run():
    from ballplate_cli.analysis.recovery import recovery_per_event
    from ballplate_cli.config import config_from_dict
    from ballplate_cli.runner import METRIC_KEYS, metric_keys, run_config, run_simulation_config

    plain = {k: v for k, v in _POKE.items() if k != "disturbances"}
    assert metric_keys(config_from_dict(plain)) [:len(METRIC_KEYS)] == METRIC_KEYS
    assert "peak_deviation" not in metric_keys(config_from_dict(plain))
    assert "peak_deviation" not in run_config(plain)
    cfg = {**_POKE, "controller": {**_POKE["controller"], "recovery": "resmooth"}}
    rec = run_config(cfg)
    assert {"peak_deviation", "recovery_time"} <= set(rec)
    scn, traj, _ = run_simulation_config(config_from_dict(cfg))
    want = recovery_per_event(traj.t, traj.state[:, [0, 4]], scn.setpoint.desired_xy(traj.t),
                              np.array([7.0]))[0]
    assert rec["peak_deviation"] == pytest.approx(want["peak_deviation"], rel=1e-9)
    assert rec["recovery_time"] == pytest.approx(want["recovery_time"], rel=1e-9)
    # a 0.1 m/s poke moves the ball by centimetres; it is back within the run
    assert 0.01 < rec["peak_deviation"] < 0.3
    assert rec["status"] == "stable" and 0 < rec["recovery_time"] < 24.0 - 7.0
    err = np.linalg.norm(traj.state[:, [0, 4]] - scn.setpoint.desired_xy(traj.t), axis=1)
    assert rec["peak_deviation"] == pytest.approx(err[traj.t >= 7.0].max())
    back = traj.t >= 7.0 + rec["recovery_time"]
    assert err[back].max() < max(2 * err[(traj.t >= 6.5) & (traj.t < 7.0)].max(), 0.005)
    lost = run_config(_POKE)  # no recovery law: the ball is lost, never recovered
    assert lost["status"] != "stable" and math.isnan(lost["recovery_time"])
    assert lost["peak_deviation"] > 0.01


def test_a_tiny_grid_study_runs_end_to_end(tmp_path):
    text = json.dumps({"name": "tiny_poke", "periods": [6], "controllers": ["feedforward"],
                       "base": {"controller": {"tau": None}, "setpoint": {"kind": "rose", "r": 0.15},
                                "disturbances": _POKE["disturbances"]},
                       "curves": [{"n": 2, "d": 1}], "claims": False,
                       "grid": {"controller.recovery": ["none", "resmooth"]}})
    f = tmp_path / "tiny.yaml"
    f.write_text(text)  # JSON is YAML
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["study", str(f), "--out", str(out), "--backend", "serial"])
    assert res.exit_code in (0, 4), res.output
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 2  # recovery: none is a default (left out of the resolved config),
    assert sorted(runs["controller.recovery"]) == ["none", "resmooth"]  # and still in the table
    assert {"peak_deviation", "recovery_time"} <= set(runs.columns)
    grid = pd.read_csv(out / "grid_summary.csv")
    assert list(grid["controller.recovery"]) == ["none", "resmooth"]
    assert (grid["runs"] == 1).all()
    r = runs[runs["controller.recovery"] == "resmooth"].iloc[0]
    g = grid[grid["controller.recovery"] == "resmooth"].iloc[0]
    assert r["status"] == "stable" and g["stable"] == 1  # the table carries the run's numbers
    assert g["lsed"] == pytest.approx(r["lsed_normalized"])
    assert g["peak_deviation"] == pytest.approx(r["peak_deviation"])
    assert g["recovery_time"] == pytest.approx(r["recovery_time"])
    assert grid[grid["controller.recovery"] == "none"].iloc[0]["stable"] == 0
    png = out / "grid_quadrifolium.png"
    assert png.stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "## Grid summary" in report and "(grid_quadrifolium.png)" in report
    assert not math.isnan(float(grid["peak_deviation"].iloc[0]))
