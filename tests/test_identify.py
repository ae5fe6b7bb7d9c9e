"""``ballplate identify``: plant parameters fitted to a rig log by multiple shooting.

The logs are synthetic: the lab's sampled loop (200 Hz, a camera with 1 mm of noise and a
frame at every sample, 4096-count encoders) runs on a hidden plant drawn by
``plant.randomize``, and the log is what its sensors read (``measured_record``, the
``simulate --export-measured`` file). The fit must recover the hidden values within the 95 %
intervals it states.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from ballplate_cli.analysis.rig_log import LOG_COLUMNS, log_from_columns
from ballplate_cli.cli import app
from ballplate_cli.config import config_from_dict, load_config, load_raw_config
from ballplate_cli.identify import Plant, fit_log
from ballplate_cli.identify.fit import FIT_NAMES, predict_log
from ballplate_cli.identify.report import config_fragment
from ballplate_cli.loop.hardware import measured_record
from ballplate_cli.runner import run_simulation_config
from ballplate_cli.sweep_engine.dotted import deep_merge

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "configs" / "lab_feedforward_kalman_200hz.yaml"
runner = CliRunner()


def synthetic_log(randomize: str | None, duration: float, seed: int, extra=()):
    """(columns of the rig log, hidden plant parameters) of the lab loop on a hidden plant
    (drawn by ``plant.randomize``, or given in ``extra`` as ``plant.params`` overrides)."""
    draw = [f"plant.randomize={randomize}"] if randomize else []
    cfg = load_config(LAB, [f"duration={duration}", "metrics.discard_periods=0", f"seed={seed}",
                            "sensors.position.rate=200", *draw, *extra])
    scn, traj, m = run_simulation_config(cfg)
    assert m["status"] == "stable"
    hw = scn.hardware_inputs()
    cols = measured_record(scn.hardware, hw.snp, scn.sample_rate, traj.t, traj.state, traj.torque, hw.ap)
    return cols, scn.params


def _write_csv(path: Path, cols: dict) -> Path:
    import pandas as pd

    pd.DataFrame(cols).to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def short_log():
    """3 s of the lab loop on a plant whose I_p is drawn 10 % around Table 1.1's."""
    return synthetic_log("{I_p: 0.1}", 3.0, seed=3)


def test_measured_record_is_the_noisy_camera_at_the_controller_samples(short_log):
    cols, _ = short_log
    t = cols["t"]
    np.testing.assert_allclose(np.diff(t), 1 / 200, rtol=1e-9)
    cfg = load_config(LAB, ["duration=3.0", "metrics.discard_periods=0", "seed=3",
                            "plant.randomize={I_p: 0.1}", "sensors.position.rate=200"])
    _, traj, _ = run_simulation_config(cfg)
    true_x = np.interp(t, traj.t, traj.state[:, 0])
    noise = cols["x"] - true_x
    assert 0.8e-3 < np.std(noise) < 1.2e-3  # the configured 1 mm camera noise, not the true state
    q = 2 * np.pi / 4096
    np.testing.assert_allclose(cols["beta"] / q, np.round(cols["beta"] / q), atol=1e-6)  # encoder counts


def test_fit_recovers_the_hidden_plate_inertia_within_its_interval(short_log):
    cols, hidden = short_log
    res = fit_log(log_from_columns(cols), ["I_p"])
    nominal = Plant().value("I_p")
    assert res.success
    assert abs(res.values["I_p"] - hidden.I_p) <= res.ci95["I_p"]
    # the log holds the information: the starting value lies outside the interval
    assert abs(nominal - hidden.I_p) > 3 * res.ci95["I_p"]
    assert 0.9 < res.residual_scale < 1.1
    np.testing.assert_allclose(res.noise_std[:2], 1e-3, rtol=0.15)  # camera noise, m


def test_cli_identify_json_prints_params_and_ci95_only_and_writes_a_mergeable_fragment(short_log, tmp_path):
    log = _write_csv(tmp_path / "log.csv", short_log[0])
    out = tmp_path / "fit"
    r = runner.invoke(app, ["identify", str(log), "--fit", "I_p", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert set(obj) == {"params", "ci95"} and set(obj["params"]) == {"I_p"}
    assert abs(obj["params"]["I_p"] - short_log[1].I_p) <= obj["ci95"]["I_p"]
    for name in ("fitted.yaml", "fit.json", "report.md", "fit.png", "residuals.png"):
        assert (out / name).is_file(), name
    frag = yaml.safe_load((out / "fitted.yaml").read_text())
    assert frag == {"plant": {"params": {"I_p": obj["params"]["I_p"]}}}
    merged = config_from_dict(deep_merge(load_raw_config(LAB), frag), "merged")
    assert merged.plant_parameters().I_p == obj["params"]["I_p"]
    assert "95 % interval" in (out / "report.md").read_text()


def test_fragment_puts_friction_and_camera_offsets_where_the_config_has_them(short_log):
    first_half = {k: v[:300] for k, v in short_log[0].items()}  # 1.5 s
    res = fit_log(log_from_columns(first_half), ["I_p", "viscous_beta", "offset_x"])
    frag = config_fragment(res)
    assert set(frag["plant"]) == {"params", "friction"}
    assert frag["plant"]["friction"]["viscous"][1] == 0.0  # the axle not fitted keeps its value
    assert frag["sensors"]["position"]["bias"][0] == res.values["offset_x"]
    raw = deep_merge(load_raw_config(LAB), frag)
    cfg = config_from_dict(raw, "merged")  # valid: every key is a config field
    assert cfg.plant.friction.viscous[0] == res.values["viscous_beta"]


#: Hidden friction of the friction logs: viscous [N m s/rad], Coulomb [N m] per axle (beta,
#: gamma), the ball's rolling resistance [-].
HIDDEN_FRICTION = {"viscous_beta": 0.02, "viscous_gamma": 0.015, "coulomb_beta": 0.01,
                   "coulomb_gamma": 0.012, "rolling": 0.02}
_FRICTION_OVERRIDES = ("plant.friction.viscous=[0.02, 0.015]", "plant.friction.coulomb=[0.01, 0.012]",
                       "plant.friction.rolling=0.02")


def friction_z_scores(duration: float, seed: int, extra=()) -> tuple[np.ndarray, object]:
    """(fitted minus hidden over its standard error, for the five friction constants; the fit)
    of a lab log on a plant with :data:`HIDDEN_FRICTION`, fitted from zero friction."""
    cols, _ = synthetic_log(None, duration, seed, extra=(*_FRICTION_OVERRIDES, *extra))
    names = list(HIDDEN_FRICTION)
    res = fit_log(log_from_columns(cols), names)
    return np.array([(res.values[k] - HIDDEN_FRICTION[k]) / res.stderr[k] for k in names]), res


def test_friction_fit_converges_in_a_few_hundred_replays_and_finds_the_hidden_constants():
    """All five friction constants from a 3 s log. The two constants of one axle are strongly
    correlated; an inexact (iterative) trust-region step crept along that valley for 10,600
    replays without converging, the exact step converges in about 200."""
    z, res = friction_z_scores(3.0, seed=0)
    assert res.success, res.message
    assert res.nfev <= 600
    assert np.all(np.abs(z) <= 3.0), z  # within 3 standard errors of the hidden values
    assert all(res.ci95[k] < v for k, v in HIDDEN_FRICTION.items() if k.startswith("coulomb") or k == "rolling")


# --- the DC motor's constants, from a log with the motor voltages ------------------------------

#: The rig's motor (``actuator.dc_motor``), driven as a PWM drive set at each sample.
MOTOR = {"resistance": 2.0, "inductance": 0.001, "torque_constant": 0.025, "back_emf_constant": 0.025,
         "gear_ratio": 17.68, "voltage_max": 12.0, "efficiency": 0.85}
_MOTOR_OVERRIDES = ("actuator.model=dc_motor", "actuator.dc_motor.drive=sampled",
                    *(f"actuator.dc_motor.{k}={v}" for k, v in MOTOR.items()))
#: Where the motor fits start: 20 % off the hidden constants.
MOTOR_START = {**MOTOR, "torque_constant": 0.03, "back_emf_constant": 0.02}
MOTOR_FIT = ["motor_torque_constant", "motor_back_emf_constant"]


def motor_z_scores(duration: float, seed: int):
    cols, _ = synthetic_log(None, duration, seed, extra=_MOTOR_OVERRIDES)
    res = fit_log(log_from_columns(cols), MOTOR_FIT, Plant(motor=MOTOR_START))
    return np.array([(res.values[k] - MOTOR[k.removeprefix("motor_")]) / res.stderr[k] for k in MOTOR_FIT]), res


@pytest.fixture(scope="module")
def motor_log():
    return synthetic_log(None, 3.0, 3, extra=_MOTOR_OVERRIDES)[0]


def test_a_dc_motor_log_holds_the_voltages_the_drive_applied(motor_log):
    """V = R T / (eta N K_t) + K_e N w at each sample (the motor's equation, written out here):
    the recorded torque is the one right after the sample, the rate the true one there."""
    cfg = load_config(LAB, ["duration=3.0", "metrics.discard_periods=0", "seed=3", "sensors.position.rate=200",
                            *_MOTOR_OVERRIDES])
    _, traj, _ = run_simulation_config(cfg)
    m = MOTOR
    t = motor_log["t"]
    rows = np.searchsorted(traj.t, t + 1e-12, side="right") - 1  # the last record at each sample
    for i, axle in enumerate(("beta", "gamma")):
        w = traj.state[rows, 3 + 4 * i]
        v = m["resistance"] * motor_log[f"T_{axle}"] / (m["efficiency"] * m["gear_ratio"] * m["torque_constant"]) \
            + m["back_emf_constant"] * m["gear_ratio"] * w
        np.testing.assert_allclose(motor_log[f"V_{axle}"], v, rtol=1e-9, atol=1e-9)
        assert np.all(np.abs(motor_log[f"V_{axle}"]) <= m["voltage_max"] * (1 + 1e-9))
    assert "V_beta" not in synthetic_log(None, 0.5, 3)[0]  # no motor, no voltage columns


def test_motor_constants_are_fitted_from_the_voltages(motor_log):
    res = fit_log(log_from_columns(motor_log), MOTOR_FIT, Plant(motor=MOTOR_START))
    assert res.success and res.replayed_input == "voltage"
    for k in MOTOR_FIT:
        hidden = MOTOR[k.removeprefix("motor_")]
        assert abs(res.values[k] - hidden) <= res.ci95[k], (k, res.values[k], res.ci95[k])
        assert abs(MOTOR_START[k.removeprefix("motor_")] - hidden) > 5 * res.ci95[k]  # the start is far off
    frag = config_fragment(res)
    assert frag == {"actuator": {"dc_motor": {"torque_constant": res.values["motor_torque_constant"],
                                              "back_emf_constant": res.values["motor_back_emf_constant"]}}}
    merged = deep_merge(load_raw_config(LAB), {"actuator": {"model": "dc_motor", "dc_motor": MOTOR_START}})
    cfg = config_from_dict(deep_merge(merged, frag), "merged")  # valid: the fields exist
    assert cfg.actuator["dc_motor"]["torque_constant"] == res.values["motor_torque_constant"]


def test_resistance_and_torque_constant_cannot_be_told_apart(motor_log):
    """Only eta N K_t / R and eta N^2 K_t K_e / R reach the axle: K_t and R together are singular."""
    res = fit_log(log_from_columns(motor_log), ["motor_torque_constant", "motor_resistance"],
                  Plant(motor=MOTOR_START))
    assert any("singular" in w or "confounded" in w for w in res.warnings), res.warnings


def test_motor_constants_need_the_voltages_and_a_motor(motor_log, short_log, tmp_path):
    from ballplate_cli.identify import FitInputError

    with pytest.raises(FitInputError, match="V_beta"):
        fit_log(log_from_columns(short_log[0]), MOTOR_FIT, Plant(motor=MOTOR_START))
    with pytest.raises(FitInputError, match="dc_motor"):
        fit_log(log_from_columns(motor_log), MOTOR_FIT)
    # a voltage log fitted without a motor replays its torques, and says so
    res = fit_log(log_from_columns({k: v[:200] for k, v in motor_log.items()}), ["I_p"])
    assert res.replayed_input == "torque"
    assert any("voltages" in w and "not used" in w for w in res.warnings)
    log = _write_csv(tmp_path / "torques.csv", short_log[0])
    line = _cli_error(["identify", str(log), "--fit", "motor_torque_constant", "--config", str(LAB),
                       "--out", str(tmp_path / "fit")], tmp_path / "fit")
    assert "dc_motor" in line


def test_set_changes_the_configs_start_and_needs_the_config(motor_log, tmp_path):
    log = _write_csv(tmp_path / "motor.csv", {k: v[:300] for k, v in motor_log.items()})
    line = _cli_error(["identify", str(log), "--fit", "motor_torque_constant", "--set",
                       "actuator.dc_motor.torque_constant=0.03", "--out", str(tmp_path / "a")], tmp_path / "a")
    assert "--set" in line and "--config" in line
    cfg = tmp_path / "motor.yaml"
    raw = deep_merge(load_raw_config(LAB), {"actuator": {"model": "dc_motor", "dc_motor": MOTOR}})
    cfg.write_text(yaml.safe_dump(raw))
    r = runner.invoke(app, ["identify", str(log), "--fit", "motor_torque_constant", "--config", str(cfg),
                            "--set", "actuator.dc_motor.torque_constant=0.03", "--out", str(tmp_path / "b"), "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert abs(obj["params"]["motor_torque_constant"] - MOTOR["torque_constant"]) <= obj["ci95"]["motor_torque_constant"]
    start = json.loads((tmp_path / "b" / "fit.json").read_text())["nominal"]
    assert start == {"motor_torque_constant": 0.03}  # the fit started from the --set value


def test_unknown_voltages_end_a_window_and_a_lone_voltage_column_is_refused(motor_log):
    from ballplate_cli.analysis.rig_log import LogError

    cols = {k: np.array(v, dtype=object) for k, v in motor_log.items()}
    cols["V_beta"][50] = ""  # not recorded
    log = log_from_columns(cols)
    assert np.isnan(log.voltage[50, 0]) and np.isfinite(log.voltage[49, 0])
    res = fit_log(log, ["motor_torque_constant"], Plant(motor=MOTOR_START))
    assert not any(i0 <= 50 < i1 for i0, i1 in res.windows)  # no window integrates on from row 50
    assert any(i1 == 50 for _, i1 in res.windows)
    with pytest.raises(LogError, match="V_gamma"):
        log_from_columns({k: v for k, v in motor_log.items() if k != "V_gamma"})


# --- one-line errors, exit status 2, nothing written -------------------------------------------

def _cli_error(args, out: Path) -> str:
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert not out.exists()  # nothing half-written
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    return lines[0]


def test_unknown_fit_name_lists_the_allowed_ones_and_suggests_the_closest(short_log, tmp_path):
    log = _write_csv(tmp_path / "log.csv", short_log[0])
    out = tmp_path / "out"
    msg = _cli_error(["identify", str(log), "--fit", "I_p,m_bb", "--out", str(out)], out)
    assert "--fit" in msg and "'m_bb'" in msg and "did you mean 'm_b'" in msg
    assert all(n in msg for n in FIT_NAMES)


@pytest.mark.parametrize("case, expected", [
    ("missing", "column 'T_gamma' is missing"),
    ("decreasing", "column 't' decreases at row 6"),
    ("short", "a log needs at least 20"),
    ("text", "column 'x': row 3 is 'lost'"),
])
def test_a_bad_log_is_one_line_naming_the_file_and_the_column(case, expected, short_log, tmp_path):
    cols = {k: np.asarray(v, dtype=object) for k, v in short_log[0].items()}
    if case == "missing":
        cols.pop("T_gamma")
    elif case == "decreasing":
        cols["t"] = cols["t"].copy()
        cols["t"][5] = -1.0
    elif case == "short":
        cols = {k: v[:12] for k, v in cols.items()}
    else:
        cols["x"] = cols["x"].copy()
        cols["x"][2] = "lost"
    log = _write_csv(tmp_path / "log.csv", cols)
    out = tmp_path / "out"
    msg = _cli_error(["identify", str(log), "--out", str(out)], out)
    assert str(log) in msg and expected in msg, msg


def test_a_log_too_short_for_its_unknowns_and_a_bad_window_are_usage_errors(short_log, tmp_path):
    cols = {k: v[:25] for k, v in short_log[0].items()}
    log = _write_csv(tmp_path / "log.csv", cols)
    out = tmp_path / "out"
    msg = _cli_error(["identify", str(log), "--out", str(out), "--window", "0.02"], out)
    assert "no window" in msg and "--window" in msg
    msg = _cli_error(["identify", str(log), "--out", str(out), "--window", "-1"], out)
    assert msg.startswith("error: --window:")


def test_the_log_columns_are_the_ones_simulate_exports(tmp_path):
    """trajectory.csv of ``simulate --export csv`` and measured.csv are both valid logs."""
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", str(LAB), "--out", str(out), "--export", "csv",
                            "--export-measured", "--no-figures", "--set", "duration=0.5",
                            "--set", "metrics.discard_periods=0"])
    assert r.exit_code == 0, r.output
    import pandas as pd

    for name in ("trajectory.csv", "measured.csv"):
        df = pd.read_csv(out / name)
        assert set(LOG_COLUMNS) <= set(df.columns), name
    assert list(pd.read_csv(out / "measured.csv").columns) == list(LOG_COLUMNS)


def test_export_measured_needs_a_sampled_controller(tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", str(ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"),
                            "--out", str(out), "--export-measured"])
    assert r.exit_code == 2 and "controller.sample_rate" in r.stderr and not out.exists()


# --- several seeds, and a held-out curve ------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fit_recovers_ball_mass_and_plate_inertia_for_several_seeds(seed):
    cols, hidden = synthetic_log("{m_b: 0.1, I_p: 0.1}", 6.0, seed)
    res = fit_log(log_from_columns(cols), ["m_b", "I_p"])
    for k in ("m_b", "I_p"):
        assert abs(res.values[k] - getattr(hidden, k)) <= res.ci95[k], (k, res.values[k], getattr(hidden, k))


@pytest.mark.slow
def test_a_fit_on_the_quadrifolium_predicts_a_trifolium_log():
    """Fitted on a quadrifolium log, the plant replays a log of another rose (the trifolium,
    same hidden plant) down to the sensor noise, and better than the starting plant."""
    hidden = "{m_b: 0.2, I_p: 0.2, z_p: 0.1}"
    cols, params = synthetic_log(hidden, 6.0, seed=5)
    res = fit_log(log_from_columns(cols), ["m_b", "I_p", "z_p"])
    for k in ("m_b", "I_p", "z_p"):
        assert abs(res.values[k] - getattr(params, k)) <= res.ci95[k], k
    same_plant = tuple(f"plant.params.{k}={getattr(params, k)!r}" for k in ("m_b", "I_p", "z_p"))
    other, params_other = synthetic_log(None, 6.0, seed=5, extra=("setpoint.n=3", *same_plant))
    assert params_other == params  # the same hidden plant drives the held-out log
    held_out = log_from_columns(other)
    _, rms_fitted = predict_log(held_out, res.plant, window=1.0)
    _, rms_start = predict_log(held_out, Plant(), window=1.0)
    np.testing.assert_allclose(rms_fitted[:2], 1e-3, rtol=0.1)  # down to the camera noise
    assert np.all(rms_fitted[2:] < 0.5e-3)  # encoder quantization: 1.5 mrad / sqrt(12)
    assert np.all(rms_fitted < rms_start)
    assert np.max(rms_start[:2]) > 1.5e-3  # the starting plant visibly misses


@pytest.mark.slow
def test_friction_intervals_cover_the_hidden_constants_over_eight_seeds():
    """The 95 % intervals of the five friction constants are calibrated: over 8 seeds of a 6 s
    log (40 estimates) the squared standard scores average about 1 and about 2 of 40 fall
    outside. White angle noise of the encoders' size (0.44 mrad) replaces their quantization
    here: quantization is a deterministic function of the angle, nearly the same in every seed,
    and the intervals (which assume white noise) then cover less; the lab's 4096-count encoders
    are checked below with the looser bound that measured."""
    z = np.concatenate([friction_z_scores(6.0, seed, ("sensors.angle.counts_per_rev=null",
                                                      "sensors.angle.noise=0.00044"))[0]
                        for seed in range(8)])
    assert 0.5 <= float(np.mean(z * z)) <= 1.6, z
    assert int(np.sum(np.abs(z) > 1.96)) <= 4, z


@pytest.mark.slow
def test_friction_fit_on_quantized_encoders_stays_within_three_standard_errors():
    z = np.concatenate([friction_z_scores(6.0, seed)[0] for seed in range(8)])
    assert np.all(np.abs(z) <= 3.0), z
    assert float(np.mean(z * z)) <= 2.0, z


@pytest.mark.slow
def test_motor_constant_intervals_over_eight_seeds():
    """Measured over 8 seeds of 6 s (16 estimates): squared standard scores average 1.56, 2 of
    16 just outside their 95 % interval (|z| 2.01 and 2.07), all within 3 standard errors."""
    z = np.concatenate([motor_z_scores(6.0, seed)[0] for seed in range(8)])
    assert np.all(np.abs(z) <= 3.0), z
    assert float(np.mean(z * z)) <= 2.5, z


def test_a_log_that_is_a_folder_a_device_or_too_large_is_refused_in_one_line(tmp_path, monkeypatch):
    import ballplate_cli.analysis.rig_log as rig_log

    big = tmp_path / "big.csv"
    big.write_text(",".join(LOG_COLUMNS) + "\n" + "0,0,0,0,0,0,0\n" * 50)
    monkeypatch.setattr(rig_log, "MAX_LOG_BYTES", 100)
    for log, expected in ((tmp_path, "is a directory"), ("/dev/zero", "not a regular file"),
                          (big, "more than the 100 allowed")):
        res = runner.invoke(app, ["identify", str(log), "--fit", "m_b", "--out", str(tmp_path / "o")])
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and str(log) in lines[0] and expected in lines[0], res.output
        assert not (tmp_path / "o").exists()


def test_a_long_fit_reports_progress(short_log, monkeypatch):
    import ballplate_cli.identify.fit as F

    monkeypatch.setattr(F, "PROGRESS_SECONDS", 0.0)
    lines = []
    fit_log(log_from_columns({k: v[:200] for k, v in short_log[0].items()}), ["I_p"], progress=lines.append)
    assert lines and all(line.startswith("fit: stage ") and "replays" in line for line in lines)
    assert any("stage 2/2" in line for line in lines)
