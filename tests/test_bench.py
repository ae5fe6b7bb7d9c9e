"""The benchmark machinery (ballplate_cli.bench) in its quick mode; no timing assertions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ballplate_cli import bench
from ballplate_cli.loop import simulation as sim
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.model import plant
from ballplate_cli.model.params import PlantParameters

REQUIRED_KEYS = ("rhs_us", "run_s", "baseline_run_s", "speedup_vs_baseline", "sweep_runs_per_s_jobs1",
                 "sweep_runs_per_s_jobs2", "scaling_2_workers", "studies_warm_s", "studies_cold_s")


def _positive_finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


@pytest.fixture(scope="module")
def baseline():
    return bench.build_baseline(PlantParameters())


def test_baseline_rhs_matches_compiled_plant(baseline):
    """The solve_ivp baseline simulates the same physics as plant.coupled_rhs."""
    states, inputs = bench.random_states(50, seed=7)
    p = PlantParameters().vector()
    out = np.empty(8)
    for s, u in zip(states, inputs):
        plant.coupled_rhs(s, u, p, 0, out)
        np.testing.assert_allclose(baseline.plant_rhs(s, u), out, rtol=1e-9, atol=1e-9)


def test_baseline_closed_loop_matches_kernel(baseline):
    """The plain-Python feed-forward law + plant equals the compiled closed loop."""
    scn = make_scenario(kind="feedforward", period=6.0)
    f = baseline.make_closed_loop(scn)
    rng = np.random.default_rng(3)
    states, _ = bench.random_states(20, seed=11)
    for s in states:
        z = np.concatenate([0.2 * s, rng.uniform(-0.01, 0.01, 2)])  # torques stay mostly unsaturated
        t = float(rng.uniform(0.0, scn.duration))
        tab = scn.setpoint.table(np.array([t]))[0]
        dz = np.empty(sim.N_EXT)
        sim._closed_loop(scn.model_code, scn.kind_code, z, tab, scn.params.vector(), scn.axle_code,
                         scn.A, scn.B, scn.gains.matrix(), scn.smc_vector(), scn.params.torque_max, dz)
        np.testing.assert_allclose(f(t, z), dz, rtol=1e-9, atol=1e-9)


def test_quick_bench_writes_complete_json(tmp_path, baseline):
    out = tmp_path / "bench.json"
    res = bench.run_benchmarks(quick=True, skip_studies=True, out=out, verbose=False)
    data = json.loads(out.read_text())
    assert data == json.loads(json.dumps(res))
    for key in REQUIRED_KEYS:
        assert key in data, key
    assert set(data["rhs_us"]) == {"coupled", "decoupled", "linear"}
    for model, v in data["rhs_us"].items():
        assert _positive_finite(v), (model, v)
    for key in REQUIRED_KEYS[1:7]:
        assert _positive_finite(data[key]), (key, data[key])
    # Studies are skipped in quick mode: null, with a note saying so.
    assert data["studies_warm_s"] is None and data["studies_cold_s"] is None
    assert "skipped" in data["studies_note"]
    # The baseline's tolerance was chosen so its LSED agrees with ours.
    b = data["baseline"]
    assert b["agrees"] and b["lsed_rel_diff"] <= bench.LSED_AGREEMENT
    assert _positive_finite(b["lambdify_s"]) and b["nfev"] > 0
    assert set(data["targets"]) >= {"speedup_vs_baseline", "studies_warm_s", "scaling_2_workers"}
    assert data["targets"]["studies_warm_s"]["verdict"] == "n/a"
    text = bench.format_table(data)
    assert "PASS" in text or "MISS" in text


def test_numba_cache_files_are_package_files():
    for p in bench.numba_cache_files():
        assert p.suffix in (".nbi", ".nbc")
        assert bench.PACKAGE_DIR in p.parents
