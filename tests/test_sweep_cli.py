"""The sweep command under hostile input and reuse (issues 12 and 13, sweep parts).

Small real sweeps: the quadrifolium config at T_r = 1-1.25 s (4 simulated seconds a run).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import sweep_fake_runner as fake
from child_signals import default_sigint
from cli_in_process import run_cli
from typer.testing import CliRunner

from ballplate_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
runner = CliRunner()


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "tests"), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "ballplate_cli.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


def _files(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*") if p.is_file()}


def _sweep(*args):
    return runner.invoke(app, ["sweep", str(CFG), "--backend", "serial", *args])


# ------------------------------------------------------------------ the four regression cases

@pytest.mark.parametrize("sets, field", [
    (["integrator.method=rk4", "integrator.dt=1e-9"], "integrator.dt"),
    (["setpoint.period=1e7"], "duration"),
    (["duration=1e9"], "duration"),
])
def test_runs_that_would_exhaust_the_machine_are_rejected_up_front(tmp_path, sets, field):
    args = ["sweep", str(CFG), "--out", str(tmp_path / "s")]
    for s in sets:
        args += ["--set", s]
    t0 = time.monotonic()
    p = _cli(*args, cwd=tmp_path)
    assert p.returncode == 2 and time.monotonic() - t0 < 60
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and f": {field}: " in lines[0] and "GiB" in lines[0], p.stderr
    assert not (tmp_path / "s").exists()


def test_a_name_with_dots_and_slashes_stays_inside_results(tmp_path):
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    cfg = work / "evil.yaml"
    cfg.write_text(CFG.read_text().replace("name: fig3_28_feedforward_quadrifolium_6s",
                                           "name: ../../../somewhere"))
    before = _files(tmp_path)
    p = run_cli("sweep", str(cfg), "--backend", "serial", "--periods", "1", cwd=work)
    assert p.returncode == 0, p.stderr
    new = _files(tmp_path) - before
    assert new and all((work / "results" / "somewhere_sweep") in f.parents for f in new), new


def test_duplicate_axis_is_one_line_exit_2(tmp_path):
    p = run_cli("sweep", str(CFG), "--periods", "3,4", "--grid", "setpoint.period=5",
             "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines() == [
        "error: --grid setpoint.period: this field is swept more than once (--periods sweeps it "
        "too); give each field one axis"]
    assert not (tmp_path / "s").exists()


def test_bad_periods_are_blamed_on_the_option(tmp_path):
    res = _sweep("--periods", "3-6", "--out", str(tmp_path / "s"))
    assert res.exit_code == 2 and "--periods: invalid period spec '3-6'" in res.output


# ------------------------------------------------------------------------ folder reuse

def test_second_sweep_into_a_busy_folder_says_in_use(tmp_path):
    from ballplate_cli.sweep_engine.lock import SweepLock

    out = tmp_path / "s"
    out.mkdir()
    with SweepLock(out):
        res = _sweep("--periods", "1", "--out", str(out))
    assert res.exit_code == 2 and "in use by another sweep" in res.output
    assert not (out / "records.jsonl").exists()


def test_dry_run_counts_and_writes_nothing(tmp_path):
    out = tmp_path / "s"
    res = _sweep("--periods", "1,1.25", "--grid", "controller.kind=integral,feedforward",
                 "--out", str(out), "--dry-run")
    assert res.exit_code == 0 and not out.exists()
    assert "dry run: 4 runs; varying fields: controller.kind, setpoint.period, duration; " \
           "0 already done" in res.output
    assert _sweep("--periods", "1", "--out", str(out)).exit_code == 0
    stamp = {p: p.stat().st_mtime_ns for p in _files(out)}
    res = _sweep("--periods", "1,1.25", "--out", str(out), "--dry-run")
    assert "2 runs" in res.output and "1 already done" in res.output and "would stop" in res.output
    assert {p: p.stat().st_mtime_ns for p in _files(out)} == stamp


def test_a_folder_holding_another_sweep_needs_append(tmp_path):
    out = tmp_path / "s"
    assert _sweep("--periods", "1", "--grid", "controller.kind=integral,feedforward",
                  "--out", str(out)).exit_code == 0
    res = _sweep("--periods", "1,1.25", "--out", str(out))
    assert res.exit_code == 2 and "holds a different sweep" in res.output and "--append" in res.output
    res = _sweep("--periods", "1", "--set", "controller.tau=2", "--out", str(out))
    assert res.exit_code == 2 and "controller.tau" in res.output
    res = _sweep("--periods", "1,1.25", "--out", str(out), "--append")
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out / "runs.csv")
    # runs.csv shows every run of the folder: the first sweep's two and the new T=1.25 one (the
    # feedforward T=1 run was reused); each row's fields come from its own config
    assert list(df.columns[:4]) == ["run_id", "setpoint.period", "duration", "controller.kind"]
    assert len(df) == 3 and list(df["controller.kind"]) == ["integral", "feedforward",
                                                            "feedforward"]
    assert list(df["setpoint.period"]) == [1.0, 1.0, 1.25]
    assert len(json.loads((out / "sweep.json").read_text())["sweeps"]) == 2


def test_runs_csv_has_every_field_that_varies(tmp_path):
    out = tmp_path / "s"
    assert _sweep("--periods", "1", "--grid", "controller.kind=integral,sliding_mode",
                  "--out", str(out)).exit_code == 0
    df = pd.read_csv(out / "runs.csv")
    assert dict(zip(df["controller.kind"], df["controller.tau"])) == {"integral": 1.0,
                                                                       "sliding_mode": 2.0}


def test_a_swept_value_equal_to_its_default_is_in_the_table(tmp_path):
    """The resolved config leaves controller.delay out at its default (0), so that older run ids
    stay the same; the table still shows the 0 the run used, not an empty cell."""
    from ballplate_cli.config import config_field_value, config_from_dict

    out = tmp_path / "s"
    assert _sweep("--periods", "1", "--grid", "controller.delay=0,1",
                  "--set", "controller.sample_rate=100", "--out", str(out)).exit_code == 0
    df = pd.read_csv(out / "runs.csv")
    assert sorted(df["controller.delay"]) == [0, 1]
    resolved = config_from_dict({"controller": {"kind": "integral"}}).resolved()
    assert "delay" not in resolved["controller"]
    assert config_field_value(resolved, "controller.delay") == 0
    assert config_field_value(resolved, "controller.kind") == "integral"
    assert config_field_value(resolved, "controller.no_such_field") is None
    assert config_field_value(resolved, "initial_state.0") == resolved["initial_state"][0]
    assert config_field_value({"fake": {"x": 1}}, "fake.x") is None  # not a simulation config


def test_provenance_show_and_rerun(tmp_path):
    out = tmp_path / "s"
    assert _sweep("--periods", "1,1.25", "--out", str(out)).exit_code == 0
    prov = json.loads((out / "provenance.json").read_text())
    for key in ("command", "version", "git_commit", "created", "python", "packages", "machine"):
        assert key in prov
    assert prov["config"]["setpoint"]["kind"] == "rose" and prov["packages"]["numpy"]
    df = pd.read_csv(out / "runs.csv")
    rid = df["run_id"].iloc[1]
    shown = runner.invoke(app, ["show", str(out), rid[:8], "--json"])
    assert shown.exit_code == 0
    obj = json.loads(shown.output)
    assert obj["run_id"] == rid and obj["config"]["setpoint"]["period"] == 1.25
    assert obj["result"]["status"] == df["status"].iloc[1]
    text = runner.invoke(app, ["show", str(out), rid]).output
    assert "period: 1.25" in text
    res = runner.invoke(app, ["rerun", str(out), rid, "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["status"] == df["status"].iloc[1]
    if summary["status"] == "stable":
        assert summary["lsed_normalized"] == pytest.approx(df["lsed_normalized"].iloc[1], rel=1e-12)
    assert (tmp_path / "r" / "time_series.png").exists()
    bad = runner.invoke(app, ["show", str(out), "ffffffffff"])
    assert bad.exit_code == 2 and "no run with id" in bad.output


def test_exit_status_says_whether_every_run_finished(tmp_path, monkeypatch):
    """A run that kills its worker twice is crashed; the sweep completes and exits 4."""
    import ballplate_cli.runner as runner_mod

    monkeypatch.setattr(runner_mod, "run_config", fake.faulty_run)
    monkeypatch.setenv("SWEEP_FAKE_KILL_ON", "1.25")
    res = _sweep("--periods", "1,1.25,1.5", "--out", str(tmp_path / "s"), "--run-timeout", "60")
    assert res.exit_code == 4, res.output
    assert "1 run of 3 did not finish (1 crashed)" in res.output
    df = pd.read_csv(tmp_path / "s" / "runs.csv")
    assert list(df["status"]) == ["ok", "crashed", "ok"]


# Ctrl-C (the group) runs in make test; the parent-only and while-importing variants run in
# make test-slow (each is a real sweep of its own with two fresh workers)
@pytest.mark.parametrize("target", [pytest.param("parent", marks=pytest.mark.slow), "group",
                                    pytest.param("group_while_workers_start",
                                                 marks=pytest.mark.slow)])
def test_sigint_prints_one_clean_line_and_keeps_every_finished_run(tmp_path, target):
    """SIGINT to the parent only (``kill -INT PID``) or to the whole process group (Ctrl-C in a
    terminal), also while the worker interpreters are still importing: exactly one line after
    the progress output, exit 130, no traceback of any process, and every run the line counts
    is in records.jsonl, so the rerun skips them."""
    out = tmp_path / "s"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    args = ["sweep", str(CFG), "--periods", "1:12:0.25", "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "ballplate_cli.cli", *args],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=default_sigint)
    err = ""
    if target == "group_while_workers_start":
        while "sweep: 45 runs" not in err and proc.poll() is None:
            err += proc.stderr.readline()
        time.sleep(0.3)  # the workers are importing numpy, joblib and the kernels now
    else:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            rec = out / "records.jsonl"
            if rec.exists() and rec.read_bytes().count(b"\n") >= 2:
                break
            time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    if target == "parent":
        os.kill(proc.pid, signal.SIGINT)
    else:  # the session leader's group: the parent, its workers and loky's helpers
        os.killpg(proc.pid, signal.SIGINT)
    err += proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "joblib" not in err and "site-packages" not in err, err
    after = err.split("sweep interrupted:")
    assert len(after) == 2 and after[1].strip().count("\n") == 0, err
    n_said = int(after[1].split("/")[0])
    records = out / "records.jsonl"
    lines = records.read_text().splitlines() if records.exists() else []
    assert len({json.loads(line)["run_id"] for line in lines}) == n_said
    assert n_said >= (0 if target == "group_while_workers_start" else 2)
    assert len(pd.read_csv(out / "runs.csv").dropna(subset=["status"])) == n_said
    dry = run_cli(*args, "--dry-run", cwd=tmp_path)
    assert dry.returncode == 0 and f"{n_said} already done" in dry.stdout, dry.stdout + dry.stderr
