"""Reliability of sweeps under faults: lost workers, hung runs, resource limits.

The fault-injecting runner is ``sweep_fake_runner.faulty_run``: environment variables make a
chosen run SIGKILL its own worker process (``SWEEP_FAKE_KILL_ON``) or hang
(``SWEEP_FAKE_HANG_ON``). Workers are started by the sweep, so they see the variables the
test sets.
"""

from __future__ import annotations

import json
from collections import Counter

import pandas as pd
import pytest
import sweep_fake_runner as fake

from ballplate_cli.config import ConfigError
from ballplate_cli.sweep_engine import expand, parse_periods, read_records, run_id, run_sweep
from ballplate_cli.sweep_engine.guard import (
    ADAPTIVE_MAX_STEPS,
    ResourceLimits,
    check_resources,
    estimate_resources,
)

BASE = {"controller": {"kind": "integral", "gain": 1.0}, "setpoint": {"period": 5.0}}


def _configs(periods="3:5:0.5"):
    return expand(BASE, [("controller.kind", ["integral", "sliding_mode"]),
                         ("setpoint.period", parse_periods(periods))])


def _check_every_run_once(out, configs, bad_period, bad_status):
    ids = [r["run_id"] for r in read_records(out / "records.jsonl")]
    assert Counter(ids).most_common(1)[0][1] == 1  # nothing recorded twice
    assert sorted(ids) == sorted(run_id(c) for c in configs)  # nothing lost
    df = pd.read_csv(out / "runs.csv")
    bad = df["setpoint.period"] == bad_period
    assert set(df.loc[bad, "status"]) == {bad_status}
    assert (df.loc[~bad, "status"] == "ok").all()
    return df[bad]


def test_a_run_that_kills_its_worker_is_retried_once_then_crashed(tmp_path, monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_KILL_ON", "4.0")
    calls = tmp_path / "calls.txt"
    monkeypatch.setenv("SWEEP_FAKE_CALLS", str(calls))
    configs = _configs()
    run_sweep(configs, fake.faulty_run, tmp_path / "out", backend="loky", jobs=2, progress=False)
    bad = _check_every_run_once(tmp_path / "out", configs, 4.0, "crashed")
    assert bad["error"].str.contains("SIGKILL").all() and bad["error"].str.contains("2 times").all()
    per_run = Counter(calls.read_text().split())
    killers = {run_id(c) for c in configs if c["setpoint"]["period"] == 4.0}
    assert all(per_run[r] == 2 for r in killers)  # tried on a fresh worker once more
    assert all(n == 1 for r, n in per_run.items() if r not in killers)


def test_a_run_past_the_time_limit_is_stopped_and_the_rest_continue(tmp_path, monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_HANG_ON", "4.5")
    configs = _configs()
    df = run_sweep(configs, fake.faulty_run, tmp_path / "out", backend="loky", jobs=2,
                   progress=False, run_timeout=4.0)
    bad = _check_every_run_once(tmp_path / "out", configs, 4.5, "timeout")
    assert bad["error"].str.contains("run timeout 4 s").all()
    assert (bad["wall_time"] >= 4.0).all() and (bad["wall_time"] < 60).all()
    assert len(df) == len(configs)


def test_serial_with_a_time_limit_runs_in_a_child_and_survives_a_kill(tmp_path, monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_KILL_ON", "3.0")
    monkeypatch.setenv("SWEEP_FAKE_HANG_ON", "3.5")
    configs = expand(BASE, [("setpoint.period", [3.0, 3.5, 4.0])])
    df = run_sweep(configs, fake.faulty_run, tmp_path / "out", backend="serial", progress=False,
                   run_timeout=3.0)
    assert list(df["status"]) == ["crashed", "timeout", "ok"]


@pytest.mark.slow  # the temporary-cluster test below checks the same retry in make test
def test_dask_local_cluster_with_a_killed_worker(tmp_path, monkeypatch):
    """Dask resubmits a lost worker's task; with allowed-failures = 1 the second loss is a
    KilledWorker, which the sweep records as crashed and goes on."""
    import dask
    from dask.distributed import Client, LocalCluster

    monkeypatch.setenv("SWEEP_FAKE_KILL_ON", "4.0")
    configs = _configs("3:4.5:0.5")
    from ballplate_cli.sweep_engine.backends import DASK_SETTINGS

    with dask.config.set(DASK_SETTINGS):  # allowed-failures 1, one task per worker
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    try:
        with Client(cluster) as client:
            run_sweep(configs, fake.faulty_run, tmp_path / "out", backend="dask",
                      scheduler=client, progress=False)
    finally:
        cluster.close()
    bad = _check_every_run_once(tmp_path / "out", configs, 4.0, "crashed")
    assert bad["error"].str.startswith("KilledWorker").all()


def test_dask_temporary_cluster_retries_once_then_crashed(tmp_path, monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_KILL_ON", "3.5")
    configs = expand(BASE, [("setpoint.period", [3.0, 3.5, 4.0])])
    df = run_sweep(configs, fake.faulty_run, tmp_path / "out", backend="dask", jobs=2,
                   progress=False)
    assert list(df["status"]) == ["ok", "crashed", "ok"]


# ------------------------------------------------------------------------------ resources


def _resolved(**over):
    from ballplate_cli.config import config_from_dict

    raw = {"setpoint": {"kind": "rose", "n": 2, "d": 1, "period": 6.0},
           "controller": {"kind": "feedforward"}}
    for dotted, value in over.items():
        node = raw
        *head, last = dotted.split("__")
        for k in head:
            node = node.setdefault(k, {})
        node[last] = value
    return config_from_dict(raw).resolved()


@pytest.mark.parametrize("over, field", [
    ({"integrator__method": "rk4", "integrator__dt": 1e-9}, "integrator.dt"),
    ({"setpoint__period": 1e7}, "duration"),
    ({"duration": 1e9}, "duration"),
    ({"metrics__sample_rate": 1e9}, "metrics.sample_rate"),
    ({"controller__sample_rate": 1e6}, "controller.sample_rate"),
])
def test_resource_guard_rejects_runs_that_would_exhaust_the_machine(over, field):
    with pytest.raises(ConfigError) as ei:
        check_resources(_resolved(**over), source="cfg.yaml")
    msg = str(ei.value)
    assert msg.startswith(f"cfg.yaml: {field}: ") and "\n" not in msg
    assert "GiB" in msg and "steps" in msg and "BALLPLATE_MAX_STEPS" in msg


def test_resource_guard_accepts_the_thesis_runs_and_counts_steps():
    check_resources(_resolved())  # the default dopri5 run
    est = estimate_resources(_resolved(integrator__method="rk4", integrator__dt=1e-4))
    assert est.steps == pytest.approx(24 / 1e-4)
    check_resources(_resolved(integrator__method="rk4", integrator__dt=1e-5))  # 2.4e6 steps
    assert estimate_resources(_resolved(duration=1e5)).steps == pytest.approx(2e6)
    with pytest.raises(ConfigError, match="adaptive solver stops after"):
        check_resources(_resolved(duration=1e5 + 100))  # beyond dopri5's own step cap
    assert ADAPTIVE_MAX_STEPS == 2_000_000


def test_resource_limits_are_configurable(monkeypatch):
    cfg = _resolved(integrator__method="rk4", integrator__dt=1e-5)
    check_resources(cfg)
    with pytest.raises(ConfigError, match="limits are 1e\\+06 steps"):
        check_resources(cfg, limits=ResourceLimits(max_steps=1e6))
    monkeypatch.setenv("BALLPLATE_MAX_RUN_GIB", "1")
    with pytest.raises(ConfigError, match="1 GiB per run"):
        check_resources(cfg)
    monkeypatch.setenv("BALLPLATE_MAX_RUN_GIB", "lots")
    with pytest.raises(ConfigError, match="BALLPLATE_MAX_RUN_GIB"):
        check_resources(cfg)


def test_records_are_plain_json(tmp_path):
    run_sweep(_configs("3"), fake.fake_run, tmp_path, backend="serial", progress=False)
    for line in (tmp_path / "records.jsonl").read_text().splitlines():
        json.loads(line)


@pytest.mark.slow  # a cluster of its own; the time limit of the local pool is tested above
def test_dask_with_a_time_limit_stops_the_hung_run(tmp_path, monkeypatch):
    """With a time limit each Dask worker runs its runs in a child of its own (a Dask worker
    is a daemonic process; the child is started anyway) and a hung run is stopped there."""
    monkeypatch.setenv("SWEEP_FAKE_HANG_ON", "3.5")
    configs = expand(BASE, [("setpoint.period", [3.0, 3.5, 4.0])])
    df = run_sweep(configs, fake.faulty_run, tmp_path / "out", backend="dask", jobs=2,
                   progress=False, run_timeout=5.0)
    assert list(df["status"]) == ["ok", "timeout", "ok"]
    assert df["error"].iloc[1] == "stopped after 5.0 s (run timeout 5 s)"


def test_remaining_time_comes_from_the_runs_that_finished():
    """Worker start-up before the first result must not inflate the estimate."""
    import math

    from ballplate_cli.sweep_engine.progress import Progress

    p = Progress("off", total=10, done=0)
    p.start(10, "loky", "2", workers=2)
    assert math.isinf(p.remaining_s())
    p.t0 -= 30.0  # 30 s of start-up and compilation before the first results
    p.advance("stable", 1.0)
    p.advance("diverged", 3.0)
    assert p.remaining_s() == pytest.approx(2.0 * 8 / 2)  # mean 2 s x 8 left / 2 workers
    p.advance("crashed", 100.0)  # a crashed run's time says nothing about the others
    assert p.remaining_s() == pytest.approx(2.0 * 7 / 2)
    assert "(1 crashed)" in p._status()


def test_remaining_time_follows_the_arrival_of_results_when_runs_report_less():
    """A run's reported wall time leaves out its designs and measures: when results arrive
    slower than those times say, the estimate follows the arrival rate since the first result."""
    from ballplate_cli.sweep_engine.progress import Progress

    p = Progress("off", total=12, done=0)
    p.start(12, "loky", "2", workers=2)
    p.advance("stable", 0.01)  # the first result: the clock of the rate starts here
    p._first_t -= 10.0  # ... 10 s ago; since then two more results arrived
    p.advance("stable", 0.01)
    p.advance("stable", 0.01)
    assert p.remaining_s() == pytest.approx(10.0 / 2 * 9, rel=1e-3)  # 5 s a result x 9 left
    assert p.remaining_s() > 0.01 * 9 / 2  # the wall times alone would say under a second
