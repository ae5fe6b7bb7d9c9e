"""Soak test (``make test-slow``): a 2,000-run sweep with random worker kills and one SIGKILL of
the sweep itself, resumed; the final table must equal an undisturbed run's.

The fault-injecting runner kills its worker the first time it meets one run in
``KILL_EVERY`` (chosen by run-id hash; a marker file remembers it), so each of those runs is
retried on a fresh worker and succeeds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import sweep_fake_runner as fake

from ballplate_cli.sweep_engine import expand, parse_periods, read_records, run_sweep

pytestmark = pytest.mark.slow

TESTS_DIR = Path(__file__).resolve().parent
KILL_EVERY = 150
SCRIPT = """
import sys
from ballplate_cli.sweep_engine import expand, parse_periods, run_sweep
from sweep_fake_runner import faulty_run

axes = [("controller.kind", ["integral", "sliding_mode"]),
        ("setpoint.period", parse_periods("1:250.75:0.25"))]
configs = expand({"setpoint": {"period": 1.0}, "controller": {"kind": "integral"}}, axes)
run_sweep(configs, faulty_run, sys.argv[1], backend="loky", jobs=2, progress="log",
          csv_interval=1.0)
"""


def _configs():
    axes = [("controller.kind", ["integral", "sliding_mode"]),
            ("setpoint.period", parse_periods("1:250.75:0.25"))]
    return expand({"setpoint": {"period": 1.0}, "controller": {"kind": "integral"}}, axes)


def _start(tmp_path, out, kill_dir):
    script = tmp_path / "soak.py"
    script.write_text(SCRIPT)
    env = dict(os.environ, SWEEP_FAKE_KILL_EVERY=str(KILL_EVERY), SWEEP_FAKE_KILL_DIR=str(kill_dir))
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS_DIR), str(TESTS_DIR.parent)])
    err = open(tmp_path / f"stderr_{time.monotonic_ns()}.txt", "w+")
    return subprocess.Popen([sys.executable, str(script), str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=err, start_new_session=True), err


def test_soak_2000_runs_with_worker_kills_and_a_sigkill_of_the_sweep(tmp_path):
    configs = _configs()
    assert len(configs) == 2000
    ref = run_sweep(configs, fake.fake_run, tmp_path / "ref", backend="serial", progress=False)

    out, kill_dir = tmp_path / "out", tmp_path / "kills"
    kill_dir.mkdir()
    proc, _ = _start(tmp_path, out, kill_dir)
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            rec = out / "records.jsonl"
            if rec.exists() and rec.read_bytes().count(b"\n") >= 700:
                break
            assert proc.poll() is None, "sweep ended before it could be killed"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # the sweep itself
        assert proc.wait(timeout=60) == -signal.SIGKILL
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    n_before = len(read_records(out / "records.jsonl"))
    assert 700 <= n_before < 2000

    proc, err = _start(tmp_path, out, kill_dir)
    assert proc.wait(timeout=1200) == 0
    err.seek(0)
    log = err.read()
    assert f"{n_before} already done" in log
    kills = len(list(kill_dir.iterdir()))
    assert kills >= 5, kills  # workers really were killed

    got = pd.read_csv(out / "runs.csv").drop(columns="wall_time")
    want = pd.read_csv(tmp_path / "ref" / "runs.csv").drop(columns="wall_time")
    pd.testing.assert_frame_equal(got, want)
    assert len(ref) == 2000 and (got["status"] == "ok").all()
    ids = [r["run_id"] for r in read_records(out / "records.jsonl")]
    assert sorted(ids) == sorted(set(ids)) and len(ids) == 2000
