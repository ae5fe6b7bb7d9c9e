"""End-to-end CLI tests: model, simulate on every Chapter 3 config, errors, sweep, smoke study."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ballplate_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
runner = CliRunner()


def test_model_json_has_the_1_20_matrices():
    res = runner.invoke(app, ["model", "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert set(obj) >= {"params", "A", "B", "eigenvalues"}
    A, B = np.array(obj["A"]), np.array(obj["B"])
    assert A.shape == (8, 8) and B.shape == (8, 2)
    assert A[1, 0] == pytest.approx(-1.8786, rel=5e-4) and A[3, 2] == pytest.approx(31.3281, rel=5e-4)
    assert B[1, 0] == pytest.approx(-0.8511, rel=5e-4) and B[7, 1] == pytest.approx(9.1798, rel=5e-4)
    ev = np.array(obj["eigenvalues"])
    assert ev.shape == (8, 2) and ev[:, 0].max() > 0  # open-loop unstable
    assert obj["params"]["m_b"] == 0.225


def test_model_text_output():
    res = runner.invoke(app, ["model"])
    assert res.exit_code == 0 and "31.3176" in res.stdout and "Open-loop eigenvalues" in res.stdout


@pytest.mark.parametrize("cfg", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_simulate_every_config(cfg, tmp_path):
    res = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path), "--json", "--no-figures"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    for k in ("status", "failure_time", "lsed_normalized", "max_error", "peak_torque", "saturated_fraction", "wall_time"):
        assert k in s
    assert s["status"] in ("stable", "diverged", "off_plate", "solver_failed")
    assert (tmp_path / "trajectory.npz").exists() and (tmp_path / "summary.json").exists()


def test_simulate_writes_figures(tmp_path):
    cfg = ROOT / "configs" / "fig3_12_sliding_mode_quadrifolium_6s.yaml"
    res = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for f in ("time_series.png", "ball_path.png", "sliding.png"):
        assert (tmp_path / f).stat().st_size > 10_000
    assert "stable" in res.stdout and "LSED" in res.stdout


def _run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ballplate_cli.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("args,needle", [
    (["--set", "controller.kind=pid"], "controller.kind: unknown value 'pid'; allowed:"),
    (["--set", "controller.tau=-1"], "controller.tau"),
    (["--set", "setpoint.period=0"], "setpoint.period"),
    (["--set", "plant.model=quadratic"], "plant.model"),
    (["--set", "controller.bogus=1"], "unknown field"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, args, needle):
    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    out = tmp_path / "out"
    p = _run_cli("simulate", str(cfg), "--out", str(out), *args, cwd=tmp_path)
    assert p.returncode == 2
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert str(cfg) in p.stderr
    assert not out.exists()


def test_bad_yaml_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  kind: [unclosed\n")
    p = _run_cli("simulate", str(bad), cwd=tmp_path)
    assert p.returncode == 2 and "bad.yaml" in p.stderr and "Traceback" not in p.stderr


def test_bad_sweep_spec(tmp_path):
    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    p = _run_cli("sweep", str(cfg), "--periods", "10:3", "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr and not (tmp_path / "s").exists()
    p = _run_cli("sweep", str(cfg), "--grid", "controller.kind=integral,pid", "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert p.returncode == 2 and "pid" in p.stderr and not (tmp_path / "s").exists()


def test_sweep_periods_and_grid(tmp_path):
    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    args = ["sweep", str(cfg), "--periods", "5,6", "--grid", "controller.kind=integral,feedforward",
            "--set", "integrator.dt=0.002", "--jobs", "2", "--out", str(tmp_path / "s")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    df = pd.read_csv(tmp_path / "s" / "runs.csv")
    assert len(df) == 4 and df["run_id"].is_unique
    assert {"controller.kind", "setpoint.period", "status", "lsed_normalized", "wall_time"} <= set(df.columns)
    ff6 = df[(df["controller.kind"] == "feedforward") & (df["setpoint.period"] == 6)]
    in6 = df[(df["controller.kind"] == "integral") & (df["setpoint.period"] == 6)]
    assert float(ff6["lsed_normalized"].iloc[0]) * 10 < float(in6["lsed_normalized"].iloc[0])
    # rerun: nothing new is run, table identical
    res2 = runner.invoke(app, args)
    assert res2.exit_code == 0
    df2 = pd.read_csv(tmp_path / "s" / "runs.csv")
    pd.testing.assert_frame_equal(df.drop(columns="wall_time"), df2.drop(columns="wall_time"))


def test_smoke_study_end_to_end(tmp_path):
    res = runner.invoke(app, ["study", str(ROOT / "studies" / "smoke.yaml"), "--out", str(tmp_path / "smoke"), "--jobs", "2"])
    assert res.exit_code == 0, res.output
    rep = (tmp_path / "smoke" / "report.md").read_text()
    assert "| claim |" in rep and "lsed_quadrifolium.png" in rep
    df = pd.read_csv(tmp_path / "smoke" / "runs.csv")
    assert len(df) == 6
    assert (df.loc[df["controller.kind"] == "feedforward", "status"] == "stable").all()


def test_sweep_expands_the_raw_config_so_per_kind_defaults_follow_the_grid():
    """Gridding controller.kind must give each kind its own thesis tau (1 s or 2 s)."""
    from ballplate_cli.cli import _expand_validated
    from ballplate_cli.config import load_raw_config

    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    raw = load_raw_config(cfg)
    resolved, fields = _expand_validated(raw, [("controller.kind", ["integral", "sliding_mode", "feedforward"])], str(cfg))
    assert fields == ["controller.kind"]
    assert [r["controller"]["tau"] for r in resolved] == [1.0, 2.0, 1.0]
