"""The benchmark machinery (top-level ``benchmarks`` package) in its quick mode; no timing assertions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import benchmarks as bench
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


def test_baseline_closed_loop_matches_floor_rhs(baseline):
    """The plain-Python feed-forward closed loop equals the floor's compiled one (two hand-written
    versions of (3.51) + the coupled model)."""
    from benchmarks.run import _floor_rhs

    scn = make_scenario(kind="feedforward", period=6.0)
    f = baseline.make_closed_loop(scn)
    z0, _, _, p, axle, K, ff, tmax, sp = bench.floor_arguments(scn, 10)
    rng = np.random.default_rng(3)
    states, _ = bench.random_states(20, seed=11)
    tab, u, dz, ws = np.empty(12), np.empty(2), np.empty(10), np.empty(256)
    for s in states:
        z = np.concatenate([0.2 * s, rng.uniform(-0.01, 0.01, 2)])  # torques stay mostly unsaturated
        t = float(rng.uniform(0.0, scn.duration))
        _floor_rhs(t, z, p, axle, K, ff, tmax, sp, tab, u, dz, ws)
        np.testing.assert_allclose(f(t, z), dz, rtol=1e-9, atol=1e-9)


def test_floor_tracks_like_the_simulator():
    """The floor integrates the same closed loop: its LSED agrees with run_scenario's within 1 %,
    and its untimed recording variant ends where the timed loop ends."""
    from ballplate_cli.runner import run_scenario
    from benchmarks.run import floor_lsed

    scn = make_scenario(kind="feedforward", period=6.0)
    traj, m = run_scenario(scn)
    nsteps = 6000
    assert floor_lsed(scn, nsteps) == pytest.approx(m["lsed_normalized"], rel=0.01)
    args = bench.floor_arguments(scn, 500)
    Z, _ = bench.floor_trajectory(*args)
    np.testing.assert_allclose(bench.floor_loop(*args), Z[-1], rtol=0, atol=1e-14)


REFERENCE_KINDS = ("integral", "sliding_mode", "feedforward", "feedforward_off")


def _circle_config(kind: str, period: float = 4.0) -> dict:
    from ballplate_cli.config import config_from_dict

    raw = {"name": f"t_{kind}", "plant": {"model": "coupled"}, "controller": {"kind": kind, "tau": None},
           "setpoint": {"kind": "rose", "n": 1, "d": 1, "r": 0.15, "period": period}}
    return config_from_dict(raw, source="<test>").resolved()


@pytest.mark.parametrize("kind", REFERENCE_KINDS)
def test_reference_loop_matches_simulate(kind):
    """The hand-written reference loop integrates the engine's closed loop: the same dz/dt at
    random states, and the same status and normalized LSED for a whole run (one per controller
    it is written for)."""
    from ballplate_cli.config import config_from_dict
    from ballplate_cli.loop.assemble import assemble
    from ballplate_cli.loop.scenario import scenario_from_config
    from ballplate_cli.loop.simulation import loop_inputs
    from ballplate_cli.runner import run_config
    from benchmarks import reference as ref

    cfg = _circle_config(kind)
    scn = scenario_from_config(config_from_dict(cfg, source="<test>"))
    slots, inputs = loop_inputs(scn)
    loop = assemble(slots)
    z0, t_end, m, fs, k0, k1, code, sp, K, smc, tmax, p, hw, rose = ref.reference_arguments(cfg)
    rng = np.random.default_rng(5)
    states, _ = bench.random_states(20, seed=13)
    tab, u, dz, ws, wl = np.empty(12), np.empty(2), np.empty(10), np.empty(256), np.empty(8)
    want = np.empty(10)
    for s in states:
        z = np.concatenate([0.2 * s, rng.uniform(-0.01, 0.01, 2)])
        t = float(rng.uniform(0.0, t_end))
        ref._closed_loop(t, z, code, sp, K, smc, tmax, p, tab, u, dz, ws, wl)
        loop.closed_loop_rhs(t, z, inputs, want)
        np.testing.assert_allclose(dz, want, rtol=1e-9, atol=1e-9)
    ours = run_config(cfg)
    got = ref.run_reference(cfg)
    assert got["status"] == ours["status"] == "stable"
    assert got["lsed_normalized"] == pytest.approx(ours["lsed_normalized"], rel=1e-4)
    assert got["steps"] == math.ceil(t_end * fs * m - 1e-9)
    assert k1 - k0 + 1 == ours["n_samples"]  # the same 30 Hz instants as the project's metric


def test_reference_loop_sees_a_failure():
    """A run the project sees leave the plate fails in the reference loop too (LSED NaN)."""
    from ballplate_cli.runner import run_config
    from benchmarks import reference as ref

    cfg = _circle_config("integral", 3.0)
    cfg["setpoint"]["n"] = 2  # quadrifolium at T_r = 3 s: the integral controller fails
    ours, got = run_config(cfg), ref.run_reference(cfg)
    assert ours["status"] != "stable" and got["status"] != "stable"
    assert math.isnan(got["lsed_normalized"])


def test_reference_comparison_flags_differences():
    """compare_lsed counts agreement and lists every run that differs, with the reason."""
    import pandas as pd

    from benchmarks.reference import compare_lsed

    keys = {"controller.kind": ["integral"] * 4, "setpoint.n": [2] * 4, "setpoint.d": [1] * 4,
            "setpoint.period": [5.0, 6.0, 7.0, 8.0]}
    ours = pd.DataFrame({**keys, "status": ["stable", "stable", "off_plate", "diverged"],
                         "lsed_normalized": [0.01, 0.02, np.nan, np.nan]})
    proj = pd.DataFrame({**keys, "status": ["stable", "stable", "stable", "off_plate"],
                         "lsed_normalized": [0.01 * (1 + 1e-6), 0.021, 0.03, None]})
    a = compare_lsed(ours, proj)
    assert (a["n_matched"], a["n_same_status"], a["n_same_stability"], a["n_stable_both"],
            a["n_within"]) == (4, 2, 3, 2, 1)
    assert [(o["period"], o["why"]) for o in a["outliers"]] == [
        (6.0, "lsed"), (7.0, "stability"), (8.0, "failure status")]
    assert a["rel_diff"]["max"] == pytest.approx(0.001 / 0.021)


def test_history_keeps_the_previous_bench(tmp_path):
    out = tmp_path / "bench.json"
    assert bench.merged_history(out) == []
    out.write_text(json.dumps({"run_s": 0.027, "run_steps": 3083, "machine": {}}))
    hist = bench.merged_history(out)
    assert hist == [{"label": "before engine rework", "created": None, "git_commit": None,
                     "run_s": 0.027, "run_steps": 3083}]
    out.write_text(json.dumps({"run_s": 0.01, "created": "2026-12-16T12:00:00+00:00",
                               "git_commit": "abc", "history": hist}))
    hist2 = bench.merged_history(out)
    assert [h["run_s"] for h in hist2] == [0.027, 0.01]
    assert hist2[1]["label"] == "previous bench"


def test_a_slow_floor_against_recent_benches_reads_as_a_busy_machine():
    run = {"run_steps": 3083, "run_method": "dopri5"}
    recent = [{**run, "floor_run_s": f} for f in (0.0049, 0.0050, 0.0052, 0.0048)]
    other = [{"run_steps": 4000, "run_method": "dopri5", "floor_run_s": 0.02}] * 5  # another run
    quiet = bench.floor_vs_recent({**run, "floor_run_s": 0.0050}, other + recent)
    assert quiet["benches"] == 4 and quiet["median_s"] == pytest.approx(0.00495)
    assert quiet["ratio"] == pytest.approx(0.0050 / 0.00495) and not quiet["busy"]
    busy = bench.floor_vs_recent({**run, "floor_run_s": 0.0059}, other + recent)
    assert busy["busy"] and busy["ratio"] == pytest.approx(0.0059 / 0.00495)
    assert bench.floor_vs_recent({**run, "floor_run_s": 0.005}, recent[:2]) is None  # too few
    assert bench.floor_vs_recent({**run, "floor_run_s": 0.005}, other) is None  # none comparable


def test_a_slow_right_hand_side_reads_as_a_busy_machine_even_with_a_normal_floor():
    """The second probe: a bench whose floor looked normal (1.11x) while the compiled
    right-hand side took 1.7x its recent median is reported busy, naming that probe."""
    history = [{"rhs_us_coupled": v, "floor_run_s": 0.005, "run_steps": 3083, "run_method": "dopri5"}
               for v in (0.22, 0.23, 0.225, 0.221)]
    res = {"rhs_us": {"coupled": 0.38}, "floor_run_s": 0.0055, "run_steps": 3083, "run_method": "dopri5"}
    rhs = bench.rhs_vs_recent(res, history)
    assert rhs["busy"] and rhs["benches"] == 4 and rhs["ratio"] == pytest.approx(0.38 / 0.223)
    floor = bench.floor_vs_recent(res, history)
    assert not floor["busy"]
    res.update(rhs_vs_recent=rhs, floor_vs_recent=floor)
    assert [what for what, _ in bench.busy_probes(res)] == ["the coupled right-hand side"]
    # quiet at the start, busy by the end: the probe timed again at the end says so
    end = bench.rhs_vs_recent(res, history, 0.30)
    assert end["busy"] and end["ratio"] == pytest.approx(0.30 / 0.223)
    res.update(rhs_vs_recent=bench.rhs_vs_recent({"rhs_us": {"coupled": 0.22}}, history),
               rhs_end_vs_recent=end)
    assert [what for what, _ in bench.busy_probes(res)] == \
        ["the coupled right-hand side timed again at the end"]
    assert bench.rhs_vs_recent(res, history[:2]) is None  # too few
    entry = bench.history_entry({"created": "2026-12-18T08:36:37+00:00", "rhs_us": {"coupled": 0.22}})
    assert entry["rhs_us_coupled"] == 0.22


def test_quick_bench_writes_complete_json(tmp_path, baseline):
    out = tmp_path / "bench.json"
    res = bench.run_benchmarks(quick=True, skip_studies=True, out=out, verbose=False)
    data = json.loads(out.read_text())
    assert data == json.loads(json.dumps(res))
    for key in REQUIRED_KEYS:
        assert key in data, key
    assert set(data["rhs_us"]) == {"coupled", "decoupled", "linear", "coupled_slot"}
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
    assert _positive_finite(data["floor_run_s"]) and _positive_finite(data["overhead_vs_floor"])
    assert data["overhead_vs_floor"] == pytest.approx(data["run_s"] / data["floor_run_s"])
    assert data["floor_rhs_evaluations"] == 4 * data["floor_rk4_steps"]
    assert abs(data["floor_rhs_evaluations"] - data["run_rhs_evaluations"]) <= 4
    assert data["floor_lsed_normalized"] == pytest.approx(data["run_lsed_normalized"], rel=0.05)
    assert data["history"] == [] and "overhead_vs_floor" in data["targets"]
    # The hand-written reference loop: one run at equal accuracy, the short-run sweep.
    for key in ("run_vs_reference", "reference_run_s", "scaling_2_workers_short", "sweep_vs_reference",
                "reference_sweep_runs_per_s", "sweep_short_runs_per_s_jobs2"):
        assert _positive_finite(data[key]), (key, data[key])
    assert data["run_vs_reference"] == pytest.approx(data["run_s_paired"] / data["reference_run_s"])
    assert data["reference_run_lsed_error"] <= data["run_lsed_error"]
    assert data["reference_run_rhs_evaluations"] == 4 * data["reference_run_steps"]
    agree = data["reference_sweep_agreement"]
    assert agree["n_matched"] == agree["n_same_stability"] == data["sweep_short_runs"]
    assert agree["n_stable_both"] > 0 and agree["n_within"] == agree["n_stable_both"]
    # The orbit MPC's compute time per controller sample.
    assert _positive_finite(data["mpc_sample_max_us"]) and "mpc_sample_max_us" in data["targets"]
    assert data["mpc_sample_median_us"] <= data["mpc_sample_p99_us"] <= data["mpc_sample_max_us"]
    assert data["studies_warm_vs_reference"] is None  # studies skipped
    for key in ("run_vs_reference", "studies_warm_vs_reference", "scaling_2_workers_short",
                "sweep_vs_reference"):
        assert key in data["targets"], key
    assert data["targets"]["studies_warm_vs_reference"]["verdict"] == "n/a"
    text = bench.format_table(data)
    assert "PASS" in text or "MISS" in text
    # no history to compare the floor with; a floor far above recent benches' is reported
    assert data["floor_vs_recent"] is None and "the machine was busy" not in text
    assert data["rhs_vs_recent"] is None and data["rhs_end_vs_recent"] is None
    assert _positive_finite(data["rhs_us_end"])
    busy = {"ratio": 1.3, "median_s": 0.005, "benches": 4, "busy": True}
    assert "the machine was busy" in bench.format_table({**data, "floor_vs_recent": busy})
    busy_rhs = {"ratio": 1.7, "median_us": 0.22, "benches": 4, "busy": True}
    note = bench.format_table({**data, "rhs_vs_recent": busy_rhs})
    assert "the coupled right-hand side took 1.70x" in note and "the machine was busy" in note
    # a quick bench renders too, its unmeasured targets as n/a
    from benchmarks import summary

    quick_table = summary.readme_table(data)
    assert "| Chapter 4 + Appendix A studies, warm cache, at most 10 s | ≤ 10 s | n/a |" in quick_table


def test_numba_cache_files_are_package_files():
    for p in bench.numba_cache_files():
        assert p.suffix in (".nbi", ".nbc")
        assert bench.PACKAGE_DIR in p.parents


def test_readme_performance_table_is_the_committed_bench():
    """The README's table is what the committed bench.json renders, one row per target, each
    with its goal, the measured value, what it is measured against and its verdict."""
    from benchmarks import summary

    res = json.loads((summary.REPO_ROOT / "bench.json").read_text())
    for path, page in summary.TABLE_FILES:  # the README and the performance page
        assert summary.readme_section(path.read_text()) == summary.readme_table(res, page), \
            f"{path.name}'s performance table differs from bench.json: run `make bench`"
    table = summary.readme_table(res)
    rows = [line for line in table.splitlines() if line.startswith("| ") and "---" not in line][1:]
    from benchmarks.driver import TARGETS

    assert len(rows) == len(TARGETS) == len(summary.ROWS)
    for (key, v), row in zip(res["targets"].items(), rows):
        assert row.endswith(f"| {v['verdict'].lower()} |") and v["what"] in row, (key, row)
    assert res["git_commit"] in table and "load average" in table
    # it links to the docs' profile of every missed target, a heading that exists
    perf = (summary.REPO_ROOT / "docs" / "performance.md").read_text()
    assert f"\n## {summary.MISSED_SECTION}\n" in perf
    assert "(docs/performance.md#goals-not-met-where-the-time-goes)" in table
    assert "(#goals-not-met-where-the-time-goes)" in summary.readme_table(res, "")


def test_readme_table_is_rewritten_between_its_markers(tmp_path):
    from benchmarks import summary

    res = json.loads((summary.REPO_ROOT / "bench.json").read_text())
    readme = tmp_path / "README.md"
    readme.write_text("# title\n\nno table here\n")
    assert not summary.update_readme(res, readme) and readme.read_text() == "# title\n\nno table here\n"
    readme.write_text(f"# title\n{summary.START}\nold\n{summary.END}\n## next\n")
    res = {**res, "targets": {**res["targets"],
                              "studies_warm_s": {**res["targets"]["studies_warm_s"], "verdict": "MISS"}}}
    assert summary.update_readme(res, readme)
    text = readme.read_text()
    assert text.startswith("# title\n") and text.endswith(f"{summary.END}\n## next\n") and "old" not in text
    assert summary.readme_section(text) == summary.readme_table(res)
    studies = next(line for line in text.splitlines() if line.startswith("| Chapter 4 + Appendix A"))
    assert studies.endswith("| miss |") and f"| ≤ 10 s | {res['studies_warm_s']:.1f} s |" in studies
