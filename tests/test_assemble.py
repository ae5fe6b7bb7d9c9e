"""The assembled loop's first-call lock (:func:`ballplate_cli.loop.assemble.first_call_lock`):
parallel processes compile one loop once per machine."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from filelock import FileLock, Timeout

from ballplate_cli.loop.assemble import _signals_deferred, first_call_lock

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
from ballplate_cli.loop.simulation import loop_inputs, simulate
scn = make_scenario(kind="integral", period=1.0, duration=0.004)
simulate(scn)
fn = assemble(loop_inputs(scn)[0]).kernel.run_adaptive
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


_LEAN_LOAD_SCRIPT = """
import json, sys
import numpy as np
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
traj = simulate(make_scenario(kind="feedforward", period=2.0, duration=0.3))
out = {"state": traj.state.tolist(), "torque": traj.torque.tolist(), "status": traj.status,
       "registries_loaded": "numba.np.arraymath" in sys.modules}
import user_kernel  # a user's own cached numba function (not the package's): numba's own load
out["user_loaded"] = float(user_kernel.twice(2.0))
out["user_hits"] = sum(user_kernel.twice.stats.cache_hits.values())
out["registries_after_user_load"] = "numba.np.arraymath" in sys.modules
from numba import njit
out["compiled_later"] = float(njit(lambda n: np.sum(np.arange(n) * 1.0))(5))
print(json.dumps(out))
"""

_USER_KERNEL = """
from numba import njit


@njit(cache=True)
def twice(x):
    return 2.0 * x
"""


def test_cached_code_loads_without_numbas_compiler_and_runs_the_same(tmp_path):
    """A process that finds the package's code in the on-disk cache loads it without importing
    numba's implementations (the lean cache load), runs bit for bit as this process does, and
    can still compile something new afterwards (the compiler then loads what it needs). Numba
    code that is not the package's (a user's own cached function) loads by numba's own path."""
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import simulate

    here = simulate(make_scenario(kind="feedforward", period=2.0, duration=0.3))  # cached now
    (tmp_path / "user_kernel.py").write_text(_USER_KERNEL)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(tmp_path)]))
    subprocess.run([sys.executable, "-c", "import user_kernel; user_kernel.twice(1.0)"], env=env,
                   check=True, timeout=600)  # the user's function compiled and cached
    res = subprocess.run([sys.executable, "-c", _LEAN_LOAD_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    there = json.loads(res.stdout.strip().splitlines()[-1])
    assert there["status"] == here.status == "stable"
    assert np.array_equal(np.array(there["state"]), here.state)
    assert np.array_equal(np.array(there["torque"]), here.torque)
    assert not there["registries_loaded"]
    assert there["user_loaded"] == 4.0 and there["user_hits"] == 1
    assert there["registries_after_user_load"]
    assert there["compiled_later"] == 10.0


def test_warm_up_announces_only_a_real_compilation(monkeypatch):
    """Loading cached loops is quiet however long it takes; a loop that is not in the cache is
    announced with how many loops compile."""
    from ballplate_cli import warmup

    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"])  # compiled and cached now
    said: list[str] = []
    warmup.warm_up(echo=said.append, threshold=0.0, kinds=["feedforward"])
    assert said == []
    monkeypatch.setattr(warmup, "_cold_parts", lambda kind, method: {f"{kind}:law"})
    warmup.warm_up(echo=said.append, threshold=0.0, kinds=["feedforward", "integral"])
    assert said and said[0].startswith("ballplate: compiling 2 simulation kernels "), said


def test_one_compiled_loop_serves_every_combination_of_components():
    """The loop compiles once whatever fills its slots; a new combination of components that
    are compiled already compiles nothing."""
    from ballplate_cli.loop.assemble import assemble
    from ballplate_cli.loop.hardware import HardwareSpec
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.loop.simulation import loop_inputs, simulate

    barrier = dict(hardware=HardwareSpec(edge="barrier"))
    a = make_scenario(kind="feedforward", period=1.0, duration=0.004, **barrier)
    b = make_scenario(kind="integral", period=1.0, duration=0.004)
    for scn in (a, b):
        assert simulate(scn).status == "stable"
    new = make_scenario(kind="integral", period=1.0, duration=0.004, **barrier)
    loops = [assemble(loop_inputs(s)[0]) for s in (a, b, new)]
    assert len({lp.slots for lp in loops}) == 3
    assert loops[2].cold_parts("run_adaptive") == set()
    assert simulate(new).status == "stable"
    assert len({id(lp.kernel) for lp in loops}) == 1
    assert len(loops[0].kernel.run_adaptive.signatures) == 1


def test_a_component_depends_on_the_sources_it_imports_and_on_no_others():
    from ballplate_cli.loop.assemble import PACKAGE_DIR, source_closure

    names = {str(p.relative_to(PACKAGE_DIR)) for p in source_closure("ballplate_cli.control.feedforward")}
    assert {"control/feedforward.py", "control/base.py", "control/lqr.py", "model/params.py"} <= names
    assert not any(n.startswith(("hardware/", "study/", "loop/")) for n in names), names
    kernel = {str(p.relative_to(PACKAGE_DIR)) for p in source_closure("ballplate_cli.loop.kernel")}
    assert kernel == {"loop/kernel.py", "loop/slots.py", "model/state.py", "setpoints/compiled.py"}


def test_import_scanning_finds_relative_parenthesized_and_function_level_imports(tmp_path):
    from ballplate_cli.loop.assemble import _imported_package_modules

    src = tmp_path / "mod.py"
    src.write_text("import numpy as np\n"
                   "from ballplate_cli.model.params import (\n    PlantParameters,\n    THESIS,\n)\n"
                   "def f():\n    from ..setpoints import compiled\n    import ballplate_cli.hardware.edges\n"
                   "# from ballplate_cli.study import nothing (a comment is not an import)\n")
    found = _imported_package_modules("ballplate_cli.control.mod", src)
    assert found == {"ballplate_cli.model.params", "ballplate_cli.setpoints",
                     "ballplate_cli.setpoints.compiled", "ballplate_cli.hardware.edges"}, found


def test_an_edited_component_gets_a_new_compiled_module(tmp_path, monkeypatch):
    """The generated module's name hashes the component's source: an edit can never run stale
    machine code."""
    from ballplate_cli.loop import assemble as asm

    monkeypatch.setenv("BALLPLATE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.syspath_prepend(str(tmp_path))
    comp = tmp_path / "my_actuator_for_test.py"
    body = ("from numba import njit\n\n\n@njit(cache=True)\n"
            "def act(u_cmd, x, ap, u):\n    u[0] = {g} * u_cmd[0]\n    u[1] = u_cmd[1]\n")
    comp.write_text(body.format(g="1.0"))
    first = asm.SlotFunction("actuator", "my_actuator_for_test", "act").module_name
    asm.source_closure.cache_clear()
    comp.write_text(body.format(g="2.0"))
    monkeypatch.delitem(asm.sys.modules, "my_actuator_for_test")  # a new process would import it anew
    second = asm.SlotFunction("actuator", "my_actuator_for_test", "act").module_name
    assert first != second and first.startswith("ballplate_slot_actuator_")
    import numpy as np

    fn = asm.sys.modules[second].actuator
    u = np.zeros(2)
    fn.compile(asm.SLOT_BY_NAME["actuator"].signature.args)
    fn(np.array([1.0, 1.0]), np.zeros(8), np.zeros(1), u)
    assert u.tolist() == [2.0, 1.0]


def test_the_loop_calls_a_component_by_its_compiled_address():
    """Numba's lookup gives a slot function's own compiled address (the direct call), not only
    its C wrapper's."""
    from numba.experimental import function_type as ft

    from ballplate_cli.loop.assemble import SLOT_BY_NAME, slot_function

    fn = slot_function("actuator", "ballplate_cli.loop.components", "saturate")
    sig = SLOT_BY_NAME["actuator"].signature
    jit, wrapper = ft._get_jit_address(fn, sig), ft._get_wrapper_address(fn, sig)
    assert jit > 0 and wrapper > 0 and jit != wrapper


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
    monkeypatch.setattr(warmup, "_cold_parts", lambda kind, method: {f"{kind}:law"})
    warmup.warm_up(echo=lambda m: None, kinds=["feedforward"], load=False)
    assert ran == [("feedforward", "dopri5")] * 2


def test_ctrl_c_during_a_compilation_is_delivered_when_it_ends():
    """Numba compiles through ctypes callbacks, where a KeyboardInterrupt is dropped; inside a
    compilation's lock the signal waits and is delivered (as KeyboardInterrupt) at its end."""
    import os
    import signal
    import time

    reached_end = False
    with pytest.raises(KeyboardInterrupt):
        with _signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # a handler that raised would have raised by now
            reached_end = True
    assert reached_end
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


@pytest.mark.parametrize("case", [
    dict(kind="feedforward", period=6.0, duration=3.0),
    dict(kind="sliding_mode", period=6.0, duration=3.0, method="rk4", dt=1e-3),
    dict(kind="integral", period=6.0, duration=3.0, method="rk2", dt=5e-4),
    dict(kind="feedforward", period=6.0, duration=2.0, sample_rate=200.0),
    dict(kind="feedforward", period=6.0, duration=2.0, sample_rate=200.0, method="rk4", dt=1e-3),
])
def test_a_stateless_law_records_the_same_points_without_being_called_again(case):
    """A law that declares itself stateless is recorded from the evaluation that reached each
    point (the step's last stage, or a fixed step's first) instead of being called there again:
    every recorded array, the status and the count of evaluations are the same bit for bit as
    with the law called again. A poke and a torque pulse land inside steps, so the points right
    after an event (whose outputs must be evaluated afresh) and the applied torque recorded
    without the pulse's disturbance torque are among those compared."""
    import dataclasses

    import numpy as np

    from ballplate_cli.loop import simulation
    from ballplate_cli.loop.assemble import Loop, assemble
    from ballplate_cli.loop.scenario import make_scenario

    scn = make_scenario(**case)
    events = ({"kind": "poke", "time": 0.7003, "velocity": [0.2, -0.1]},
              {"kind": "torque_pulse", "time": 1.2001, "duration": 0.1502, "torque": [0.3, -0.2]})
    scn = dataclasses.replace(scn, hardware=dataclasses.replace(scn.hardware, disturbances=events))
    loop = assemble(simulation.loop_inputs(scn)[0])
    assert loop.stateless
    again = Loop(loop.slots)
    again.stateless = False
    runs = []
    for lp in (loop, again):
        orig = simulation.assemble
        simulation.assemble = lambda slots, lp=lp: lp
        try:
            runs.append(simulation.simulate(scn))
        finally:
            simulation.assemble = orig
    a, b = runs
    assert a.status == b.status and a.meta["nfev"] == b.meta["nfev"]
    for name in ("t", "state", "integral", "torque", "torque_cmd", "torque_ff", "torque_fb", "sliding"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_only_controllers_that_say_so_have_a_stateless_law():
    from ballplate_cli.control import registry
    from ballplate_cli.control.base import law_is_stateless

    stateless = {e.kind for e in registry.entries() if law_is_stateless(e.module)}
    # the orbit MPC warm-starts from its last solution and keeps its recovery plan in cp
    assert "orbit_mpc" not in stateless
    assert {"integral", "sliding_mode", "feedforward", "feedforward_off", "optimal_tracking"} <= stateless
    assert not law_is_stateless("ballplate_cli.loop.components")  # says nothing: not stateless
