"""``ballplate export --target c``: the exported C controller, compiled with the host's C compiler,
checked against the compiled loop's own controller - per sample (the shipped test vectors) and
in the simulated closed loop (software in the loop: the C library in the loop's controller slot).

Needs a C compiler: skipped without one locally, a failure under CI=true (``make cc`` installs
one)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.config import load_config
from ballplate_cli.export import csource, toolchain
from ballplate_cli.export.c import export_c
from ballplate_cli.export.plan import ExportError
from ballplate_cli.export.pyc import TranslationError, translate
from ballplate_cli.export.sil import simulate_sil
from ballplate_cli.loop.scenario import scenario_from_config
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.runner import trajectory_metrics

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "configs" / "lab_feedforward_kalman_200hz.yaml"
FIG328 = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
runner = CliRunner()


def _cc_or_skip() -> str:
    cc = toolchain.find_compiler()
    if cc is not None:
        return cc
    if IN_CI:
        pytest.fail("no C compiler in CI: `make cc` (apt-get install gcc) must run before the tests")
    pytest.skip("no C compiler (cc, gcc, clang or $CC); the export tests are required in CI")


@pytest.fixture(scope="module")
def cc():
    return _cc_or_skip()


@pytest.fixture(scope="module")
def lab_export(cc, tmp_path_factory):
    """The documented example, exported through the command line (f64)."""
    out = tmp_path_factory.mktemp("lab")
    res = runner.invoke(app, ["export", str(LAB), "--target", "c", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def _library(src: Path, cc: str) -> Path:
    return toolchain.shared_library(src, src / f"libbp_{src.name}.so", cc)


def test_export_writes_the_controller_its_tables_vectors_and_readme(lab_export):
    out, obj = lab_export
    for name in ("ballplate_controller.h", "ballplate_controller.c", "ballplate_params.h", "ballplate_params.c",
                 "test_vectors.h", "test_vectors.c", "README.md", "export.json"):
        assert (out / name).is_file(), name
    assert obj["kind"] == "feedforward" and obj["estimator"] == "kalman" and obj["delay"] == 1
    assert obj["vectors_passed"] is True and obj["step_ns"] > 0
    readme = (out / "README.md").read_text()
    assert f"| static state (RAM) | {obj['memory']['state']} |" in readme
    assert "ns per `bp_step`" in readme and "not read (pass NAN)" in readme
    # no allocation, nothing of the C library but math.h in the controller itself
    for name in ("ballplate_controller.c", "ballplate_params.c", "ballplate_params.h", "ballplate_controller.h"):
        text = (out / name).read_text()
        includes = {line.split()[1] for line in text.splitlines() if line.startswith("#include")}
        assert includes <= {"<math.h>", '"ballplate_controller.h"', '"ballplate_params.h"'}, (name, includes)
        assert "malloc" not in text and "printf" not in text


def test_memory_figures_match_the_compiled_object(lab_export):
    out, obj = lab_export
    # f64: the computed state (4-byte long padded to 8) is the host object's zero-initialized data
    assert obj["object_sizes"]["bss"] == obj["memory"]["state"]
    assert obj["memory"]["tables"] <= obj["object_sizes"]["const"]


def test_the_shipped_test_vectors_pass_when_the_lab_builds_them(lab_export, cc, tmp_path):
    out, _ = lab_export
    exe = tmp_path / "tv"
    subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe), "test_vectors.c", "ballplate_controller.c",
                    "ballplate_params.c", "-lm"], cwd=out, check=True)
    res = subprocess.run([str(exe)], capture_output=True, text=True)
    assert res.returncode == 0 and "PASS" in res.stdout
    # double precision on this machine: sample by sample and in sequence, to the last bit
    assert "difference 0 N m sample by sample" in res.stdout and "0 N m in sequence" in res.stdout


def test_params_are_the_designs_own_arrays(lab_export):
    out, _ = lab_export
    scn = scenario_from_config(load_config(LAB))
    text = (out / "ballplate_params.c").read_text()
    body = text.split("bp_cp[")[1].split("};")[0].split("{")[1]
    cp = np.array([float(v) for v in body.replace("\n", " ").split(",")])
    assert np.array_equal(cp, scn.design.cp)
    body = text.split("bp_sp[")[1].split("};")[0].split("{")[1]
    assert np.array_equal(np.array([float(v) for v in body.split(",")]), scn.setpoint_vector())


def test_software_in_the_loop_equals_the_compiled_loop(lab_export, cc):
    """The C controller (f64) as the loop's controller: the same trajectory and torques."""
    out, _ = lab_export
    scn = scenario_from_config(load_config(LAB, ["duration=6", "metrics.discard_periods=0"]))
    ref = simulate(scn)
    sil = simulate_sil(scn, _library(out, cc))
    assert sil.status == ref.status == "stable"
    assert sil.t.shape == ref.t.shape and np.array_equal(sil.t, ref.t)
    assert np.abs(sil.state - ref.state).max() <= 1e-9
    assert np.abs(sil.torque - ref.torque).max() <= 1e-9


CASES = {
    "integral_fd_slow_camera_delay2": ["controller.kind=integral", "controller.sample_rate=200",
                                       "controller.delay=2", "estimator.kind=finite_difference",
                                       "estimator.position_cutoff=40", "sensors.position.noise=0.0005",
                                       "sensors.position.rate=100"],
    "sliding_mode_global": ["controller.kind=sliding_mode", "controller.sample_rate=500"],
    "sliding_mode_plate_gamma_outer": ["controller.kind=sliding_mode", "controller.sample_rate=500",
                                       "controller.sliding.measurement=plate", "plant.axle_order=gamma_outer"],
    "feedforward_off_velocity_sensor_rk4": ["controller.kind=feedforward_off", "controller.sample_rate=250",
                                            "sensors.position.noise=0.0005", "sensors.velocity.noise=0.01",
                                            "integrator.method=rk4", "integrator.dt=0.001"],
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_software_in_the_loop_for_every_law_and_estimator(case, cc, tmp_path):
    cfg = load_config(FIG328, CASES[case] + ["duration=3", "metrics.discard_periods=0"])
    res = export_c(cfg, tmp_path, n_vectors=50, measure=False)
    scn = scenario_from_config(cfg)
    ref = simulate(scn)
    sil = simulate_sil(scn, _library(tmp_path, cc))
    assert sil.status == ref.status and np.array_equal(sil.t, ref.t)
    assert np.abs(sil.state - ref.state).max() <= 1e-9
    assert np.abs(sil.torque - ref.torque).max() <= 1e-9
    ok, text = toolchain.run_test_vectors(tmp_path, tmp_path, cc)
    assert ok, text
    assert res.plan.law in csource.controller_c(res.plan, "f64", "x").split("(control/")[1]


#: f32 against f64 in the closed loop, measured on the example config (quadrifolium, T_r = 6 s,
#: 200 Hz, Kalman filter, 24 s; seeds 0-2): with its 4096-count encoders a float-sized change of
#: the torque moves a plate angle across a count now and then, and from there the run follows
#: another, equally likely path: the normalized LSED moves by 0.9-1.7 % (seed to seed it moves
#: by 6 %) and the ball's path by 0.4-0.5 mm (the camera's noise: 1 mm). Without quantization
#: (exact angles) f32 moves the LSED by 4e-5 of itself and the path by 3e-7 m. The bounds:
F32_BOUNDS = {"quantized": (0.03, 1e-3), "exact_angles": (1e-3, 1e-5)}


@pytest.mark.parametrize("sensor", F32_BOUNDS, ids=list(F32_BOUNDS))
def test_single_precision_in_the_loop_stays_within_its_bounds(sensor, cc, tmp_path):
    """f32 over two quadrifolium periods (Chapter 4's curve): stable, the LSED barely moves."""
    sets = ["duration=12", "metrics.discard_periods=1"] + (["sensors.angle=null"] if sensor == "exact_angles" else [])
    cfg = load_config(LAB, sets)
    res = export_c(cfg, tmp_path, precision="f32", n_vectors=200)
    assert res.vectors_passed, res.vectors_output
    scn = scenario_from_config(cfg)
    ref = simulate(scn)
    sil = simulate_sil(scn, _library(tmp_path, cc))
    assert sil.status == ref.status == "stable"
    a = trajectory_metrics(ref, scn, discard_periods=1)["lsed_normalized"]
    b = trajectory_metrics(sil, scn, discard_periods=1)["lsed_normalized"]
    lsed_rel, path = F32_BOUNDS[sensor]
    assert abs(b / a - 1) < lsed_rel
    n = min(len(ref.t), len(sil.t))
    assert np.abs(sil.state[:n, [0, 4]] - ref.state[:n, [0, 4]]).max() < path
    assert "typedef float bp_real;" in (tmp_path / "ballplate_params.h").read_text()


#: Measured: the largest relative LSED change of f32 over T_r = 4, 6, 8, 10 s is 1.4e-6 for
#: integral action, 2e-7 for sliding mode and 1.3e-3 for feed forward (its gains, up to
#: 1209 N m s/m, multiply float's rounding of the positions).
F32_CHAPTER4_LSED_REL = 5e-3


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["integral", "sliding_mode", "feedforward"])
def test_single_precision_chapter4_quadrifolium(kind, cc, tmp_path):
    """f32 against f64 over Chapter 4's quadrifolium periods (4 periods each, 2 discarded) for
    every thesis controller sampled at 1 kHz (the thesis's continuous controllers' nearest
    sampled form)."""
    worst = 0.0
    for period in (4.0, 6.0, 8.0, 10.0):
        cfg = load_config(FIG328, [f"controller.kind={kind}", "controller.tau=null", "controller.sample_rate=1000",
                                   f"setpoint.period={period}"])
        out = tmp_path / f"{kind}_{period:g}"
        export_c(cfg, out, precision="f32", n_vectors=50, measure=False)
        scn = scenario_from_config(cfg)
        ref = simulate(scn)
        sil = simulate_sil(scn, _library(out, cc))
        assert sil.status == ref.status, period
        if ref.status == "stable":
            a = trajectory_metrics(ref, scn)["lsed_normalized"]
            b = trajectory_metrics(sil, scn)["lsed_normalized"]
            worst = max(worst, abs(b / a - 1))
    print(f"{kind}: largest relative LSED change of f32 {worst:.3g}")
    assert worst < F32_CHAPTER4_LSED_REL


#: The orbit laws on short runs: Chapter 4's quadrifolium at T_r = 3 s, one period from the
#: planned transition (or the blend), ideal sensors; one case on the example's lab setting
#: (Kalman filter, one sample of delay, camera noise, encoders) at T_r = 6 s. The MPC's horizon
#: is 8 steps (its tables a third of the default's); the constrained QP and the warm start run
#: in every MPC case (controller.mpc: the QP counters).
ORBIT_SETS = ["setpoint.period=3", "duration=3", "metrics.discard_periods=0"]
ORBIT_CASES = {
    "optimal_tracking": (FIG328, ["controller.kind=optimal_tracking", "controller.sample_rate=100"]),
    "optimal_tracking_blend": (FIG328, ["controller.kind=optimal_tracking", "controller.sample_rate=100",
                                        "controller.optimal.transition=blend"]),
    "orbit_mpc": (FIG328, ["controller.kind=orbit_mpc", "controller.sample_rate=100", "controller.mpc.horizon=8"]),
    "orbit_mpc_delay_prediction": (FIG328, ["controller.kind=orbit_mpc", "controller.sample_rate=200",
                                            "controller.delay=1", "controller.mpc.margin=0.05",
                                            "controller.mpc.horizon=8"]),
    "orbit_mpc_delay_gamma_outer": (FIG328, ["controller.kind=orbit_mpc", "controller.sample_rate=200",
                                             "controller.delay=1", "controller.mpc.margin=0.05",
                                             "controller.mpc.horizon=8", "plant.axle_order=gamma_outer"]),
    "orbit_mpc_lab": (LAB, ["controller.kind=orbit_mpc", "controller.mpc.margin=0.05", "controller.mpc.horizon=8",
                            "setpoint.period=6", "duration=6"]),
}
_SLOW_ORBIT = ("orbit_mpc_delay_gamma_outer", "orbit_mpc_lab")


def _orbit_cfg(case: str):
    path, sets = ORBIT_CASES[case]
    return load_config(path, ORBIT_SETS + sets)


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in _SLOW_ORBIT else c
                                  for c in ORBIT_CASES])
def test_software_in_the_loop_for_the_orbit_laws(case, cc, tmp_path):
    """optimal_tracking and orbit_mpc (f64) as the loop's controller: the compiled loop's run."""
    from ballplate_cli.control.orbit_mpc.controller import workspace_stats

    cfg = _orbit_cfg(case)
    res = export_c(cfg, tmp_path, n_vectors=100, measure=False)
    scn = scenario_from_config(cfg)
    ref = simulate(scn)
    sil = simulate_sil(scn, _library(tmp_path, cc))
    assert ref.status == "stable"
    assert sil.status == ref.status and np.array_equal(sil.t, ref.t)
    assert np.abs(sil.state - ref.state).max() <= 1e-9
    assert np.abs(sil.torque - ref.torque).max() <= 1e-9
    ok, text = toolchain.run_test_vectors(tmp_path, tmp_path, cc)
    assert ok, text
    if res.plan.law == "orbit_mpc":
        stats = workspace_stats(scn.design.cp)
        assert stats["constrained"] > 0 and stats["iterations"] > 0  # the box QP ran, warm-started
        assert res.memory["qp_tables"] == (scn.design.info["phases"] * 16 * (16 + 16)) * 8
    assert res.memory["orbit_table"] == (2 + 11 * scn.design.info["n_intervals"]) * 8
    # the tables are the design's own cp (orbit_mpc: up to its writable workspace)
    text = (tmp_path / "ballplate_params.c").read_text()
    body = text.split("bp_cp[")[1].split("};")[0].split("{", 1)[1]
    cp = np.array([float(v) for v in body.replace("\n", " ").split(",")])
    assert np.array_equal(cp, scn.design.cp[:cp.size]) and "bp_sp" not in text
    assert cp.size == (res.plan.orbit["o_ws"] if res.plan.law == "orbit_mpc" else scn.design.cp.size)


#: f32 against f64 in the closed loop over the orbit laws' short runs (ideal sensors), measured:
#: the normalized LSED moves by 1.8e-7 (optimal_tracking) and 4.7e-6 (orbit_mpc with its delay
#: prediction) of itself, the ball's path by 8e-8 m and 2.4e-6 m. The bounds (relative LSED,
#: path [m]):
F32_ORBIT_BOUNDS = (1e-4, 1e-5)


@pytest.mark.parametrize("case", ["optimal_tracking", "orbit_mpc_delay_prediction"])
def test_single_precision_orbit_laws_in_the_loop(case, cc, tmp_path):
    cfg = _orbit_cfg(case)
    res = export_c(cfg, tmp_path, precision="f32", n_vectors=100, measure=False)
    assert "typedef float bp_real;" in (tmp_path / "ballplate_params.h").read_text()
    ok, text = toolchain.run_test_vectors(tmp_path, tmp_path, cc)
    assert ok, text
    scn = scenario_from_config(cfg)
    ref = simulate(scn)
    sil = simulate_sil(scn, _library(tmp_path, cc))
    assert sil.status == ref.status == "stable"
    a = trajectory_metrics(ref, scn, discard_periods=0)["lsed_normalized"]
    b = trajectory_metrics(sil, scn, discard_periods=0)["lsed_normalized"]
    lsed_rel, path = F32_ORBIT_BOUNDS
    assert abs(b / a - 1) < lsed_rel
    assert np.array_equal(sil.t, ref.t)
    assert np.abs(sil.state[:, [0, 4]] - ref.state[:, [0, 4]]).max() < path
    assert res.memory["tables"] == res.plan.cp.size * 4


#: The lab setting (encoders, camera noise) in f32, orbit_mpc at T_r = 6 s: as for the thesis
#: laws a float-sized torque change moves a plate angle across an encoder count now and then and
#: the run follows another, equally likely path; measured: LSED moved by 3.5e-4 of itself, the
#: ball's path by 1.4 mm. The bounds (relative LSED, path [m]):
F32_ORBIT_LAB_BOUNDS = (1e-2, 3e-3)


@pytest.mark.slow
def test_single_precision_orbit_mpc_on_the_lab_setting(cc, tmp_path):
    cfg = _orbit_cfg("orbit_mpc_lab")
    export_c(cfg, tmp_path, precision="f32", n_vectors=100, measure=False)
    scn = scenario_from_config(cfg)
    ref = simulate(scn)
    sil = simulate_sil(scn, _library(tmp_path, cc))
    assert sil.status == ref.status == "stable"
    a = trajectory_metrics(ref, scn, discard_periods=0)["lsed_normalized"]
    b = trajectory_metrics(sil, scn, discard_periods=0)["lsed_normalized"]
    lsed_rel, path = F32_ORBIT_LAB_BOUNDS
    assert abs(b / a - 1) < lsed_rel
    n = min(len(ref.t), len(sil.t))
    assert np.abs(sil.state[:n, [0, 4]] - ref.state[:n, [0, 4]]).max() < path


def test_an_orbit_table_beyond_the_flash_budget_is_reported(cc, tmp_path):
    """The MPC's per-phase tables of the 200 Hz case exceed 1 MiB in f64: the README and the
    command's output say so; optimal_tracking's orbit fits and says nothing."""
    from ballplate_cli.export.c import FLASH_BUDGET, export_lines

    res = export_c(_orbit_cfg("orbit_mpc_delay_prediction"), tmp_path / "mpc", n_vectors=20)
    assert res.memory["tables"] > FLASH_BUDGET
    assert res.vectors_passed and res.step_ns > 0
    readme = (tmp_path / "mpc" / "README.md").read_text()
    for text in (readme, "\n".join(export_lines(res))):
        assert "exceed the 1024 KiB of flash" in text and "controller.mpc.horizon" in text
    assert f"| &nbsp;&nbsp;of them: the MPC's per-phase H, G, Kv | {res.memory['qp_tables']} |" in readme
    # the zero-initialized data is the state and the QP's scratch (host alignment aside)
    extra = res.sizes["bss"] - res.memory["state"] - res.memory["scratch"]
    assert 0 <= extra <= 64
    ot = export_c(_orbit_cfg("optimal_tracking"), tmp_path / "ot", n_vectors=20, measure=False)
    assert ot.memory["tables"] < FLASH_BUDGET and not ot.notes
    assert "of them: the stored orbit" in (tmp_path / "ot" / "README.md").read_text()


def test_a_continuous_time_config_is_refused_in_one_line(tmp_path):
    res = runner.invoke(app, ["export", str(FIG328), "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "controller.sample_rate" in res.output and "discrete-time" in res.output
    assert res.output.count("\n") == 1 and not any(tmp_path.iterdir())


@pytest.mark.parametrize("sets, words", [
    (["controller.kind=orbit_mpc", "setpoint.kind=step"], ["setpoint.kind", "orbit_mpc", "supported: rose"]),
    (["estimator.gain=time_varying"], ["time_varying", "steady-state Kalman gain"]),
    (["sensors.position.rate=50"], ["sensors.position.rate", "time-varying"]),
    (["controller.recovery=resmooth"], ["controller.recovery", "supported: none"]),
    (["actuator.model=linkage"], ["actuator", "linkage", "gear_ratio"]),
])
def test_unsupported_configs_name_what_is_supported(sets, words, tmp_path):
    args = ["export", str(LAB), "--out", str(tmp_path)] + [a for s in sets for a in ("--set", s)]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error: ") and res.output.count("\n") == 1
    for w in words:
        assert w in res.output


@pytest.mark.parametrize("args, word", [(["--target", "rust"], "--target"), (["--precision", "f16"], "--precision"),
                                        (["--vectors", "0"], "--vectors")])
def test_bad_options(args, word, tmp_path):
    res = runner.invoke(app, ["export", str(LAB), "--out", str(tmp_path), *args])
    assert res.exit_code == 2 and word in res.output


def test_without_a_compiler_the_readme_estimates(monkeypatch, tmp_path):
    monkeypatch.setattr(toolchain, "find_compiler", lambda: None)
    res = export_c(load_config(LAB, ["duration=1", "metrics.discard_periods=0"]), tmp_path, n_vectors=10)
    assert res.sizes is None and res.step_ns is None
    text = (tmp_path / "README.md").read_text()
    assert "no C compiler was found" in text and "Estimate: about" in text


def test_translator_refuses_what_it_does_not_know():
    def looping(x, out):
        for i in range(2):
            out[i] = x

    with pytest.raises(TranslationError):
        translate(looping, "f", {"x": "scalar", "out": "out"}, single=False)
    with pytest.raises(ExportError):
        raise ExportError("x")


RIG_DC = ROOT / "configs" / "rig_dc_motor_friction.yaml"
#: The rig with DC motors behind a voltage limit, sampled at 200 Hz, over one period (T_r = 6 s):
#: as configured (the voltages stay below 2.6 V of the 12 V supply), with a 2 V supply (measured:
#: the inverse asks for more at the curve's fast parts, 9 of the 2402 voltages sit at the limit, the
#: run stays stable) and with finite differences behind a 100 Hz camera (the estimated plate rates
#: differ from the true ones by up to some 0.03 rad/s). Measured with finite differences: camera
#: noise of 0.2-0.5 mm, or one sample of delay, drives the feed-forward gains' commands to the
#: voltage limit for much of the run (unstable with 0.5 mm of noise and the delay).
DC_CASES = {
    "rig": [],
    "supply_2V": ["actuator.dc_motor.voltage_max=2"],
    "finite_difference_camera": ["estimator.kind=finite_difference", "sensors.position.rate=100"],
    # the simulated drive holds the voltage the exported code computes, from the same estimate
    "sampled_drive": ["actuator.dc_motor.drive=sampled", "estimator.kind=finite_difference",
                      "sensors.position.rate=100"],
}


def _dc_cfg(case: str):
    return load_config(RIG_DC, ["controller.sample_rate=200", "duration=6", "metrics.discard_periods=0",
                                *DC_CASES[case]])


@pytest.mark.parametrize("case", DC_CASES, ids=list(DC_CASES))
def test_dc_motor_voltages_are_the_loops_static_inverse(case, cc, tmp_path):
    """The exported voltages over the closed-loop run equal the loop's motor inverse
    (dc_motor_voltage within +-V_max) at the same torque command and the controller's estimated
    rates to 1e-12 V; the torque path in the loop (software in the loop) equals the loop's."""
    import ctypes

    from ballplate_cli.export.vectors import controller_vectors, motor_voltages
    from ballplate_cli.hardware import actuators as A

    cfg = _dc_cfg(case)
    res = export_c(cfg, tmp_path, n_vectors=100, measure=False)
    assert res.plan.dc_motor and "bp_step_motor" in (tmp_path / "ballplate_controller.h").read_text()
    scn = scenario_from_config(cfg)
    vec = controller_vectors(scn)  # the whole closed-loop run, replayed from the loop's components
    ap = scn.hardware_inputs().ap
    assert np.array_equal(res.plan.ap, ap)
    lib = ctypes.CDLL(str(_library(tmp_path, cc)))
    dbl = ctypes.POINTER(ctypes.c_double)
    lib.bp_step_motor.argtypes = (dbl, ctypes.c_double, dbl, dbl)
    n_state = csource.state_size(res.plan)
    x_at = sum(n for _, name, n, _ in csource.state_fields(res.plan)[:5])  # the estimate x after the queue
    y, u, v, st = (np.zeros(k) for k in (8, 2, 2, n_state))
    lib.bp_init()
    U, V, W = (np.empty((len(vec), 2)) for _ in range(3))
    for k in range(len(vec)):
        y[:] = vec.measurement[k]
        lib.bp_step_motor(y.ctypes.data_as(dbl), float(vec.t[k]), u.ctypes.data_as(dbl), v.ctypes.data_as(dbl))
        lib.bp_get_state(st.ctypes.data_as(dbl))
        U[k], V[k] = u, v
        W[k] = (y[3], y[7]) if res.plan.estimator == "none" else (st[x_at + 3], st[x_at + 7])
    # the same run: the C code's commands and estimated rates are the loop's, in sequence
    assert np.array_equal(U, vec.torques) and np.array_equal(W, vec.rates)
    ref = np.array([motor_voltages(U[k], W[k], ap) for k in range(len(vec))])
    assert np.abs(V - ref).max() <= 1e-12
    assert np.abs(V - vec.voltages).max() <= 1e-12
    vmax = ap[A.AP_VMAX]
    saturated = int(np.sum(np.abs(V) == vmax))
    if case == "supply_2V":
        assert saturated >= 5, saturated
        raw = np.array([[A.dc_motor_voltage(U[k, i], W[k, i], ap) for i in range(2)] for k in range(len(vec))])
        assert np.abs(raw).max() > vmax and np.array_equal(V, np.clip(raw, -vmax, vmax))
    else:
        assert saturated == 0 and np.abs(V).max() < vmax
    # software in the loop: the torque commands through the loop's own motor model
    ref_traj = simulate(scn)
    sil = simulate_sil(scn, _library(tmp_path, cc))
    assert ref_traj.status == "stable"
    assert sil.status == ref_traj.status and np.array_equal(sil.t, ref_traj.t)
    assert np.array_equal(sil.state, ref_traj.state) and np.array_equal(sil.torque, ref_traj.torque)
    # the shipped vectors: commands and voltages, passing when compiled
    header = (tmp_path / "test_vectors.h").read_text()
    assert "bp_tv_voltages[BP_TV_N][2]" in header and "#define BP_TV_MOTOR 1" in header
    ok, text = toolchain.run_test_vectors(tmp_path, tmp_path, cc)
    assert ok, text
    assert "motor voltage difference 0 V sample by sample" in text, text
    readme = (tmp_path / "README.md").read_text()
    assert "| `volts[0]`, `volts[1]` | motor voltages V_beta, V_gamma" in readme and "| V |" in readme


def test_dc_motor_with_the_kalman_filter_is_refused_in_one_line(tmp_path):
    res = runner.invoke(app, ["export", str(RIG_DC), "--out", str(tmp_path), "--set", "controller.sample_rate=200",
                              "--set", "estimator.kind=kalman"])
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error: ") and res.output.count("\n") == 1
    assert "dc_motor" in res.output and "kalman" in res.output and "finite_difference" in res.output
