"""Dotted field paths (``ballplate_cli.sweep_engine.dotted``, ``--set``): list indices."""

from __future__ import annotations

from pathlib import Path

import pytest

from ballplate_cli.config import ConfigError, apply_overrides
from ballplate_cli.sweep_engine.dotted import get_dotted, set_dotted

ROOT = Path(__file__).resolve().parents[1]
CFG = {"controller": {"kind": "feedforward"},
       "disturbances": [{"kind": "poke", "time": 3.0, "velocity": [0.2, 0.0]}]}


def test_a_whole_number_indexes_an_existing_list_element():
    assert get_dotted(CFG, "disturbances.0.velocity.1") == 0.0
    out = set_dotted(CFG, "disturbances.0.velocity.0", 0.4)
    assert out["disturbances"][0]["velocity"] == [0.4, 0.0]
    assert CFG["disturbances"][0]["velocity"] == [0.2, 0.0]  # the input is not modified
    assert set_dotted(CFG, "disturbances.0.time", 7.0)["disturbances"][0]["time"] == 7.0


def test_an_index_outside_the_list_is_refused_not_appended():
    assert get_dotted(CFG, "disturbances.1.time", None) is None
    with pytest.raises(TypeError, match="list of 1; '1' is not an index"):
        set_dotted(CFG, "disturbances.1.time", 1.0)
    with pytest.raises(TypeError, match="list of 2; '2' is not an index"):
        set_dotted(CFG, "disturbances.0.velocity.2", 1.0)


def test_set_override_with_an_index():
    out = apply_overrides(CFG, ["disturbances.0.velocity.0=0.3", "disturbances.0.time=7"])
    assert out["disturbances"][0] == {"kind": "poke", "time": 7, "velocity": [0.3, 0.0]}
    with pytest.raises(ConfigError, match=r"disturbances is a list of 1, '3' is not an index in "
                                          r"it \(0..0\)"):
        apply_overrides(CFG, ["disturbances.3.time=1"])
    with pytest.raises(ConfigError, match="controller.kind is 'feedforward', not a mapping"):
        apply_overrides(CFG, ["controller.kind.0=1"])


def _study(tmp_path, axis: str):
    from ballplate_cli.study.spec import load_study

    text = (ROOT / "studies" / "hardware_poke_strength.yaml").read_text()
    f = tmp_path / "s.yaml"
    f.write_text(text.replace("disturbances.0.time:", f"{axis}:"))
    return load_study(f)


def test_a_study_grid_can_vary_one_element_of_a_base_list(tmp_path):
    from ballplate_cli.study.expansion import study_configs

    st = _study(tmp_path, "disturbances.0.time")
    cfgs, fields = study_configs(st)
    assert "disturbances.0.velocity.0" in fields and len(cfgs) == 60
    pokes = {(c["disturbances"][0]["velocity"][0], c["disturbances"][0]["time"]) for c in cfgs}
    assert pokes == {(v, t) for v in (0.1, 0.2, 0.3, 0.4, 0.5) for t in (3.0, 7.0)}


@pytest.mark.parametrize("axis, message", [
    ("disturbances.2.time", r"'grid.disturbances.2.time': base.disturbances has 1 entry; "
                            r"index 2 is outside it \(0..0\)"),
    ("controller.0.time", r"'grid.controller.0.time': unknown config field in controller "),
    ("disturbances.0.time.0", r"'grid.disturbances.0.time.0': base.disturbances.0.time is not "
                              r"a list"),
    ("disturbances.0.velocity.2", r"base.disturbances.0.velocity has 2 entries; index 2"),
])
def test_bad_list_indices_in_a_study_grid_are_one_line_errors(tmp_path, axis, message):
    with pytest.raises(ValueError, match=message):
        _study(tmp_path, axis)
