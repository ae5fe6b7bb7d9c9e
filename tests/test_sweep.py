"""Tests of ballplate_cli.sweep_engine.sweep: spec parsing, expansion, ids, and resilient execution.

The execution tests use the fake runner in ``tests/sweep_fake_runner.py`` (importable in loky
and dask worker processes) and real process pools: joblib/loky with 2 workers and a real
``dask.distributed.LocalCluster`` with 2 worker processes. Interruption tests run a sweep in a
subprocess and send it SIGINT (Ctrl-C) or SIGKILL.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import sweep_fake_runner as fake
from child_signals import default_sigint

from ballplate_cli.sweep_engine import (
    canonical_json,
    expand,
    get_dotted,
    parse_grid,
    parse_periods,
    read_records,
    run_id,
    run_sweep,
    set_dotted,
    varying_fields,
)

TESTS_DIR = Path(__file__).resolve().parent
REPO_ROOT = TESTS_DIR.parent
SWEPT = ["controller.kind", "setpoint.period"]

BASE = {
    "plant": {"model": "decoupled", "params": {"m_b": 0.225}},
    "controller": {"kind": "integral", "gain": 1.0},
    "setpoint": {"kind": "circle", "radius": 0.1, "period": 5.0},
    "fake": {"fail_on": 4.0, "raise_on": 3.5},
}


def _axes(periods="3:5:0.5"):
    return [
        ("controller.kind", ["integral", "sliding_mode"]),
        ("setpoint.period", parse_periods(periods)),
    ]


def _configs(periods="3:5:0.5"):
    return expand(BASE, _axes(periods))


def _subprocess_env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(TESTS_DIR), str(REPO_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    env.update(extra)
    return env


def _jsonl_ids(path):
    ids = []
    for line in Path(path).read_text().splitlines():
        ids.append(json.loads(line)["run_id"])
    return ids


# ------------------------------------------------------------------------------ parse_periods


def test_parse_periods_default_step_inclusive():
    p = parse_periods("3:10")
    assert len(p) == 29
    assert p[0] == 3.0 and p[1] == 3.25 and p[-1] == 10.0
    assert all(isinstance(v, float) for v in p)


def test_parse_periods_explicit_step_is_exact_decimal():
    assert parse_periods("3:10:0.5") == [3.0 + 0.5 * k for k in range(15)]
    # decimal arithmetic: 3.1, 3.2 ... are the float literals, no 3.3000000000000003
    assert parse_periods("3:4:0.1") == [3.0, 3.1, 3.2, 3.3, 3.4, 3.5, 3.6, 3.7, 3.8, 3.9, 4.0]
    # stop not on the grid: last value is the largest grid point below it
    assert parse_periods("3:4:0.3") == [3.0, 3.3, 3.6, 3.9]
    assert parse_periods("6:6") == [6.0]


def test_parse_periods_lists():
    assert parse_periods("3,3.5,4") == [3.0, 3.5, 4.0]
    assert parse_periods(" 6 ") == [6.0]
    assert parse_periods("4, 3 ,1e1") == [4.0, 3.0, 10.0]


@pytest.mark.parametrize(
    "spec, match",
    [
        ("10:3", "less than start"),
        ("3:10:0", "step must be > 0"),
        ("3:10:-0.5", "step must be > 0"),
        ("3:abc", "'abc' is not a number"),
        ("x,2", "'x' is not a number"),
        ("", "empty period spec"),
        ("3,,4", "empty list item"),
        ("1:2:3:4", "expected start:stop"),
        ("0,1", "must be > 0"),
        ("-1:2", "must be > 0"),
        ("3:5,6", "either"),
        ("nan", "not finite"),
        ("3:1e9:1e-6", "exceed the limit"),
    ],
)
def test_parse_periods_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        parse_periods(spec)


# ------------------------------------------------------------------------------ parse_grid


def test_parse_grid_strings():
    assert parse_grid("controller.kind=integral,sliding_mode") == (
        "controller.kind",
        ["integral", "sliding_mode"],
    )


def test_parse_grid_yaml_scalars():
    field, values = parse_grid("a.b=1, 2.5,1e-3,-4,true,False,null,on,'1,2',\"x\",010,[1, 2],.inf")
    assert field == "a.b"
    assert values == [1, 2.5, 0.001, -4, True, False, None, "on", "1,2", "x", 10, [1, 2], math.inf]
    assert [type(v) for v in values[:6]] == [int, float, float, int, bool, bool]


@pytest.mark.parametrize(
    "spec, match",
    [
        ("controller.kind", "expected field=value"),
        ("=1,2", "bad field name"),
        ("a b=1", "bad field name"),
        ("a..b=1", "bad field name"),
        ("a=", "no values"),
        ("a=1,,2", "empty value"),
        ("a='x", "unterminated quote"),
        ("a=[1,2", "unbalanced"),
    ],
)
def test_parse_grid_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        parse_grid(spec)


# ------------------------------------------------------------------------------ dotted access


def test_set_dotted_deep_copies_and_creates():
    base = {"a": {"b": {"c": 1}, "l": [1, 2]}}
    out = set_dotted(base, "a.b.c", 2)
    assert out == {"a": {"b": {"c": 2}, "l": [1, 2]}}
    assert base == {"a": {"b": {"c": 1}, "l": [1, 2]}}
    out["a"]["l"].append(3)
    assert base["a"]["l"] == [1, 2]  # no shared sub-objects
    assert set_dotted(base, "x.y", "new")["x"] == {"y": "new"}
    with pytest.raises(TypeError, match="not a mapping"):
        set_dotted(base, "a.b.c.d", 1)


def test_get_dotted():
    cfg = {"a": {"b": {"c": 1}}}
    assert get_dotted(cfg, "a.b.c") == 1
    assert get_dotted(cfg, "a.b") == {"c": 1}
    assert get_dotted(cfg, "a.x", None) is None
    with pytest.raises(KeyError, match="a.x.y"):
        get_dotted(cfg, "a.x.y")
    with pytest.raises(KeyError):
        get_dotted(cfg, "a.b.c.d")


# ------------------------------------------------------------------------------ expand / ids


def test_expand_order_and_independence():
    cfgs = _configs()
    assert len(cfgs) == 2 * 5
    got = [(c["controller"]["kind"], c["setpoint"]["period"]) for c in cfgs]
    assert got == [(k, p) for k in ["integral", "sliding_mode"] for p in [3.0, 3.5, 4.0, 4.5, 5.0]]
    assert cfgs == _configs()  # deterministic
    cfgs[0]["plant"]["params"]["m_b"] = 99
    assert cfgs[1]["plant"]["params"]["m_b"] == 0.225
    assert BASE["plant"]["params"]["m_b"] == 0.225
    assert BASE["setpoint"]["period"] == 5.0
    assert expand(BASE, []) == [BASE]
    with pytest.raises(ValueError, match="no values"):
        expand(BASE, [("setpoint.period", [])])
    with pytest.raises(ValueError, match="more than one axis"):
        expand(BASE, [("a", [1]), ("a", [2])])


def test_run_id_canonical_form_is_pinned():
    cfg = {"b": 1.5, "a": {"y": True, "x": "s", "z": None}, "n": [1, 2.25]}
    text = '{"a":{"x":"s","y":true,"z":null},"b":1.5,"n":[1,2.25]}'
    assert canonical_json(cfg) == text
    assert run_id(cfg) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert len(run_id(cfg)) == 16


def test_run_id_normalization():
    a = {"x": {"p": 6.0, "q": [1, 2]}, "k": "integral"}
    b = {"k": "integral", "x": {"q": (1, 2), "p": 6}}  # other order, tuple, int
    assert run_id(a) == run_id(b)
    assert run_id({"v": np.float64(0.1), "w": np.int64(3)}) == run_id({"v": 0.1, "w": 3})
    assert run_id({"v": 0.1}) != run_id({"v": 0.1 + 1e-16 * 2})  # repr-distinct floats differ
    assert run_id({"v": True}) != run_id({"v": 1})
    assert run_id({"v": "1"}) != run_id({"v": 1})
    ids = [run_id(c) for c in _configs()]
    assert len(set(ids)) == len(ids)
    with pytest.raises(TypeError):
        run_id({"v": object()})


def test_run_ids_stable_across_processes():
    ids = [run_id(c) for c in _configs()]
    code = textwrap.dedent(
        """
        import json, sys
        from ballplate_cli.sweep_engine import expand, run_id
        base, axes = json.loads(sys.stdin.read())
        print(json.dumps([run_id(c) for c in expand(base, [tuple(a) for a in axes])]))
        """
    )
    for seed in ("0", "12345"):
        proc = subprocess.run(
            [sys.executable, "-c", code],
            input=json.dumps([BASE, _axes()]),
            capture_output=True,
            text=True,
            env=_subprocess_env(PYTHONHASHSEED=seed),
            check=True,
        )
        assert json.loads(proc.stdout) == ids


def test_varying_fields():
    assert varying_fields(_configs()) == ["controller.kind", "setpoint.period"]
    assert varying_fields([BASE]) == []


def test_a_field_that_differs_only_in_a_later_config_varies_and_order_is_first_appearance():
    cfgs = [{"a": 1, "b": {"c": 2.0}}, {"a": 1, "b": {"c": 2}}, {"a": 1, "b": {"c": 2, "d": [1]}},
            {"a": True, "b": {"c": 2}}]
    assert varying_fields(cfgs) == ["a", "b.d"]
    assert varying_fields([{"b": {"c": 1}}, {"b": {}}]) == ["b.c", "b"]  # an empty mapping is a leaf


@pytest.mark.parametrize("a, b, differ", [
    (6, 6.0, False), (np.float64(0.5), 0.5, False), (float("nan"), float("nan"), False),
    (True, 1, True), (0, False, True), (None, "<missing>", True), ([1, 2], (1.0, 2), False),
    ([{"a": 1}], [{"a": 1.0}], False), ([1], 1, True), (float("inf"), float("-inf"), True),
    ("1", 1, True), (1e300, 1e300, False), (0.1, 1 / 10, False), (0.1, 0.2, True),
    (-0.0, 0.0, False), (2.5, 2.5000000000000004, True),
])
def test_a_field_varies_exactly_when_its_canonical_json_differs(a, b, differ):
    from ballplate_cli.sweep_engine.grid import _canonical

    by_json = (json.dumps(_canonical(a), sort_keys=True)
               != json.dumps(_canonical(b), sort_keys=True))
    assert by_json == differ
    assert (varying_fields([{"x": a}, {"x": b}]) == ["x"]) == differ
    assert varying_fields([{"x": a}, {"y": 1}]) == ["x", "y"]  # a missing field differs


# ------------------------------------------------------------------------------ execution


def _check_table(df, configs):
    assert list(df.columns[:3]) == ["run_id", *SWEPT]
    assert list(df.columns[3:6]) == ["status", "failure_time", "lsed_normalized"]
    assert df.columns[-1] == "wall_time"
    assert list(df["run_id"]) == [run_id(c) for c in configs]  # expansion order
    for row, cfg in zip(df.itertuples(index=False), configs):
        period = cfg["setpoint"]["period"]
        assert row[1] == cfg["controller"]["kind"] and row[2] == period
        if period == 3.5:
            assert row.status == "error"
            assert row.error == "ValueError: boom at period 3.5"
            assert math.isnan(row.lsed_normalized)
        elif period == 4.0:
            assert row.status == "failed" and row.failure_time == 10.0
        else:
            assert row.status == "ok" and math.isnan(row.failure_time)
            assert row.lsed_normalized == pytest.approx(
                fake.expected_lsed(period, cfg["controller"]["kind"])
            )


@pytest.fixture(scope="module")
def dask_cluster():
    from dask.distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    try:
        yield cluster
    finally:
        cluster.close()


def test_backends_give_identical_tables(tmp_path, dask_cluster):
    cfgs = _configs()
    tables = {
        "serial": run_sweep(cfgs, fake.fake_run, tmp_path / "serial", backend="serial",
                            swept_fields=SWEPT, progress=False),
        "loky": run_sweep(cfgs, fake.fake_run, tmp_path / "loky", backend="loky", jobs=2,
                          swept_fields=SWEPT, progress=False),
        "dask": run_sweep(cfgs, fake.fake_run, tmp_path / "dask", backend="dask",
                          scheduler=dask_cluster.scheduler_address, swept_fields=SWEPT,
                          progress=False),
    }  # fmt: skip
    reference = tables["serial"].drop(columns="wall_time")
    for name, df in tables.items():
        _check_table(df, cfgs)
        pd.testing.assert_frame_equal(df.drop(columns="wall_time"), reference, obj=name)
        # runs.csv holds the same table; records.jsonl one complete line per run
        on_disk = pd.read_csv(tmp_path / name / "runs.csv")
        pd.testing.assert_frame_equal(on_disk.drop(columns="wall_time"), reference, obj=name)
        lines = (tmp_path / name / "records.jsonl").read_text().splitlines()
        assert len(lines) == len(cfgs)
        for line in lines:
            rec = json.loads(line)
            assert set(SWEPT) <= rec.keys() and "status" in rec and "wall_time" in rec
        assert sorted(p.name for p in (tmp_path / name).iterdir()) == [
            ".sweep.lock", "configs.jsonl", "records.jsonl", "runs.csv",
        ]  # fmt: skip  (configs.jsonl: every run's config, for `ballplate show` / `rerun`)


def test_swept_fields_default_and_duplicate_configs(tmp_path):
    cfgs = _configs("3,4")
    df = run_sweep(cfgs + cfgs[:2], fake.fake_run, tmp_path, backend="serial", progress=False)
    assert list(df.columns[:3]) == ["run_id", *SWEPT]
    assert len(df) == 4 and df["run_id"].is_unique


def _with_calls_file(cfgs, calls):
    # via the config, not the environment: reused loky workers keep their old environment
    return [set_dotted(c, "fake.calls", str(calls)) for c in cfgs]


def test_resume_skips_recorded_runs(tmp_path):
    calls = tmp_path / "calls.txt"
    cfgs = _with_calls_file(_configs(), calls)
    out = tmp_path / "out"
    run_sweep(cfgs[:4], fake.fake_run, out, backend="serial", swept_fields=SWEPT, progress=False)
    assert len(calls.read_text().split()) == 4
    calls.unlink()
    df = run_sweep(cfgs, fake.fake_run, out, backend="loky", jobs=2, swept_fields=SWEPT,
                   progress=False)  # fmt: skip
    ran = calls.read_text().split()
    assert sorted(ran) == sorted(run_id(c) for c in cfgs[4:])
    _check_table(df, cfgs)
    ids = _jsonl_ids(out / "records.jsonl")
    assert sorted(ids) == sorted(run_id(c) for c in cfgs)
    # a third call runs nothing and gives the same table
    calls.unlink()
    again = run_sweep(cfgs, fake.fake_run, out, backend="serial", swept_fields=SWEPT,
                      progress=False)  # fmt: skip
    assert not calls.exists()
    pd.testing.assert_frame_equal(again, df)
    # duplicated records (e.g. from an older, buggy writer) never give duplicate rows
    with open(out / "records.jsonl", "a") as fh:
        fh.write((out / "records.jsonl").read_text())
    again = run_sweep(cfgs, fake.fake_run, out, backend="serial", swept_fields=SWEPT,
                      progress=False)  # fmt: skip
    assert len(again) == len(cfgs) and again["run_id"].is_unique
    assert len(pd.read_csv(out / "runs.csv")) == len(cfgs)


def test_errors_become_rows_and_can_be_retried(tmp_path):
    calls = tmp_path / "calls.txt"
    cfgs = _with_calls_file(_configs("3,3.5,4"), calls)
    df = run_sweep(cfgs, fake.fake_run, tmp_path, backend="loky", jobs=2, swept_fields=SWEPT,
                   progress=False)  # fmt: skip
    assert list(df["status"]) == ["ok", "error", "failed"] * 2
    assert (df.loc[df["status"] == "error", "error"] == "ValueError: boom at period 3.5").all()
    assert (df.loc[df["status"] == "error", "wall_time"] >= 0).all()
    # retry_errors reruns only the error rows, still one row per run
    calls.unlink()
    df2 = run_sweep(cfgs, fake.fake_run, tmp_path, backend="serial", swept_fields=SWEPT,
                    progress=False, retry_errors=True)  # fmt: skip
    assert sorted(calls.read_text().split()) == sorted(run_id(c) for c in cfgs[1::3])
    assert len(df2) == len(cfgs) and df2["run_id"].is_unique
    # a run_fn that returns something else than a dict is an error row too
    bad = run_sweep(cfgs[:1], fake.not_a_dict, tmp_path / "bad", backend="serial", progress=False)
    assert bad.loc[0, "status"] == "error" and "must return a dict" in bad.loc[0, "error"]


def test_partial_last_line_is_ignored_and_repaired(tmp_path):
    cfgs = _configs("3,4,4.5")
    out = tmp_path / "out"
    run_sweep(cfgs[:2], fake.fake_run, out, backend="serial", progress=False)
    rec = out / "records.jsonl"
    text = rec.read_text()
    missing = run_id(cfgs[2])
    rec.write_text(text + '{"run_id":"' + missing + '","controller.kind":"integ')  # torn write
    assert [r["run_id"] for r in read_records(rec)] == [run_id(c) for c in cfgs[:2]]
    df = run_sweep(cfgs, fake.fake_run, out, backend="serial", swept_fields=SWEPT, progress=False)
    assert list(df["run_id"]) == [run_id(c) for c in cfgs]
    lines = rec.read_text().splitlines()
    assert len(lines) == len(cfgs)
    assert all(json.loads(line) for line in lines)  # the torn line is gone, no glued lines


def test_lock_rejects_concurrent_sweep(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    from ballplate_cli.sweep_engine import SweepLockedError

    (tmp_path / ".sweep.lock").touch()
    with open(tmp_path / ".sweep.lock") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(SweepLockedError):
            run_sweep(_configs("3"), fake.fake_run, tmp_path, backend="serial", progress=False)
    run_sweep(_configs("3"), fake.fake_run, tmp_path, backend="serial", progress=False)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        run_sweep([], fake.fake_run, tmp_path, backend="threads")
    with pytest.raises(ValueError, match="jobs"):
        run_sweep([], fake.fake_run, tmp_path, jobs=0)
    with pytest.raises(ValueError, match="progress"):
        run_sweep([], fake.fake_run, tmp_path, progress="loud")
    empty = run_sweep([], fake.fake_run, tmp_path / "e", backend="serial", progress=False)
    assert len(empty) == 0 and "status" in empty.columns


def test_progress_log_lines(tmp_path, capsys):
    cfgs = _configs("3:7.5:0.5")  # 20 runs
    run_sweep(cfgs, fake.fake_run, tmp_path / "a", backend="serial", progress=True)
    err = capsys.readouterr().err.splitlines()  # stderr is not a terminal under pytest
    assert err[0] == "sweep: 20 runs, backend serial, jobs 1"
    assert len(err) == 1 + 9 + 1  # every 10 % and the final line
    assert err[1].startswith("sweep: 2/20 runs done, ") and "remaining" in err[1]
    assert err[-1].startswith("sweep: 20/20 runs done, ") and "runs.csv" in err[-1]
    assert "(2 errors)" in err[-1]  # period 3.5 for both controllers
    run_sweep(cfgs, fake.fake_run, tmp_path / "b", backend="serial", progress=False)
    assert capsys.readouterr().err == ""
    run_sweep(cfgs, fake.fake_run, tmp_path / "c", backend="serial", progress="rich")
    assert "20/20" in capsys.readouterr().err
    run_sweep(cfgs[:1], fake.fake_run, tmp_path / "d", backend="serial", progress=True)
    assert capsys.readouterr().err.splitlines()[0] == "sweep: 1 run, backend serial, jobs 1"


# ------------------------------------------------------------------------------ interruption

SCRIPT = """
import sys
from ballplate_cli.sweep_engine import expand, parse_periods, run_sweep
from sweep_fake_runner import fake_run

base = {"setpoint": {"period": 1.0}, "controller": {"kind": "integral"}}
axes = [("controller.kind", ["integral", "sliding_mode"]),
        ("setpoint.period", parse_periods("3:7.75"))]
try:
    run_sweep(expand(base, axes), fake_run, sys.argv[1], backend="loky", jobs=2,
              progress="log", csv_interval=0.2)
except KeyboardInterrupt:
    sys.exit(130)
"""
N_SCRIPT_RUNS = 2 * 20


def _script_ids():
    base = {"setpoint": {"period": 1.0}, "controller": {"kind": "integral"}}
    axes = [("controller.kind", ["integral", "sliding_mode"]),
            ("setpoint.period", parse_periods("3:7.75"))]  # fmt: skip
    return [run_id(c) for c in expand(base, axes)]


def _start_script(tmp_path, out, calls, sleep):
    script = tmp_path / "sweep_script.py"
    script.write_text(SCRIPT)
    env = _subprocess_env(SWEEP_FAKE_SLEEP=str(sleep), SWEEP_FAKE_CALLS=str(calls))
    err = open(tmp_path / f"stderr_{time.monotonic_ns()}.txt", "w+")
    proc = subprocess.Popen(
        [sys.executable, str(script), str(out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=err,
        start_new_session=True,  # own process group: we can signal/clean it like a terminal job
        preexec_fn=default_sigint,
    )
    return proc, err


def _wait_for_records(path, n, proc, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"sweep subprocess exited early with {proc.returncode}")
        time.sleep(0.02)
    raise AssertionError("timed out waiting for records")


def _finish_and_check(tmp_path, out, calls, n_before):
    """Rerun the script to completion and check that nothing is lost or duplicated."""
    calls.unlink(missing_ok=True)
    proc, err = _start_script(tmp_path, out, calls, sleep=0)
    assert proc.wait(timeout=60) == 0
    err.seek(0)
    assert f"{n_before} already done" in err.read()
    expected = _script_ids()
    rerun = calls.read_text().split() if calls.exists() else []
    assert len(rerun) == N_SCRIPT_RUNS - n_before  # recorded runs were skipped
    recorded = _jsonl_ids(out / "records.jsonl")
    assert sorted(recorded) == sorted(expected)  # no lost, no duplicated records
    df = pd.read_csv(out / "runs.csv")
    assert list(df["run_id"]) == expected  # all ids, once, in expansion order
    assert (df["status"] == "ok").all()


@pytest.mark.slow  # Ctrl-C of a real sweep is in test_sweep_cli; SIGKILL + resume below
def test_sigint_stops_cleanly_and_resumes(tmp_path):
    out, calls = tmp_path / "out", tmp_path / "calls.txt"
    proc, err = _start_script(tmp_path, out, calls, sleep=0.25)
    try:
        _wait_for_records(out / "records.jsonl", 4, proc)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        assert proc.wait(timeout=30) == 130
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    err.seek(0)
    message = err.read()
    assert "sweep interrupted" in message and "again to resume" in message
    n_before = len(_jsonl_ids(out / "records.jsonl"))  # every line is complete JSON
    assert 4 <= n_before < N_SCRIPT_RUNS
    assert len(pd.read_csv(out / "runs.csv")) == n_before  # table written on interrupt
    _finish_and_check(tmp_path, out, calls, n_before)


def test_sigkill_then_resume_with_torn_last_line(tmp_path):
    out, calls = tmp_path / "out", tmp_path / "calls.txt"
    proc, _ = _start_script(tmp_path, out, calls, sleep=0.25)
    try:
        _wait_for_records(out / "records.jsonl", 3, proc)
        os.kill(proc.pid, signal.SIGKILL)  # kill -9 of the sweep process only
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # orphaned loky workers of that session
    rec = out / "records.jsonl"
    n_before = len(read_records(rec))
    assert 3 <= n_before < N_SCRIPT_RUNS
    # simulate dying in the middle of a write: a torn record of a run that did not finish
    not_done = next(i for i in _script_ids() if i not in set(_jsonl_ids(rec)))
    with open(rec, "a") as fh:
        fh.write('{"run_id":"' + not_done + '","controller.kind":"sliding_mo')
    _finish_and_check(tmp_path, out, calls, n_before)
