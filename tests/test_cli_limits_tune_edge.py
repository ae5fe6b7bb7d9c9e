"""CLI of the limits, tune and edge commands (output shape, one-line errors with exit 2), and the
resource guard of every command that runs simulations."""

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.model.params import PlantParameters

ROOT = Path(__file__).resolve().parents[1]
QUAD = str(ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml")
STEP = str(ROOT / "configs" / "fig3_27_feedforward_step.yaml")
runner = CliRunner()


def test_limits_json(tmp_path):
    res = runner.invoke(app, ["limits", QUAD, "--periods", "3:4:0.5", "--points", "64",
                              "--out", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert set(obj) == {"rows", "limit_period_linear", "limit_period_nonlinear", "torque_max",
                        "min_peak_torque_linear", "min_peak_torque_nonlinear",
                        "limit_reason_linear", "limit_reason_nonlinear"}
    assert obj["torque_max"] == PlantParameters().torque_max
    assert obj["limit_reason_linear"] is None and obj["limit_reason_nonlinear"] is None
    assert [r["period"] for r in obj["rows"]] == [3.0, 3.5, 4.0]
    assert set(obj["rows"][0]) == {"period", "peak_torque_linear", "peak_torque_nonlinear",
                                   "peak_angle_linear", "peak_angle_nonlinear"}
    assert 3.4 < obj["limit_period_linear"] < 3.6
    assert (tmp_path / "limits.png").stat().st_size > 10_000


def test_limits_says_why_there_is_no_limit_period(tmp_path):
    """A curve that needs more than torque_max at every period: null, the limit and why."""
    args = ["limits", QUAD, "--set", "setpoint.d=3", "--periods", "2:5:1", "--points", "64",
            "--out", str(tmp_path)]
    res = runner.invoke(app, args + ["--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    tm = PlantParameters().torque_max
    assert obj["torque_max"] == tm
    for key, model in (("linear", "linear"), ("nonlinear", "coupled")):
        peaks = [r[f"peak_torque_{key}"] for r in obj["rows"]]
        assert min(peaks) > tm and obj[f"limit_period_{key}"] is None
        assert obj[f"min_peak_torque_{key}"] == min(peaks)
        why = obj[f"limit_reason_{key}"]
        assert f"({model} model) is above torque_max = {tm:g} N m at every period" in why
        assert f"least needed: {min(peaks):.4g} N m, at T_r = 5 s" in why
    text = runner.invoke(app, args)
    assert text.exit_code == 0, text.output
    assert obj["limit_reason_linear"] in text.stdout and obj["limit_reason_nonlinear"] in text.stdout
    assert "exceeded below T_r = nan" not in text.stdout


def test_edge_text(tmp_path):
    res = runner.invoke(app, ["edge", QUAD, "--between", "5.5:6", "--step", "0.5", "--tol", "0.1"])
    assert res.exit_code == 0, res.output
    assert "stable at every period searched, 5.5000 to 6.0000 s" in res.stdout
    assert "fastest stable T_r found: 5.5000 s" in res.stdout


def test_tune_writes_outputs(tmp_path):
    res = runner.invoke(app, ["tune", QUAD, "--param", "controller.gains.R", "--periods", "6",
                              "--trials", "2", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for f in ("best_config.yaml", "trials.csv", "tradeoff.png", "study.db"):
        assert (tmp_path / f).exists()
    assert "2 trials" in res.stdout


def test_tune_effort_weight(tmp_path):
    res = runner.invoke(app, ["tune", QUAD, "--param", "controller.gains.R", "--periods", "6",
                              "--trials", "1", "--effort-weight", "0.01", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "best mean_lsed + 0.01 x mean torque_rms" in res.stdout
    row = pd.read_csv(tmp_path / "trials.csv").iloc[0]
    assert row["objective"] == pytest.approx(row["mean_lsed"] + 0.01 * row["mean_torque_rms"], rel=1e-12)


@pytest.mark.parametrize("args,needle", [
    (["limits", QUAD, "--periods", "5:2"], "--periods"),
    (["limits", STEP], "setpoint.kind"),
    (["limits", QUAD, "--set", "setpoint.r=-1"], "setpoint.r"),
    (["edge", QUAD, "--between", "6"], "--between"),
    (["edge", QUAD, "--between", "2:10", "--tol", "0"], "--tol"),
    (["tune", QUAD, "--param", "controller.gains.nope"], "unknown config field"),
    (["tune", QUAD, "--param", "controller.kind"], "not numeric"),
    (["tune", QUAD, "--param", "controller.gains.R", "--objective", "best"], "--objective"),
    (["tune", QUAD, "--param", "controller.gains.R", "--effort-weight", "-1"], "--effort-weight"),
])
def test_bad_input_is_one_line_exit_2(args, needle):
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in res.output


# ------------------------------------------------------------------------------ resource guard
@pytest.mark.parametrize("args", [
    ["sweep", QUAD, "--periods", "6", "--backend", "serial"],
    ["simulate", QUAD, "--no-figures"],
    ["tune", QUAD, "--param", "controller.gains.R", "--periods", "6", "--trials", "1"],
    ["edge", QUAD, "--between", "5.5:6", "--step", "0.5", "--tol", "0.5"],
])
def test_every_command_refuses_a_run_over_the_resource_limits(args, tmp_path, monkeypatch):
    """The same guard, through the same validate-and-resolve step, for every command."""
    monkeypatch.setenv("BALLPLATE_MAX_STEPS", "10")  # every real run is larger
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, args + (["--out", str(tmp_path / "o")] if args[0] in
                                     ("sweep", "simulate", "tune") else []))
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.output, res.output
    assert lines[0].startswith(f"error: {QUAD}: duration: ") and "BALLPLATE_MAX_STEPS" in lines[0]
    assert not (tmp_path / "o").exists()
