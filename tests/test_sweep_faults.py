"""Faults of the machine around a sweep: storage, reruns of unfinished runs, ``--append``,
parent death and signals. The fake runner stands in for the simulation throughout."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import sweep_fake_runner as fake
from child_signals import default_sigint
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.sweep_engine import expand, parse_periods, read_records, run_id, run_sweep
from ballplate_cli.sweep_engine.records import RecordLog

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
BASE = {"controller": {"kind": "integral"}, "setpoint": {"kind": "circle", "period": 5.0}}
runner = CliRunner()


def _configs(periods="3:5:0.5"):
    return expand(BASE, [("setpoint.period", parse_periods(periods))])


@pytest.fixture
def fake_cli(monkeypatch):
    """The CLI with the fake runner and no kernel warm-up; fails a test that warms up."""
    import ballplate_cli.runner as runner_mod
    import ballplate_cli.warmup as warmup_mod

    monkeypatch.setattr(runner_mod, "run_config", fake.fake_run)
    warmed = []
    monkeypatch.setattr(warmup_mod, "warm_up", lambda *a, **k: warmed.append(1))

    def sweep(*args):
        return runner.invoke(app, ["sweep", str(CFG), "--backend", "serial", *args]), warmed

    return sweep


def _one_error_line(res, *parts, after_progress=False):
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    if after_progress:
        lines = [line for line in lines if not line.startswith("sweep: ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert "Traceback" not in res.output and "internal error" not in res.output
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ 1. storage faults

def _a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    return tmp_path / "f", "exists and is not a folder"


def _under_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    return tmp_path / "f" / "s", f"{tmp_path / 'f'} is not a folder"


@pytest.mark.parametrize("where", [
    _a_file,
    _under_a_file,
    lambda _tmp: (Path("/dev/null"), "exists and is not a folder"),
    lambda _tmp: (Path("/proc/self"), "not writable"),  # a folder no one can write, even root
])
def test_an_unusable_output_folder_is_one_line_before_any_run(tmp_path, fake_cli, where):
    out, cause = where(tmp_path)
    res, warmed = fake_cli("--periods", "1,1.25", "--out", str(out))
    _one_error_line(res, str(out), cause)
    assert not warmed  # known up front: said before the kernels are loaded


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0o500 folder")
def test_a_read_only_output_folder_is_one_line(tmp_path, fake_cli):
    out = tmp_path / "s"
    out.mkdir()
    out.chmod(0o500)
    try:
        res, warmed = fake_cli("--periods", "1", "--out", str(out))
    finally:
        out.chmod(0o700)
    _one_error_line(res, str(out), "not writable")
    assert not warmed


def test_a_full_disk_stops_with_one_line_and_keeps_what_was_recorded(tmp_path, fake_cli,
                                                                     monkeypatch):
    out = tmp_path / "s"
    real_append = RecordLog.append
    calls = []

    def append(self, record):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_append(self, record)

    monkeypatch.setattr(RecordLog, "append", append)
    res, _ = fake_cli("--periods", "1:2", "--out", str(out))
    _one_error_line(res, str(out / "records.jsonl"), "no space left on device",
                    "2/5 runs are recorded and kept", "again to resume", after_progress=True)
    assert len(read_records(out / "records.jsonl")) == 2
    assert len(pd.read_csv(out / "runs.csv")) == 2
    monkeypatch.setattr(RecordLog, "append", real_append)
    res, _ = fake_cli("--periods", "1:2", "--out", str(out))
    assert res.exit_code == 0, res.output
    undisturbed, _ = fake_cli("--periods", "1:2", "--out", str(tmp_path / "u"))
    assert undisturbed.exit_code == 0
    pd.testing.assert_frame_equal(pd.read_csv(out / "runs.csv"),
                                  pd.read_csv(tmp_path / "u" / "runs.csv"))


def test_a_folder_deleted_mid_sweep_stops_at_once(tmp_path):
    out = tmp_path / "s"
    cfgs = _configs("1:4")
    ran = []

    def run(cfg):
        ran.append(run_id(cfg))
        if len(ran) == 3:
            shutil.rmtree(out)
        return fake.fake_run(cfg)

    with pytest.raises(Exception) as info:
        run_sweep(cfgs, run, out, backend="serial", progress=False)
    assert type(info.value).__name__ == "OutputFolderError"  # one line for the command line
    assert len(ran) == 3  # not one more run after the folder was lost
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{out}: the output folder was deleted or moved")
    assert not out.exists()  # nothing was written to recreate it


# ------------------------------------------------------------------ 2. reruns of unfinished runs

def _mark(records_path, statuses):
    """Rewrite the status of the first recorded runs (as a crash or a time limit would)."""
    lines = records_path.read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        rec = json.loads(line)
        if i < len(statuses):
            rec["status"] = statuses[i]
        out.append(json.dumps(rec))
    records_path.write_text("\n".join(out) + "\n")


def test_a_rerun_retries_crashed_and_timeout_runs_and_says_so(tmp_path, capsys):
    calls = tmp_path / "calls.txt"
    cfgs = [{**c, "fake": {"calls": str(calls)}} for c in _configs("1:2")]
    out = tmp_path / "s"
    undisturbed = run_sweep(cfgs, fake.fake_run, tmp_path / "u", backend="serial",
                            progress=False)
    run_sweep(cfgs, fake.fake_run, out, backend="serial", progress=False)
    _mark(out / "records.jsonl", ["crashed", "timeout", "error"])
    calls.unlink()
    capsys.readouterr()
    df = run_sweep(cfgs, fake.fake_run, out, backend="serial", progress="log")
    first = capsys.readouterr().err.splitlines()[0]
    assert "(3 already done, 2 to run, retrying 1 crashed, 1 timeout; 1 error run kept, " \
           "--retry-errors runs it again)" in first, first
    assert sorted(calls.read_text().split()) == sorted(run_id(c) for c in cfgs[:2])
    assert list(df["status"]) == ["ok", "ok", "error", "ok", "ok"]
    calls.unlink()
    df = run_sweep(cfgs, fake.fake_run, out, backend="serial", progress="log", retry_errors=True)
    assert "retrying 1 error" in capsys.readouterr().err.splitlines()[0]
    assert calls.read_text().split() == [run_id(cfgs[2])]
    pd.testing.assert_frame_equal(df, undisturbed)
    assert len(read_records(out / "records.jsonl")) == 5 + 2 + 1  # appended, never rewritten


def test_retry_errors_on_the_command_line(tmp_path, fake_cli, monkeypatch):
    import ballplate_cli.runner as runner_mod

    def flaky(cfg):
        if cfg["setpoint"]["period"] == 1.25:
            raise RuntimeError("out of licences")
        return fake.fake_run(cfg)

    out = str(tmp_path / "s")
    monkeypatch.setattr(runner_mod, "run_config", flaky)
    assert fake_cli("--periods", "1,1.25", "--out", out)[0].exit_code == 4
    monkeypatch.setattr(runner_mod, "run_config", fake.fake_run)
    res, _ = fake_cli("--periods", "1,1.25", "--out", out)
    assert res.exit_code == 4 and "--retry-errors runs it again" in res.output
    res, _ = fake_cli("--periods", "1,1.25", "--out", out, "--retry-errors")
    assert res.exit_code == 0 and "retrying 1 error" in res.output, res.output
    res = runner.invoke(app, ["study", "--help"])
    assert "--retry-errors" in res.output


def test_the_time_limit_does_not_count_a_fresh_workers_kernel_loading(tmp_path, monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_LOAD", "3")  # a fresh worker loads its kernels for 3 s
    df = run_sweep(_configs("1,2"), fake.lazy_run, tmp_path / "s", backend="loky", jobs=1,
                   progress=False, run_timeout=2.0)
    assert list(df["status"]) == ["ok", "ok"], df.get("error")


# ------------------------------------------------------------------ 3. --append keeps every row

def test_runs_csv_shows_every_run_of_the_folder_after_append(tmp_path, fake_cli):
    out = tmp_path / "s"
    res, _ = fake_cli("--periods", "1", "--grid", "controller.kind=integral,feedforward",
                      "--out", str(out))
    assert res.exit_code == 0, res.output
    first = pd.read_csv(out / "runs.csv")
    res, _ = fake_cli("--periods", "1.25,1.5", "--out", str(out), "--append")
    assert res.exit_code == 0, res.output
    assert "2 runs" in res.output  # the command speaks of its own runs
    df = pd.read_csv(out / "runs.csv")
    assert len(df) == 4 and df["run_id"].is_unique
    assert list(df["run_id"][:2]) == list(first["run_id"])  # the earlier rows stay, first
    assert list(df["controller.kind"]) == ["integral", "feedforward", "feedforward",
                                           "feedforward"]  # from each run's own config
    assert list(df["setpoint.period"]) == [1.0, 1.0, 1.25, 1.5]
    assert set(first.columns) <= set(df.columns)
    # a resume of the appended sweep rebuilds the same table
    res, _ = fake_cli("--periods", "1.25,1.5", "--out", str(out), "--append")
    assert res.exit_code == 0
    pd.testing.assert_frame_equal(pd.read_csv(out / "runs.csv"), df)


# ------------------------------------------------------------------ 4. parent death and signals

CLI_WITH_FAKE_RUNS = """
import sys
import ballplate_cli.runner as runner_mod
import ballplate_cli.warmup as warmup_mod
import sweep_fake_runner as fake
runner_mod.run_config = fake.fake_run
warmup_mod.warm_up = lambda *a, **k: 0.0
from ballplate_cli.cli import main
sys.argv = ["ballplate", *sys.argv[1:]]
main()
"""


def _start_cli(tmp_path, out, sleep):
    script = tmp_path / "cli_fake.py"
    script.write_text(CLI_WITH_FAKE_RUNS)
    env = dict(os.environ, SWEEP_FAKE_SLEEP=str(sleep),
               PYTHONPATH=os.pathsep.join([str(ROOT / "tests"), str(ROOT)]))
    err = open(tmp_path / "stderr.txt", "w+")
    args = ["sweep", str(CFG), "--periods", "1:12:0.25", "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, str(script), *args], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=err, start_new_session=True,
                            preexec_fn=default_sigint)
    return proc, err, [sys.executable, str(script), *args], env


def _wait_records(out, n, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    rec = out / "records.jsonl"
    while time.monotonic() < deadline:
        if rec.exists() and rec.read_bytes().count(b"\n") >= n:
            return
        assert proc.poll() is None, "the sweep ended early"
        time.sleep(0.05)
    raise AssertionError("no records")


def _group_gone(pgid, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def test_sigterm_is_one_line_exit_143_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "s"
    proc, err, args, env = _start_cli(tmp_path, out, sleep=0.2)
    try:
        _wait_records(out, 3, proc)
        os.kill(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=60) == 143
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert _group_gone(proc.pid, 20)  # the workers were stopped too
    err.seek(0)
    text = err.read()
    assert "Traceback" not in text and "Error" not in text, text
    after = text.split("sweep terminated: ")
    assert len(after) == 2 and after[1].strip().count("\n") == 0, text
    assert "again to resume" in after[1]
    n_said = int(after[1].split("/")[0])
    assert len(read_records(out / "records.jsonl")) == n_said >= 3
    dry = subprocess.run([*args, "--dry-run"], env=env, capture_output=True, text=True,
                         timeout=120)
    assert f"{n_said} already done" in dry.stdout, dry.stdout + dry.stderr


def test_workers_of_a_killed_parent_exit_quietly(tmp_path):
    out = tmp_path / "s"
    proc, err, _, _ = _start_cli(tmp_path, out, sleep=1.0)  # the workers are mid-run
    try:
        _wait_records(out, 2, proc)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
        assert _group_gone(proc.pid, 20), "orphaned workers are still running"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    err.seek(0)
    text = err.read()
    assert "Traceback" not in text and "BrokenPipeError" not in text, text


def test_records_are_written_at_once_and_fsynced_in_batches(tmp_path, monkeypatch):
    """Each record is in the file as soon as it is appended (a killed sweep keeps it); the fsync
    comes once per interval (not once per record) and at the latest on close."""
    import time

    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd) or real_fsync(fd))
    path = tmp_path / "records.jsonl"
    log = RecordLog(path, fsync_interval=0.2)
    base = len(synced)  # the folder's fsync of a new file
    for i in range(50):
        log.append({"run_id": f"r{i}", "status": "stable"})
        assert len(read_records(path)) == i + 1  # on disk for any other process at once
    assert len(synced) == base  # none of the 50 waited for a disk sync
    time.sleep(0.6)
    assert len(synced) == base + 1  # the timer synced the batch
    log.append({"run_id": "last", "status": "stable"})
    log.close()
    assert len(synced) == base + 2  # close syncs what the timer had not
    every = RecordLog(tmp_path / "every.jsonl", fsync_interval=0)
    base = len(synced)
    for i in range(3):
        every.append({"run_id": f"e{i}", "status": "stable"})
    every.close()
    assert len(synced) == base + 3
