"""One value reader: config files, study files, ``--set``, ``--grid`` and the API read a value alike."""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ballplate_cli.config import config_from_dict, load_raw_config, parse_override
from ballplate_cli.config.values import load_yaml, parse_value
from ballplate_cli.study.expansion import study_configs
from ballplate_cli.study.spec import load_study
from ballplate_cli.sweep_engine.grid import parse_grid

ROOT = Path(__file__).resolve().parents[1]
Q_TEXT = "[1e7,1e8,1e6,0.5,0.1]"

# text -> value, as a YAML 1.2 core reader reads it
CASES = [
    ("1e7", 1e7),
    ("-2.5E+2", -250.0),
    ("1e-3", 1e-3),
    (".5", 0.5),
    ("10", 10),
    ("010", 10),
    ("0x1F", 31),
    ("0o17", 15),
    (".inf", math.inf),
    ("true", True),
    ("False", False),
    ("yes", "yes"),
    ("off", "off"),
    ("null", None),
    ("2024-01-02", "2024-01-02"),
    ("'1'", "1"),
    ("step", "step"),
    ("[1e7, 2, 0.5]", [1e7, 2, 0.5]),
    ("{x: 1e-1}", {"x": 0.1}),
]


def _same(a, b):
    """Equal and of the same types, all the way down."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _study_text(grid_values: str) -> str:
    return ("name: values\nperiods: [6]\ncontrollers: [integral]\n"
            "curves: [{n: 2, d: 1}]\n"
            "base:\n  controller:\n    gains:\n      R: 1e3\n"
            f"grid:\n  controller.tau: {grid_values}\n")


@pytest.mark.parametrize("text, expected", CASES)
def test_every_reader_gives_the_same_value(text, expected, tmp_path):
    via_set = parse_override(f"a.b={text}")[1]
    field, grid_values = parse_grid(f"a.b={text}")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(f"a:\n  b: {text}\n", encoding="utf-8")
    via_file = load_raw_config(cfg)["a"]["b"]
    for got in (parse_value(text), via_set, grid_values[0], via_file, load_yaml(f"v: {text}")["v"]):
        assert _same(got, expected), (text, got, expected)
    assert field == "a.b" and len(grid_values) == 1


def test_grid_list_of_floats_matches_set():
    _, values = parse_grid(f"controller.gains.Q={Q_TEXT}")
    _, set_value = parse_override(f"controller.gains.Q={Q_TEXT}")
    assert values == [set_value]
    assert _same(set_value, [1e7, 1e8, 1e6, 0.5, 0.1])
    assert config_from_dict({"controller": {"gains": {"Q": values[0]}}}).controller.gains.Q \
        == config_from_dict({"controller": {"gains": {"Q": set_value}}}).controller.gains.Q


def test_grid_of_several_lists_and_quoted_commas():
    _, values = parse_grid("a=[1e7, 2],[1e-3],'x,y',1e2")
    assert _same(values, [[1e7, 2], [1e-3], "x,y", 100.0])


def test_study_file_reads_numbers_like_config_files(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(_study_text("[5e-1, 2e0]"), encoding="utf-8")
    study = load_study(path)
    assert _same(study.grid["controller.tau"], [0.5, 2.0])
    assert _same(study.base["controller"]["gains"]["R"], 1e3)
    configs, _ = study_configs(study)
    # the expanded runs validate (a string '1e3' would be rejected as "must be a number")
    resolved = [config_from_dict(c).controller for c in configs]
    assert [(c.gains.R, c.tau) for c in resolved] == [(1e3, 0.5), (1e3, 2.0)]


def test_study_file_rejects_a_key_given_twice(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(_study_text("[1, 2]") + "periods: [7]\n", encoding="utf-8")
    with pytest.raises(ValueError, match="duplicate key 'periods'"):
        load_study(path)


def test_parse_value_error_is_one_line():
    with pytest.raises(ValueError, match="cannot parse") as info:
        parse_value("[1,")
    assert "\n" not in str(info.value)


def test_cli_grid_of_float_lists_dry_run(tmp_path):
    cfg = ROOT / "configs" / "fig3_07_integral_quadrifolium_6s.yaml"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "ballplate_cli.cli", "sweep", str(cfg), "--dry-run",
         "--out", str(tmp_path / "out"), "--grid", f"controller.gains.Q={Q_TEXT},[1,1,1,1,1]"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "2 runs; varying fields: controller.gains.Q" in proc.stdout
