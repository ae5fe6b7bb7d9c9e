"""Batches of runs per worker task (ballplate_cli.sweep_engine.pool): results still arrive run by run,
a crash or a hang inside a batch costs only that run, and every other run is done exactly once.

The batch size is fixed by monkeypatching :func:`pool.batch_size` in the parent (it is only
called there), so the batches are known: with one worker and batches of 4, runs 0-3 are the
first batch and so on.
"""

from __future__ import annotations

import time
from collections import Counter

import pytest
import sweep_fake_runner as fake

from ballplate_cli.sweep_engine import pool, run_id


def _todo(n: int) -> list[tuple[int, str, dict]]:
    cfgs = [{"controller": {"kind": "integral"}, "setpoint": {"period": 3.0 + 0.5 * i}}
            for i in range(n)]
    return [(i, run_id(c), c) for i, c in enumerate(cfgs)]


@pytest.fixture
def batches_of_4(monkeypatch):
    monkeypatch.setattr(pool, "batch_size", lambda *_args: 4)


def test_batch_size_follows_the_measured_run_time():
    assert pool.batch_size([], 100, 2) == 1  # nothing measured yet
    assert pool.batch_size([0.05] * 5, 1000, 2) == int(pool.BATCH_SECONDS / 0.05)
    assert pool.batch_size([2.0, 3.0], 1000, 2) == 1  # long runs: one at a time
    assert pool.batch_size([1e-4], 1000, 2) == pool.MAX_BATCH
    assert pool.batch_size([0.01] * 3, 16, 2) == 2  # the tail is shared out evenly


def test_results_arrive_run_by_run_not_per_batch(batches_of_4, monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_SLEEP", "0.4")
    arrivals = []
    for index, _rid, result in pool.run_pool(_todo(4), fake.fake_run, 1):
        arrivals.append((index, time.monotonic()))
        assert result["status"] == "ok"
    assert [i for i, _ in arrivals] == [0, 1, 2, 3]
    gaps = [b - a for (_, a), (_, b) in zip(arrivals, arrivals[1:])]
    assert min(gaps) > 0.25, gaps  # each run is reported when it ends, not with its batch


def test_a_crash_inside_a_batch_loses_no_finished_run(batches_of_4, monkeypatch, tmp_path):
    """Run 2 kills its worker every time; it sits in the middle of the first batch (0-3)."""
    todo = _todo(10)
    monkeypatch.setenv("SWEEP_FAKE_KILL_ON", str(todo[2][2]["setpoint"]["period"]))
    calls = tmp_path / "calls.txt"
    monkeypatch.setenv("SWEEP_FAKE_CALLS", str(calls))
    notes: list[str] = []
    got = list(pool.run_pool(todo, fake.faulty_run, 1, notify=notes.append))
    order = [index for index, _, _ in got]
    assert sorted(order) == list(range(10))  # every run once
    assert order[:2] == [0, 1]  # the runs before the crash were kept, not run again
    status = {index: result["status"] for index, _, result in got}
    assert status.pop(2) == "crashed" and set(status.values()) == {"ok"}
    per_run = Counter(calls.read_text().split())
    assert per_run[todo[2][1]] == pool.MAX_ATTEMPTS
    assert all(per_run[rid] == 1 for i, rid, _ in todo if i != 2)
    assert "unstarted runs of its batch handed out again" in notes[0]


def test_a_hang_inside_a_batch_is_stopped_and_the_rest_of_the_batch_runs(batches_of_4,
                                                                          monkeypatch, tmp_path):
    todo = _todo(6)
    monkeypatch.setenv("SWEEP_FAKE_HANG_ON", str(todo[1][2]["setpoint"]["period"]))
    calls = tmp_path / "calls.txt"
    monkeypatch.setenv("SWEEP_FAKE_CALLS", str(calls))
    t0 = time.monotonic()
    got = {index: result for index, _, result in pool.run_pool(todo, fake.faulty_run, 2,
                                                                run_timeout=3.0)}
    assert time.monotonic() - t0 < 60
    assert sorted(got) == list(range(6))
    assert got[1]["status"] == "timeout" and 3.0 <= got[1]["wall_time"] < 30
    assert all(got[i]["status"] == "ok" for i in got if i != 1)
    per_run = Counter(calls.read_text().split())  # the hung run never got to count itself
    assert per_run == {rid: 1 for i, rid, _ in todo if i != 1}


def test_interrupting_mid_batch_keeps_what_was_reported(batches_of_4, monkeypatch):
    """Closing the generator (what Ctrl-C does to the sweep) stops the workers promptly."""
    monkeypatch.setenv("SWEEP_FAKE_SLEEP", "0.3")
    gen = pool.run_pool(_todo(8), fake.fake_run, 2)
    first = next(gen)
    t0 = time.monotonic()
    gen.close()
    assert time.monotonic() - t0 < 15
    assert first[2]["status"] == "ok"


# ------------------------------------------------------------------ workers kept between sweeps

def _pids(todo, jobs=2, **kw) -> set[int]:
    return {result["pid"] for _, _, result in pool.run_pool(todo, fake.pid_run, jobs, **kw)}


def test_a_finished_sweep_leaves_its_workers_to_the_next_one(monkeypatch):
    monkeypatch.setenv("SWEEP_FAKE_SLEEP", "0.05")
    pool.stop_idle_workers()
    try:
        first = _pids(_todo(8))
        again = _pids(_todo(8))
        assert again and again <= first  # the same processes: no start-up cost again
        monkeypatch.setenv("SWEEP_FAKE_REUSE_TEST", "1")  # another environment: fresh ones
        fresh = _pids(_todo(8))
        assert not fresh & first
        gen = pool.run_pool(_todo(8), fake.pid_run, 2)
        next(gen)
        gen.close()  # an interrupted sweep keeps nothing
        assert not _pids(_todo(8)) & fresh
    finally:
        pool.stop_idle_workers()


def test_workers_started_ahead_are_prepared_first_and_run_the_next_sweep():
    pool.stop_idle_workers()
    try:
        ahead = [{"controller": {"kind": "integral"}, "setpoint": {"period": 99.0}}]
        assert pool.start_workers(fake.prepared_run, 2, ahead) == 2
        assert pool.idle_workers(fake.prepared_run) == 2
        assert pool.start_workers(fake.prepared_run, 2) == 2  # kept already: none started
        kept = {w.proc.pid for ws in pool._parked.values() for w in ws}
        assert len(kept) == 2
        results = [r for _, _, r in pool.run_pool(_todo(6), fake.prepared_run, 2)]
        assert len(results) == 6
        assert {r["pid"] for r in results} <= kept  # no worker started for the sweep itself
        for r in results:  # prepared for the configs given ahead, before its first batch
            assert r["prepared"][0] == 99.0
    finally:
        pool.stop_idle_workers()


def test_idle_workers_are_stopped(monkeypatch):
    import os

    pool.stop_idle_workers()
    monkeypatch.setattr(pool, "KEEP_IDLE_S", 0.5)
    pids = _pids(_todo(4))
    deadline = time.monotonic() + 20
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        for pid in list(alive):
            try:
                os.kill(pid, 0)
                with open(f"/proc/{pid}/stat") as fh:  # a zombie is gone too
                    if fh.read().split(")")[1].split()[0] == "Z":
                        alive.discard(pid)
            except (ProcessLookupError, FileNotFoundError):
                alive.discard(pid)
    assert not alive, "idle workers still running after KEEP_IDLE_S"


def test_workers_kept_after_a_sweep_are_counted_and_exit_at_once_when_stopped():
    pool.stop_idle_workers()
    assert pool.idle_workers(fake.fake_run) == 0
    results = list(pool.run_pool(_todo(4), fake.fake_run, 2))
    assert len(results) == 4
    assert pool.idle_workers(fake.fake_run) == 2  # kept for the next sweep of this process
    kept = [w for ws in pool._parked.values() for w in ws]
    t0 = time.monotonic()
    pool.stop_idle_workers()
    assert time.monotonic() - t0 < 5.0  # no interpreter teardown to wait for (~0.7 s each)
    assert [w.proc.exitcode for w in kept] == [0, 0]
    assert pool.idle_workers(fake.fake_run) == 0


def test_a_sweep_worker_imports_no_table_or_figure_library():
    """What a sweep worker imports and runs (the worker module, the simulation's run function,
    one run) loads neither pandas nor matplotlib nor scipy.interpolate: each would add 0.3-0.8 s
    to every worker's start."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import ballplate_cli.sweep_engine.worker\n"
        "from ballplate_cli.runner import run_config\n"
        "cfg = {'controller': {'kind': 'feedforward'},"
        " 'setpoint': {'kind': 'rose', 'n': 2, 'd': 1, 'period': 3.0}}\n"
        "run_config.prepare([cfg])\n"
        "assert run_config(cfg)['status'] in ('stable', 'diverged', 'off_plate')\n"
        "print(sorted(m for m in ('pandas', 'matplotlib', 'scipy.interpolate') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_workers_never_given_a_run_are_stopped_at_once_even_while_starting():
    """Started ahead of a sweep that does not come (refused inputs, nothing left to run), a
    worker is killed, not asked to finish: it may still be importing for seconds."""
    pool.stop_idle_workers()
    try:
        assert pool.start_workers("sweep_fake_runner:lazy_run", 2) == 2  # by name
        procs = [w.proc for ws in pool._parked.values() for w in ws]
        t0 = time.monotonic()
        assert pool.prepare_workers(fake.lazy_run, (), 0) == 0  # the function: the same key
        assert time.monotonic() - t0 < 1.5
        assert not any(p.is_alive() for p in procs)
        assert pool.idle_workers(fake.lazy_run) == 0
        # by name or by function, the same workers: started by name, a sweep takes them
        assert pool.start_workers("sweep_fake_runner:pid_run", 2) == 2
        kept = {w.proc.pid for ws in pool._parked.values() for w in ws}
        assert {r["pid"] for _, _, r in pool.run_pool(_todo(4), fake.pid_run, 2)} <= kept
    finally:
        pool.stop_idle_workers()


def test_workers_use_one_linear_algebra_thread_unless_told_otherwise(monkeypatch):
    pool.stop_idle_workers()
    try:
        monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
        monkeypatch.setenv("OMP_NUM_THREADS", "3")  # what the user set is kept
        results = [r for _, _, r in pool.run_pool(_todo(2), fake.env_run, 2)]
        assert {r["openblas_threads"] for r in results} == {"1"}
        assert {r["omp_threads"] for r in results} == {"3"}
    finally:
        pool.stop_idle_workers()


def test_a_run_function_without_a_name_still_runs_and_keeps_its_workers():
    import functools

    pool.stop_idle_workers()
    try:
        run = functools.partial(fake.pid_run)  # picklable, but no __qualname__
        first = {r["pid"] for _, _, r in pool.run_pool(_todo(4), run, 2)}
        assert len(first) >= 1 and pool.idle_workers(run) == 2
    finally:
        pool.stop_idle_workers()
