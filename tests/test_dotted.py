"""Dotted field paths (``ballplate_cli.study.dotted``, ``--set``): list indices."""

from __future__ import annotations

import pytest

from ballplate_cli.config import ConfigError, apply_overrides
from ballplate_cli.study.dotted import get_dotted, set_dotted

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
