"""Tests of the configuration layer (ballplate_cli.config)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ballplate_cli.config import (
    PLANT_PARAM_NAMES,
    STATE_NAMES,
    THESIS_Q_DIAG,
    THESIS_R,
    ConfigError,
    PlantParamsConfig,
    SimulationConfig,
    apply_overrides,
    config_from_dict,
    load_config,
    parse_override,
)
from ballplate_cli.model.params import PlantParameters

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def write(tmp_path: Path, text: str, name: str = "case.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def error_of(data, source: str = "case.yaml") -> ConfigError:
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, source)
    return info.value


# ------------------------------------------------------------------------------------------
# Defaults
# ------------------------------------------------------------------------------------------


def test_defaults(tmp_path):
    cfg = load_config(write(tmp_path, "{}\n", "my_run.yaml"))
    assert cfg.name == "my_run"
    assert cfg.plant.model == "coupled"
    assert cfg.plant.axle_order == "beta_outer"
    assert cfg.plant.plate_edge is True
    assert cfg.plant_parameters() == PlantParameters()
    c = cfg.controller
    assert c.kind == "feedforward"
    assert c.tau is None and cfg.tau_value == 1.0
    assert c.smoothing == "componentwise"
    assert c.gains.Q is None and c.gains.R is None and c.gains.K1 is None and c.gains.K2 is None
    assert c.gains.R_value == THESIS_R
    assert [c.gains.Q_matrix()[i][i] for i in range(5)] == list(THESIS_Q_DIAG)
    s = c.sliding
    assert (s.lam, s.k_bl, s.bl_size, s.measurement) == (2.0, 100.0, 0.001, "global")
    assert s.bl_sat == pytest.approx(0.1)
    sp = cfg.setpoint
    assert (sp.kind, sp.n, sp.d, sp.r, sp.period, sp.x, sp.y) == ("rose", 2, 1, 0.15, 6.0, 0.0, 0.0)
    assert cfg.initial_state_vector() == [0.075, 0, 0, 0, 0.075, 0, 0, 0]
    assert cfg.duration is None and cfg.duration_value == 24.0
    assert (cfg.integrator.method, cfg.integrator.dt) == ("dopri5", 0.002)
    m = cfg.metrics
    assert (m.sample_rate, m.discard_periods, m.reference) == (30.0, 2, "desired")
    assert cfg.discard_time == 12.0
    assert cfg.output_dir == Path("results/my_run")
    assert cfg.source == str(tmp_path / "my_run.yaml")


def test_empty_file_and_null_sections_mean_defaults(tmp_path):
    assert load_config(write(tmp_path, "")).resolved() == config_from_dict({}, "case.yaml").resolved()
    cfg = load_config(write(tmp_path, "plant:\ncontroller:\n  kind: integral\n  gains:\n"))
    assert cfg.plant.model == "coupled" and cfg.controller.kind == "integral"


def test_name_from_dict_and_explicit():
    assert config_from_dict({}).name == "unnamed"
    assert config_from_dict({}, "dir/abc.yaml").name == "abc"
    cfg = config_from_dict({"name": "Run A"}, "dir/abc.yaml")
    assert cfg.name == "Run A" and cfg.output_dir == Path("results/Run_A")  # a safe file name
    assert config_from_dict({"output": {"dir": "out/x"}}).output_dir == Path("out/x")


@pytest.mark.parametrize("kind, tau", [("integral", 1.0), ("sliding_mode", 2.0),
                                       ("feedforward", 1.0), ("feedforward_off", 1.0)])
def test_tau_default_per_kind(kind, tau):
    cfg = config_from_dict({"controller": {"kind": kind}})
    assert cfg.tau_value == tau
    assert cfg.resolved()["controller"]["tau"] == tau
    assert config_from_dict({"controller": {"kind": kind, "tau": 0.5}}).tau_value == 0.5


def test_duration_default():
    assert config_from_dict({"setpoint": {"period": 5.0}}).duration_value == 20.0
    assert config_from_dict({"setpoint": {"period": 3.75}}).duration_value == 15.0
    assert config_from_dict({"setpoint": {"kind": "step", "x": -0.15}}).duration_value == 20.0
    assert config_from_dict({"setpoint": {"kind": "regulation"}}).duration_value == 20.0
    assert config_from_dict({"duration": 7.5, "setpoint": {"kind": "step"}}).duration_value == 7.5
    assert config_from_dict({"setpoint": {"kind": "step"}}).discard_time == 0.0


def test_initial_state_forms():
    cfg = config_from_dict({"initial_state": {"x": 0.1, "gamma_dot": -0.2}})
    assert cfg.initial_state_vector() == [0.1, 0, 0, 0, 0.075, 0, 0, -0.2]
    cfg = config_from_dict({"initial_state": [0, 1, 2, 3, 0.01, 5, 6, 7]})
    assert cfg.initial_state_vector() == [0.0, 1.0, 2.0, 3.0, 0.01, 5.0, 6.0, 7.0]
    assert all(isinstance(v, float) for v in cfg.initial_state_vector())
    assert config_from_dict({"initial_state": {}}).initial_state_vector()[0] == 0.075
    assert len(STATE_NAMES) == 8


def test_initial_state_wrong_length():
    e = error_of({"initial_state": [0, 0, 0]})
    assert e.field == "initial_state"
    assert "8" in e.message and "got 3" in e.message


def test_initial_state_bad_entries():
    e = error_of({"initial_state": {"z": 1}})
    assert e.field == "initial_state.z"
    assert "allowed: x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot" in e.message
    e = error_of({"initial_state": [0, 0, "a", 0, 0, 0, 0, 0]})
    assert e.field == "initial_state[2]"
    e = error_of({"initial_state": {"beta": True}})
    assert e.field == "initial_state.beta"
    e = error_of({"initial_state": "zero"})
    assert e.field == "initial_state"
    e = error_of({"initial_state": {"x": 0.3}})
    assert e.field == "initial_state.x" and "off the plate" in e.message
    cfg = config_from_dict({"initial_state": {"x": 0.3}, "plant": {"plate_edge": False}})
    assert cfg.initial_state_vector()[0] == 0.3


# ------------------------------------------------------------------------------------------
# Error messages
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("path, allowed", [
    (("plant", "model"), "coupled, decoupled, linear"),
    (("plant", "axle_order"), "beta_outer, gamma_outer"),
    (("controller", "kind"), "integral, sliding_mode, feedforward, feedforward_off, optimal_tracking, orbit_mpc"),
    (("controller", "smoothing"), "componentwise, consistent, none"),
    (("controller", "sliding", "measurement"), "global, plate"),
    (("setpoint", "kind"), "rose, step, regulation, path"),
    (("integrator", "method"), "rk4, rk2, euler, dopri5"),
    (("metrics", "reference"), "desired, smoothed"),
])
def test_enum_errors_name_file_field_and_allowed(tmp_path, path, allowed):
    text = ""
    for depth, key in enumerate(path[:-1]):
        text += "  " * depth + f"{key}:\n"
    text += "  " * (len(path) - 1) + f"{path[-1]}: pid\n"
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(p)
    e = info.value
    assert e.file == str(p)
    assert e.field == ".".join(path)
    assert e.message == f"unknown value 'pid'; allowed: {allowed}"
    assert str(e) == f"{p}: {'.'.join(path)}: unknown value 'pid'; allowed: {allowed}"
    assert "\n" not in str(e)


def test_config_error_pickles():
    import pickle

    e = ConfigError("a.yaml", "controller.tau", "must be > 0, got -1", line=None)
    again = pickle.loads(pickle.dumps(e))
    assert (again.file, again.field, again.message, str(again)) == (e.file, e.field, e.message, str(e))


def test_enum_error_suggests_close_match():
    e = error_of({"controller": {"kind": "feedfoward"}})
    assert "did you mean 'feedforward'" in e.message


@pytest.mark.parametrize("data, field, message", [
    ({"controller": {"tau": -1}}, "controller.tau", "must be > 0, got -1"),
    ({"controller": {"tau": 0}}, "controller.tau", "must be > 0, got 0"),
    ({"duration": 0}, "duration", "must be > 0, got 0"),
    ({"duration": -5.5}, "duration", "must be > 0, got -5.5"),
    ({"setpoint": {"r": 0}}, "setpoint.r", "must be > 0, got 0"),
    ({"setpoint": {"period": -6}}, "setpoint.period", "must be > 0, got -6"),
    ({"setpoint": {"n": 0}}, "setpoint.n", "must be > 0, got 0"),
    ({"setpoint": {"d": -1}}, "setpoint.d", "must be > 0, got -1"),
    ({"setpoint": {"n": 2.5}}, "setpoint.n", "must be an integer, got 2.5"),
    ({"controller": {"sliding": {"lam": 0}}}, "controller.sliding.lam", "must be > 0, got 0"),
    ({"controller": {"sliding": {"k_bl": -100}}}, "controller.sliding.k_bl", "must be > 0, got -100"),
    ({"controller": {"sliding": {"bl_size": 0}}}, "controller.sliding.bl_size", "must be > 0, got 0"),
    ({"controller": {"gains": {"R": 0}}}, "controller.gains.R", "must be > 0, got 0"),
    ({"integrator": {"dt": 0}}, "integrator.dt", "must be > 0, got 0"),
    ({"integrator": {"dt": 0.1}}, "integrator.dt", "must be <= 0.05, got 0.1"),
    ({"metrics": {"sample_rate": 0}}, "metrics.sample_rate", "must be > 0, got 0"),
    ({"metrics": {"discard_periods": -1}}, "metrics.discard_periods", "must be >= 0, got -1"),
    ({"plant": {"params": {"m_b": -0.2}}}, "plant.params.m_b", "must be > 0, got -0.2"),
    ({"plant": {"params": {"half_width": 0}}}, "plant.params.half_width", "must be > 0, got 0"),
    ({"controller": {"tau": "fast"}}, "controller.tau", "must be a number, got 'fast'"),
    ({"controller": {"tau": True}}, "controller.tau", "must be a number, got true"),
    ({"controller": {"tau": float("inf")}}, "controller.tau", "must be a finite number, got inf"),
    ({"plant": {"plate_edge": "yes"}}, "plant.plate_edge", "unknown value 'yes'; allowed: true (stop the run off the plate), false, barrier"),
    ({"controller": 5}, "controller", "must be a mapping, got 5"),
])
def test_bad_values(data, field, message):
    e = error_of(data)
    assert (e.file, e.field, e.message) == ("case.yaml", field, message)
    assert str(e) == f"case.yaml: {field}: {message}"


def test_unknown_fields():
    e = error_of({"controller": {"kind": "integral", "foo": 1}})
    assert e.field == "controller.foo"
    assert e.message == ("unknown field 'foo'; allowed: kind, sample_rate, delay, recovery, "
                         "recovery_threshold, recovery_window, recovery_horizon, model_params, optimal, "
                         "tau, smoothing, gains, sliding, mpc")
    e = error_of({"plnat": {}})
    assert e.field == "plnat"
    assert e.message.startswith("unknown field 'plnat'; allowed: name, plant, controller, ")
    assert "did you mean 'plant'" in e.message
    e = error_of({"plant": {"params": {"mass": 1}}})
    assert e.field == "plant.params.mass"
    assert ", ".join(PLANT_PARAM_NAMES) in e.message
    e = error_of({"controller": {"sliding": {"lambda": 2}}})
    assert e.field == "controller.sliding.lambda"
    assert "allowed: lam, k_bl, bl_size, measurement" in e.message


def test_plant_params_match_dataclass():
    assert tuple(PlantParamsConfig.model_fields) == PLANT_PARAM_NAMES


def test_plant_params_overrides():
    cfg = config_from_dict({"plant": {"params": {"torque_max": 2.0, "I_pzz": None}}})
    assert cfg.plant_parameters() == PlantParameters(torque_max=2.0)
    cfg = config_from_dict({"plant": {"params": {"I_pzz": 0.1, "half_width": 0.3}}})
    p = cfg.plant_parameters()
    assert p.I_pzz == 0.1 and p.half_width == 0.3
    e = error_of({"plant": {"params": {"g": None}}})
    assert e.field == "plant.params.g"


def test_plant_parameters_value_error_becomes_config_error(monkeypatch):
    cfg = config_from_dict({"plant": {"params": {"r_b": 0.02}}}, "p.yaml")

    def boom(**kwargs):
        raise ValueError("plant parameter r_b must be a positive finite number, got 0.02")

    monkeypatch.setattr("ballplate_cli.config.model.PlantParameters", boom)
    with pytest.raises(ConfigError) as info:
        cfg.plant_parameters()
    assert info.value.file == "p.yaml"
    assert info.value.field == "plant.params.r_b"


def test_top_level_not_mapping(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_config(write(tmp_path, "- 1\n- 2\n"))
    assert info.value.field == "<root>" and "mapping" in info.value.message
    assert error_of([1, 2]).field == "<root>"


def test_missing_file(tmp_path):
    p = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert info.value.file == str(p)
    assert str(info.value) == f"{p}: <file>: no such file"


def test_yaml_syntax_error_names_line(tmp_path):
    p = write(tmp_path, "controller:\n  kind: integral\n  tau: [1, 2\nsetpoint: {}\n")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    e = info.value
    assert e.file == str(p) and e.field == "<yaml>"
    assert e.line == 4
    assert "line 4" in e.message and "line 3" in e.message
    assert "\n" not in str(e)
    p = write(tmp_path, "a: b: c\n")
    with pytest.raises(ConfigError, match="line 1"):
        load_config(p)


def test_yaml_duplicate_key_is_error(tmp_path):
    p = write(tmp_path, "controller:\n  kind: integral\ncontroller:\n  tau: 2\n")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert info.value.line == 3 and "duplicate key 'controller'" in info.value.message


def test_yaml_exponent_floats(tmp_path):
    cfg = load_config(write(tmp_path, "controller:\n  sliding: {bl_size: 1e-3, k_bl: 1E2}\n"))
    assert cfg.controller.sliding.bl_size == 0.001 and cfg.controller.sliding.k_bl == 100.0


# ------------------------------------------------------------------------------------------
# Cross-field validation
# ------------------------------------------------------------------------------------------


def test_k1_without_k2_is_error():
    e = error_of({"controller": {"kind": "integral", "gains": {"K1": [1, 2, 3, 4, 5]}}})
    assert e.field == "controller.gains.K2" and "K1" in e.message
    e = error_of({"controller": {"gains": {"K2": [1, 2, 3, 4, 5]}}})
    assert e.field == "controller.gains.K1"


def test_explicit_gains():
    k1, k2 = [516.2, 1209.2, 378.7, 409.1, 47.6], [-516.2, -1209.2, -378.7, 409.1, 47.6]
    cfg = config_from_dict({"controller": {"gains": {"K1": k1, "K2": k2}}})
    assert cfg.controller.gains.explicit
    assert cfg.resolved()["controller"]["gains"]["K1"] == k1
    e = error_of({"controller": {"gains": {"K1": [1, 2, 3, 4], "K2": k2}}})
    assert e.field == "controller.gains.K1" and "5" in e.message
    e = error_of({"controller": {"gains": {"K1": [1, 2, 3, None, 5], "K2": k2}}})
    assert e.field == "controller.gains.K1[3]"


def test_explicit_gains_rejected_for_sliding_mode():
    e = error_of({"controller": {"kind": "sliding_mode",
                                 "gains": {"K1": [1, 2, 3, 4, 5], "K2": [1, 2, 3, 4, 5]}}})
    assert e.field == "controller.gains.K1" and "sliding_mode" in e.message


def test_Q_forms():
    diag = [1.0, 2.0, 3.0, 4.0, 5.0]
    a = config_from_dict({"controller": {"gains": {"Q": diag}}})
    full = [[diag[i] if i == j else 0 for j in range(5)] for i in range(5)]
    b = config_from_dict({"controller": {"gains": {"Q": full}}})
    assert a.resolved() == b.resolved()
    assert a.resolved()["controller"]["gains"]["Q"] == diag
    sym = [row[:] for row in full]
    sym[0][1] = sym[1][0] = 0.5
    c = config_from_dict({"controller": {"gains": {"Q": sym}}})
    assert c.resolved()["controller"]["gains"]["Q"] == sym
    sym[0][1] = 0.7
    assert "symmetric" in error_of({"controller": {"gains": {"Q": sym}}}).message
    assert error_of({"controller": {"gains": {"Q": [1, 2, 3, -4, 5]}}}).field == "controller.gains.Q[3]"
    assert error_of({"controller": {"gains": {"Q": [1, 2, 3]}}}).field == "controller.gains.Q"
    assert error_of({"controller": {"gains": {"Q": 5}}}).field == "controller.gains.Q"


def test_step_target_must_be_on_plate():
    cfg = config_from_dict({"setpoint": {"kind": "step", "x": -0.15}})
    assert (cfg.setpoint.x, cfg.setpoint.y) == (-0.15, 0.0)
    e = error_of({"setpoint": {"kind": "step", "x": -0.25}})
    assert e.field == "setpoint.x" and "0.25" in e.message
    e = error_of({"setpoint": {"kind": "step", "y": 0.3}})
    assert e.field == "setpoint.y"
    # 0.28 m is on a wider plate
    config_from_dict({"setpoint": {"kind": "step", "x": 0.28},
                      "plant": {"params": {"half_width": 0.3}}})
    # x, y are ignored for other kinds
    config_from_dict({"setpoint": {"kind": "regulation", "x": 1.0}})


def test_duration_must_exceed_discarded_periods():
    e = error_of({"duration": 12.0})
    assert e.field == "duration" and "12" in e.message
    e = error_of({"metrics": {"discard_periods": 4}})
    assert e.field == "metrics.discard_periods"
    assert config_from_dict({"duration": 12.5}).duration_value == 12.5
    assert config_from_dict({"metrics": {"discard_periods": 0}, "duration": 1.0}).discard_time == 0
    # not a rose: discard_periods does not matter
    config_from_dict({"setpoint": {"kind": "step"}, "duration": 1.0, "metrics": {"discard_periods": 9}})


# ------------------------------------------------------------------------------------------
# Overrides
# ------------------------------------------------------------------------------------------


def test_parse_override():
    assert parse_override("controller.tau=2") == (("controller", "tau"), 2)
    assert parse_override("controller.gains.K1=[1,2,3,4,5]") == (("controller", "gains", "K1"),
                                                               [1, 2, 3, 4, 5])
    assert parse_override("setpoint.kind=step") == (("setpoint", "kind"), "step")
    assert parse_override("controller.sliding.bl_size=1e-3") == (("controller", "sliding",
                                                                  "bl_size"), 0.001)
    assert parse_override(" duration = 7.5 ") == (("duration",), 7.5)
    assert parse_override("controller.tau=null") == (("controller", "tau"), None)
    assert parse_override("controller.tau=") == (("controller", "tau"), None)
    assert parse_override("initial_state={x: 0.1}") == (("initial_state",), {"x": 0.1})
    assert parse_override("name=a=b") == (("name",), "a=b")


@pytest.mark.parametrize("text", ["controller.tau", "=2", "controller..tau=1", "1abc=2",
                                  "controller.tau=[1,", "a b=1"])
def test_parse_override_bad_syntax(text):
    with pytest.raises(ConfigError) as info:
        parse_override(text)
    assert info.value.field == "--set"
    assert "\n" not in str(info.value)


def test_load_config_with_overrides(tmp_path):
    p = write(tmp_path, "controller:\n  kind: integral\nsetpoint:\n  period: 6\n")
    cfg = load_config(p, ["controller.tau=2"])
    assert cfg.tau_value == 2.0 and cfg.controller.kind == "integral"
    # nested keys that do not exist yet are created
    cfg = load_config(p, ["controller.sliding.lam=3", "plant.params.torque_max=2.5",
                          "metrics.reference=smoothed"])
    assert cfg.controller.sliding.lam == 3.0
    assert cfg.plant_parameters().torque_max == 2.5
    assert cfg.metrics.reference == "smoothed"
    # lists
    cfg = load_config(p, ["initial_state=[0,0,0,0,0,0,0,0]",
                          "controller.gains.K1=[1,2,3,4,5]", "controller.gains.K2=[5,4,3,2,1]"])
    assert cfg.initial_state_vector() == [0.0] * 8
    assert cfg.controller.gains.K1 == [1.0, 2.0, 3.0, 4.0, 5.0]
    # later overrides win; the name can be overridden
    cfg = load_config(p, ["controller.tau=2", "controller.tau=3", "name=other"])
    assert cfg.tau_value == 3.0 and cfg.output_dir == Path("results/other")


def test_override_errors(tmp_path):
    p = write(tmp_path, "controller:\n  kind: integral\n")
    with pytest.raises(ConfigError) as info:
        load_config(p, ["controller.tau=-2"])
    e = info.value
    assert e.file == str(p) and e.field == "controller.tau"
    assert "must be > 0, got -2" in e.message and "--set controller.tau=-2" in e.message
    with pytest.raises(ConfigError) as info:
        load_config(p, ["controller.kind.x=1"])
    assert info.value.field == "controller.kind" and "not a mapping" in info.value.message
    with pytest.raises(ConfigError) as info:
        load_config(p, ["controller.gains.K1=[1,2,3,4,5]"])
    assert info.value.field == "controller.gains.K2"
    with pytest.raises(ConfigError) as info:
        load_config(p, ["oops"])
    assert info.value.field == "--set"


def test_apply_overrides_does_not_mutate():
    raw = {"controller": {"kind": "integral"}}
    out = apply_overrides(raw, ["controller.tau=2", "plant.params.g=9.8"])
    assert raw == {"controller": {"kind": "integral"}}
    assert out == {"controller": {"kind": "integral", "tau": 2}, "plant": {"params": {"g": 9.8}}}


# ------------------------------------------------------------------------------------------
# resolved()
# ------------------------------------------------------------------------------------------


def test_resolved_is_complete_json_and_stable(tmp_path):
    p = write(tmp_path, "controller:\n  kind: sliding_mode\nsetpoint:\n  period: 5.15\n", "s.yaml")
    r1 = load_config(p).resolved()
    r2 = load_config(p).resolved()
    assert r1 == r2
    text = json.dumps(r1, sort_keys=True)
    assert json.dumps(r2, sort_keys=True) == text
    assert json.loads(text) == r1
    assert list(r1) == ["name", "plant", "controller", "setpoint", "initial_state", "duration",
                        "integrator", "metrics", "output"]
    assert r1["controller"]["tau"] == 2.0
    assert r1["duration"] == pytest.approx(4 * 5.15)
    assert r1["initial_state"] == [0.075, 0.0, 0.0, 0.0, 0.075, 0.0, 0.0, 0.0]
    assert r1["plant"]["params"]["I_pzz"] == pytest.approx(2 * 0.079)
    assert set(r1["plant"]["params"]) == set(PLANT_PARAM_NAMES)
    assert r1["controller"]["gains"] == {"Q": list(THESIS_Q_DIAG), "R": THESIS_R,
                                         "K1": None, "K2": None}
    assert r1["output"] == {"dir": "results/s"}


def test_resolved_same_for_equivalent_spellings():
    a = config_from_dict({"initial_state": {"x": 0.075, "y": 0.075}, "controller": {"tau": 1}})
    b = config_from_dict({"initial_state": [0.075, 0, 0, 0, 0.075, 0, 0, 0], "duration": 24})
    assert a.resolved() == b.resolved()
    assert json.dumps(a.resolved()) == json.dumps(b.resolved())
    c = config_from_dict({"controller": {"tau": 1.5}})
    assert c.resolved() != a.resolved()


def test_resolved_round_trips():
    cfg = config_from_dict({"name": "x", "controller": {"kind": "integral", "gains": {
        "K1": [1, 2, 3, 4, 5], "K2": [1, 2, 3, 4, 5]}}, "setpoint": {"kind": "step", "x": 0.1}})
    r = cfg.resolved()
    again = config_from_dict(r)
    assert isinstance(again, SimulationConfig)
    assert again.resolved() == r


def test_configs_are_frozen():
    cfg = config_from_dict({})
    with pytest.raises(Exception):
        cfg.duration = 3.0  # type: ignore[misc]


# ------------------------------------------------------------------------------------------
# The scenario files in configs/
# ------------------------------------------------------------------------------------------


CONFIG_FILES = sorted(CONFIGS.glob("*.yaml"))

EXPECTED = {
    "fig3_05_integral_regulation": ("integral", "regulation", None, "coupled"),
    "fig3_06_integral_step": ("integral", "step", None, "coupled"),
    "fig3_07_integral_quadrifolium_6s": ("integral", "rose", 6.0, "coupled"),
    "fig3_12_sliding_mode_quadrifolium_6s": ("sliding_mode", "rose", 6.0, "coupled"),
    "fig3_16_sliding_mode_quadrifolium_5p15s": ("sliding_mode", "rose", 5.15, "coupled"),
    "fig3_20_sliding_mode_regulation": ("sliding_mode", "regulation", None, "coupled"),
    "fig3_22_sliding_mode_step": ("sliding_mode", "step", None, "coupled"),
    "fig3_26_feedforward_regulation": ("feedforward", "regulation", None, "coupled"),
    "fig3_27_feedforward_step": ("feedforward", "step", None, "coupled"),
    "fig3_28_feedforward_quadrifolium_6s": ("feedforward", "rose", 6.0, "coupled"),
    "fig3_29_feedforward_quadrifolium_3p75s": ("feedforward", "rose", 3.75, "coupled"),
    "fig3_32_feedforward_off_linear_quadrifolium_6s": ("feedforward_off", "rose", 6.0, "linear"),
    "fig3_33_feedforward_linear_quadrifolium_6s": ("feedforward", "rose", 6.0, "linear"),
}


def test_every_chapter3_scenario_has_a_config():
    assert {p.stem for p in CONFIG_FILES} >= set(EXPECTED)


@pytest.mark.parametrize("path", CONFIG_FILES, ids=lambda p: p.stem)
def test_config_file_loads(path):
    cfg = load_config(path)
    assert cfg.name == path.stem
    assert path.read_text(encoding="utf-8").startswith("# Figure")
    json.dumps(cfg.resolved())
    assert cfg.initial_state_vector() == [0.075, 0, 0, 0, 0.075, 0, 0, 0]
    assert cfg.setpoint.r == 0.15 and cfg.setpoint.n == 2 and cfg.setpoint.d == 1
    if path.stem in EXPECTED:
        kind, sp_kind, period, model = EXPECTED[path.stem]
        assert cfg.controller.kind == kind
        assert cfg.setpoint.kind == sp_kind
        assert cfg.plant.model == model
        assert cfg.tau_value == (2.0 if kind == "sliding_mode" else 1.0)
        if period is not None:
            assert cfg.setpoint.period == period
            assert cfg.duration_value == pytest.approx(4 * period)
        if sp_kind == "step":
            assert (cfg.setpoint.x, cfg.setpoint.y) == (-0.15, 0.0)
        if kind == "sliding_mode":
            s = cfg.controller.sliding
            assert (s.lam, s.k_bl, s.bl_size, s.measurement) == (2.0, 100.0, 0.001, "global")


# ------------------------------------------------------------------------------------------
# Named curves, off-plate setpoints, output.rate, settings that do not apply
# ------------------------------------------------------------------------------------------


def test_curve_names_are_aliases_of_the_study_rose_names():
    from ballplate_cli.config import ROSE_CURVES
    from ballplate_cli.study.curves import ROSE_NAMES

    slug = {v.lower().replace("ü", "u").replace("ç", "c").replace(" ", "_"): k
            for k, v in ROSE_NAMES.items()}
    assert {name: nd for name, nd in ROSE_CURVES.items()} == slug
    for name, (n, d) in ROSE_CURVES.items():
        sp = config_from_dict({"setpoint": {"curve": name}}).resolved()["setpoint"]
        assert (sp["n"], sp["d"]) == (n, d) and "curve" not in sp


def test_curve_with_matching_n_d_is_accepted_and_conflicts_name_the_field():
    cfg = config_from_dict({"setpoint": {"curve": "trifolium", "n": 3}})
    assert (cfg.setpoint.n, cfg.setpoint.d) == (3, 1)
    err = error_of({"setpoint": {"curve": "trifolium", "d": 2}})
    assert err.field == "setpoint.d" and "conflicts with curve: trifolium" in err.message
    err = error_of({"setpoint": {"curve": "trifollium"}})
    assert err.field == "setpoint.curve" and "did you mean 'trifolium'" in err.message


def test_a_desired_path_off_the_plate_is_an_error_unless_allowed():
    err = error_of({"setpoint": {"r": 0.3}})
    assert err.field == "setpoint.r" and "half_width = 0.25" in err.message
    assert "plant.allow_offplate_setpoint" in err.message
    config_from_dict({"setpoint": {"r": 0.25}})  # on the edge is on the plate
    config_from_dict({"setpoint": {"r": 0.3}, "plant": {"params": {"half_width": 0.35}}})
    config_from_dict({"setpoint": {"r": 0.5, "kind": "step"}})  # r does not apply to a step
    cfg = config_from_dict({"setpoint": {"r": 0.3}, "plant": {"allow_offplate_setpoint": True}})
    res = cfg.resolved()
    assert res["plant"]["allow_offplate_setpoint"] is True
    assert config_from_dict(res).resolved() == res


def test_new_fields_at_their_defaults_keep_the_resolved_dict_and_run_ids():
    from ballplate_cli.sweep_engine.grid import run_id

    res = config_from_dict({}).resolved()
    assert "allow_offplate_setpoint" not in res["plant"] and res["output"] == {"dir": "results/unnamed"}
    assert run_id(res) == run_id(config_from_dict({"plant": {"allow_offplate_setpoint": False},
                                                   "output": {"rate": None}}).resolved())
    rated = config_from_dict({"output": {"rate": 50}}).resolved()
    assert rated["output"]["rate"] == 50.0
    assert error_of({"output": {"rate": 0}}).field == "output.rate"


@pytest.mark.parametrize("data,field", [
    ({"integrator": {"dt": 0.004}}, "integrator.dt"),
    ({"integrator": {"method": "rk4", "rtol": 1e-6}}, "integrator.rtol"),
    ({"controller": {"smoothing": "none", "tau": 2}}, "controller.tau"),
    ({"controller": {"kind": "integral", "sliding": {"lam": 3}}}, "controller.sliding.lam"),
    ({"controller": {"kind": "sliding_mode", "gains": {"R": 10}}}, "controller.gains.R"),
    ({"setpoint": {"kind": "step", "period": 3}}, "setpoint.period"),
    ({"setpoint": {"x": 0.1}}, "setpoint.x"),
    ({"plant": {"model": "decoupled", "axle_order": "gamma_outer"}}, "plant.axle_order"),
])
def test_settings_that_do_not_apply_are_reported(data, field):
    from ballplate_cli.config import ineffective_settings

    assert [f for f, _ in ineffective_settings(config_from_dict(data))] == [field]


def test_settings_that_apply_or_are_null_are_not_reported():
    from ballplate_cli.config import ineffective_settings

    for data in ({}, {"integrator": {"method": "rk4", "dt": 0.001}}, {"controller": {"tau": None}},
                 {"controller": {"kind": "sliding_mode", "sliding": {"lam": 3}}},
                 {"setpoint": {"kind": "step", "x": 0.1}}):
        assert ineffective_settings(config_from_dict(data)) == []
    for path in sorted(CONFIGS.glob("*.yaml")):
        assert ineffective_settings(load_config(path)) == [], path.name


def test_effective_settings_leave_out_what_did_not_apply():
    from ballplate_cli.config import effective_settings

    s = effective_settings(config_from_dict({"controller": {"smoothing": "none"}}))
    assert "tau" not in s and "dt" not in s and "measurement" not in s
    assert s["integrator"] == "dopri5" and s["rtol"] == 1e-5
    s = effective_settings(config_from_dict({"controller": {"kind": "sliding_mode"},
                                             "integrator": {"method": "rk4"}}))
    assert s["tau"] == 2.0 and s["measurement"] == "global" and s["dt"] == 0.002
    assert "rtol" not in s
