"""PlantParameters: Table 1.1 defaults, ERRATA items 4, 5 and 7, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.model import codegen
from ballplate_cli.model import derivation as d
from ballplate_cli.model.params import PARAM_ORDER, PlantParameters


def test_table_1_1_defaults():
    p = PlantParameters()
    assert (p.r_b, p.m_b, p.z_b, p.z_p, p.m_p, p.I_p, p.g) == (
        0.0195, 0.225, 0.122, 0.0857, 3.98, 0.079, 9.81)
    # ERRATA item 5: 1.33 N m, not Table 1.1's 1.3.
    assert p.torque_max == 1.33


def test_torque_max_is_motor_torque_times_gear_ratio():
    p = PlantParameters()
    assert p.gear_ratio == pytest.approx(2.21, abs=0.005)  # Section 2.4
    derived = p.motor_torque * p.gear_ratio
    assert abs(p.torque_max - derived) / derived < 0.005
    # and the test can fail: Table 1.1's 1.3 N m is 2 % off the derived value.
    assert abs(1.3 - derived) / derived > 0.005


def test_I_pzz_default_is_thin_plate_value():
    p = PlantParameters()
    assert p.I_pzz is None
    assert p.I_pzz_value == pytest.approx(2 * 0.079, rel=1e-15)
    assert PlantParameters(I_pzz=0.2).I_pzz_value == 0.2
    assert p.as_dict()["I_pzz"] == pytest.approx(0.158, rel=1e-15)


def test_vector_order_matches_generated_code_and_derivation():
    assert PARAM_ORDER == codegen.PARAM_NAMES
    assert tuple(str(s) for s in d.PARAM_SYMBOLS) == PARAM_ORDER
    p = PlantParameters(I_pzz=0.3)
    v = p.vector()
    assert v.dtype == np.float64 and v.shape == (8,)
    np.testing.assert_array_equal(v, [0.0195, 0.225, 0.122, 0.0857, 3.98, 0.079, 0.3, 9.81])


@pytest.mark.parametrize("name", ["r_b", "m_b", "z_b", "z_p", "m_p", "I_p", "I_pzz", "g",
                                  "torque_max", "motor_torque", "crank_length", "half_width"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_invalid_values_raise(name, bad):
    with pytest.raises(ValueError, match=name):
        PlantParameters(**{name: bad})


def test_replace_validates_and_keeps_others():
    p = PlantParameters()
    q = p.replace(m_b=0.3)
    assert q.m_b == 0.3 and q.r_b == p.r_b and p.m_b == 0.225
    with pytest.raises(ValueError):
        p.replace(z_p=-0.1)


def test_frozen_and_hashable():
    p = PlantParameters()
    assert hash(p) == hash(PlantParameters())
    assert p != p.replace(I_pzz=0.1)
    with pytest.raises(AttributeError):
        p.m_b = 1.0  # type: ignore[misc]
