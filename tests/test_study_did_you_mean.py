"""Misspelt names in study files (and ``sweep --grid``): one line naming the field, "did you
mean" the closest allowed name, the allowed names, exit status 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.config import (
    ConfigError,
    ControllerConfig,
    SetpointConfig,
    SimulationConfig,
    config_from_dict,
)
from ballplate_cli.config.errors import close_match
from ballplate_cli.study import spec

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
runner = CliRunner()

GOOD = {"name": "s", "periods": [5], "controllers": ["integral"], "curves": [{"n": 2, "d": 1}]}
TOP = "base, claims, controllers, curves, description, grid, name, periods, refine_edges, " \
      "run_timeout, setpoint_panels, title"
#: The allowed names are the schema's fields, in the schema's order.
CONFIG_TOP = ", ".join(SimulationConfig.model_fields)
CONTROLLER = ", ".join([*ControllerConfig.model_fields, *ControllerConfig.extra_sections()])


def _renamed(key: str, new: str) -> dict:
    return {(new if k == key else k): v for k, v in GOOD.items()}


CASES = [
    (_renamed("periods", "periodz"),
     "field 'periodz': unknown key; did you mean 'periods'? (allowed: " + TOP + ")"),
    ({**GOOD, "runs": 3}, "field 'runs': unknown key (allowed: " + TOP + ")"),
    ({**GOOD, "curves": [{"n": 2, "d": 1, "lable": "Q"}]},
     "field 'curves[0].lable': unknown key; did you mean 'label'? "
     "(allowed: d, figure, label, n, setpoint_panel)"),
    ({**GOOD, "curves": [{"n": 2, "d": 1}, {"n": 3, "d": 1, "setpoint_panels": True}]},
     "field 'curves[1].setpoint_panels': unknown key; did you mean 'setpoint_panel'? "
     "(allowed: d, figure, label, n, setpoint_panel)"),
    ({**GOOD, "base": {"controler": {"kind": "integral"}}},
     "field 'base.controler': unknown key; did you mean 'controller'? (allowed: "
     + CONFIG_TOP + ")"),
    ({**GOOD, "base": {"controller": {"tua": 2}}},
     "field 'base.controller.tua': unknown key; did you mean 'tau'? (allowed: "
     + CONTROLLER + ")"),
    ({**GOOD, "base": {"controller": {"sliding": {"lamda": 2}}}},
     "field 'base.controller.sliding.lamda': unknown key; did you mean 'lam'?"),
    ({**GOOD, "grid": {"controller.sample_rat": [25, 50]}},
     "field 'grid.controller.sample_rat': unknown config field in controller; did you mean "
     "'controller.sample_rate'? (allowed: " + CONTROLLER + ")"),
    ({**GOOD, "grid": {"sed": [0, 1]}},
     "field 'grid.sed': unknown config field; did you mean 'seed'? (allowed: " + CONFIG_TOP + ")"),
    ({**GOOD, "controllers": ["integral", "feedforwrd"]},
     "field 'controllers[1]': unknown controller kind 'feedforwrd'; did you mean 'feedforward'? "
     "(allowed: integral, sliding_mode, feedforward, feedforward_off"),
]


@pytest.mark.parametrize("study, message", CASES)
def test_a_misspelt_study_field_is_one_line_with_did_you_mean(tmp_path, study, message):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    out = tmp_path / "out"
    res = runner.invoke(app, ["study", str(path), "--out", str(out), "--backend", "serial"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1, res.output
    assert lines[0].startswith(f"error: {path}: {message}"), lines[0]
    assert not out.exists()


def test_the_allowed_lists_are_the_schema():
    assert CONFIG_TOP.startswith("name, plant, controller, setpoint, ")
    assert "sample_rate" in CONTROLLER and "tau" in CONTROLLER and "sliding" in CONTROLLER


def test_known_names_pass_including_fields_inside_free_form_sections():
    st = spec.study_from_dict({**GOOD, "base": {"controller": {"kind": "integral", "tau": 2,
                                                               "sliding": {"lam": 2}},
                                                "plant": {"params": {"r_b": 0.02}}},
                               "grid": {"controller.sample_rate": [25], "seed": [0],
                                        "sensors.position.noise": [0.0, 1e-3],
                                        "plant.params.m_b": [0.2]}})
    assert list(st.grid) == ["controller.sample_rate", "seed", "sensors.position.noise",
                             "plant.params.m_b"]
    assert spec.dotted_field_error("plant.params.m_bb").startswith(
        "unknown config field in plant.params; did you mean 'plant.params.m_b'?")


def test_sweep_grid_option_is_checked_the_same_way(tmp_path):
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(CFG), "--grid", "setpoint.perod=5,6", "--out",
                              str(out)])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert lines == ["error: --grid setpoint.perod: unknown config field in setpoint; did you "
                     "mean 'setpoint.period'? (allowed: " + ", ".join(SetpointConfig.model_fields) + ")"]
    assert not out.exists()


def test_config_files_and_study_files_share_one_suggestion_rule():
    """The config loader suggests through the same close_match (a swapped pair of letters in a
    short name is caught in both)."""
    assert close_match("tua", ["kind", "tau"]) == "tau"
    assert close_match("zzz", ["kind", "tau"]) is None
    with pytest.raises(ConfigError) as info:
        config_from_dict({"controller": {"tua": 2}}, source="c.yaml")
    assert info.value.field == "controller.tua"
    assert info.value.message.endswith("(did you mean 'tau'?)")
