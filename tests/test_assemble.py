"""The assembled loop's first-call lock (:func:`ballplate_cli.loop.assemble.first_call_lock`):
parallel processes compile one loop once per machine."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest
from filelock import FileLock, Timeout

from ballplate_cli.loop.assemble import first_call_lock

ROOT = Path(__file__).resolve().parents[1]


class _FakeDispatcher:
    def __init__(self):
        self.signatures = []


def test_the_first_call_holds_the_lock_and_later_calls_take_none(tmp_path, monkeypatch):
    monkeypatch.setenv("BALLPLATE_CACHE_DIR", str(tmp_path))
    module = types.SimpleNamespace(__name__="ballplate_loop_test", run=_FakeDispatcher())
    lock_path = tmp_path / "kernels" / ".ballplate_loop_test.run.lock"
    with first_call_lock(module, "run"):
        assert lock_path.exists()
        with pytest.raises(Timeout):  # another process (here: another lock object) must wait
            FileLock(str(lock_path)).acquire(timeout=0)
        module.run.signatures.append("compiled")
    FileLock(str(lock_path)).acquire(timeout=0)  # released after the first call
    lock_path.unlink()
    with first_call_lock(module, "run"):  # compiled already: no lock taken
        assert not lock_path.exists()


_SCRIPT = """
import json, sys
from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import _inputs, simulate
scn = make_scenario(kind="integral", period=1.0, duration=0.004)
simulate(scn)
fn = assemble(_inputs(scn)["slots"]).run_adaptive
print(json.dumps({"hits": sum(fn.stats.cache_hits.values()),
                  "misses": sum(fn.stats.cache_misses.values())}))
"""


@pytest.mark.slow  # compiles one loop from scratch
def test_two_processes_compile_a_new_loop_once(tmp_path):
    env = dict(os.environ, BALLPLATE_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([sys.executable, "-c", _SCRIPT], env=env, stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    stats = [json.loads(p.communicate(timeout=600)[0].strip().splitlines()[-1]) for p in procs]
    assert sorted(s["misses"] for s in stats) == [0, 1], stats
    assert sorted(s["hits"] for s in stats) == [0, 1], stats


def test_warm_up_announces_only_a_real_compilation(monkeypatch):
    """Loading cached loops is quiet however long it takes; a loop that is not in the cache is
    announced with how many loops compile."""
    from ballplate_cli import warmup

    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"])  # compiled and cached now
    said: list[str] = []
    warmup.warm_up(echo=said.append, threshold=0.0, kinds=["feedforward"])
    assert said == []
    monkeypatch.setattr(warmup, "_is_cached", lambda kind, method: False)
    warmup.warm_up(echo=said.append, threshold=0.0, kinds=["feedforward"])
    assert said and said[0].startswith("ballplate: compiling 1 simulation loop "), said


def test_warm_up_without_load_leaves_cached_loops_to_the_workers(monkeypatch):
    """A sweep whose runs go to worker processes does not load cached loops in its parent;
    a loop that is not cached is still compiled there, once."""
    from ballplate_cli import warmup

    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"])  # compiled and cached now
    ran: list[tuple[str, str]] = []
    monkeypatch.setattr(warmup, "_tiny_run", lambda kind, method: ran.append((kind, method)))
    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"], load=False)
    assert ran == []
    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"])
    assert ran == [("feedforward", "dopri5")]
    monkeypatch.setattr(warmup, "_is_cached", lambda kind, method: False)
    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"], load=False)
    assert ran == [("feedforward", "dopri5")] * 2
