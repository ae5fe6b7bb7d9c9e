"""Item 6: what compiling costs the user, from empty caches.

The package is copied into a temporary folder (so its numba caches are empty) and run there with
an empty ``BALLPLATE_CACHE_DIR``, in fresh processes, as on a new machine:

* ``compile_fresh_s``: the loops ``make reproduce`` needs (the three thesis controllers, ideal
  hardware, the adaptive integrator), plus the edge barrier, from nothing;
* ``compile_new_combination_s``: then, in a new process, a combination of components compiled
  before but never together (the integral controller with the edge barrier);
* ``compile_new_component_s``: then one new component (the DC motor actuator) in a new process.

Each figure is the time of the runs inside the process (tiny runs, so compiling or loading is
all of it); ``compile_import_s`` is the process's import time, not included.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.common import PACKAGE_DIR

_SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
from ballplate_cli.loop.hardware import HardwareSpec
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
t1 = time.perf_counter()
for spec in json.loads(sys.argv[1]):
    hw = HardwareSpec(**spec.pop("hardware", {}))
    assert simulate(make_scenario(period=1.0, duration=0.004, hardware=hw, **spec)).status == "stable"
print(json.dumps({"import_s": t1 - t0, "runs_s": time.perf_counter() - t1}))
"""

DC_MOTOR = {"model": "dc_motor", "dc_motor": {
    "resistance": 2.0, "inductance": 0.001, "torque_constant": 0.025, "back_emf_constant": 0.025,
    "gear_ratio": 17.68, "voltage_max": 12.0, "efficiency": 0.85, "current_max": 3.5}}

STEPS = (
    ("compile_fresh_s", [{"kind": k} for k in ("integral", "sliding_mode", "feedforward")]
     + [{"kind": "feedforward", "hardware": {"edge": "barrier"}}]),
    ("compile_new_combination_s", [{"kind": "integral", "hardware": {"edge": "barrier"}}]),
    ("compile_new_component_s", [{"kind": "feedforward", "hardware": {"actuator": DC_MOTOR}}]),
)


def bench_compile() -> dict:
    with tempfile.TemporaryDirectory(prefix="ballplate_bench_compile_") as tmp:
        root = Path(tmp)
        shutil.copytree(PACKAGE_DIR, root / "pkg" / PACKAGE_DIR.name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
        env = dict(os.environ, PYTHONPATH=str(root / "pkg"), BALLPLATE_CACHE_DIR=str(root / "cache"))
        out: dict = {"compile_note": "tiny runs in fresh processes from empty caches (package copied)"}
        imports = []
        for key, specs in STEPS:
            r = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(specs)], env=env,
                               capture_output=True, text=True, cwd=tmp)
            if r.returncode != 0:
                return {"compile_note": f"failed at {key}: " + (r.stderr or r.stdout)[-400:]}
            got = json.loads(r.stdout.strip().splitlines()[-1])
            out[key] = got["runs_s"]
            imports.append(got["import_s"])
        out["compile_import_s"] = imports
        return out
