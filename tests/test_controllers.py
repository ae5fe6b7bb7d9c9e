"""Controller gains (3.12)-(3.13), (3.53)-(3.54) from LQR on the model; augmented matrices."""

import numpy as np
import pytest

from ballplate_cli.control import lqr as C
from ballplate_cli.model import plant

K_INTEGRAL_1 = [-516.2, -1209.2, -378.7, 409.1, 47.6]  # (3.12)
K_INTEGRAL_2 = [516.2, 1209.2, 378.7, 409.1, 47.6]  # (3.13)
K_FF_1 = [516.2, 1209.2, 378.7, 409.1, 47.6]  # (3.53)
K_FF_2 = [-516.2, -1209.2, -378.7, 409.1, 47.6]  # (3.54)


def test_integral_gains_match_3_12_and_3_13_to_printed_digits():
    g = C.design_gains("integral")
    np.testing.assert_array_equal(np.round(g.K1, 1), K_INTEGRAL_1)
    np.testing.assert_array_equal(np.round(g.K2, 1), K_INTEGRAL_2)
    assert g.source == "lqr"


@pytest.mark.parametrize("kind", ["feedforward", "feedforward_off"])
def test_feedforward_gains_match_3_53_and_3_54(kind):
    g = C.design_gains(kind)
    np.testing.assert_array_equal(np.round(g.K1, 1), K_FF_1)
    np.testing.assert_array_equal(np.round(g.K2, 1), K_FF_2)


def test_gains_change_with_weights():
    g = C.design_gains("integral", R=10.0)
    assert abs(g.K1[1] - (-1209.2)) > 10


def test_explicit_gains_are_used_verbatim():
    g = C.design_gains("feedforward", K1=[1, 2, 3, 4, 5], K2=[5, 4, 3, 2, 1])
    assert g.source == "explicit" and list(g.K2) == [5, 4, 3, 2, 1]


def test_augmented_matrices_match_printed_3_7_3_8_3_39_3_40():
    A1, B1, _, _ = plant.axis_matrices()
    Aa, Ba = C.integral_augmented(A1, B1)
    printed_A = np.array([[0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, -1.8786, 0, -4.1026, 0],
                          [0, 0, 0, 0, 1], [0, -20.2622, 0, 31.3281, 0]])
    printed_B = np.array([0, 0, 0.8511, 0, 9.1798])
    np.testing.assert_allclose(Aa, printed_A, rtol=5e-4, atol=0)
    np.testing.assert_allclose(Ba, printed_B, rtol=5e-4, atol=0)
    Af, Bf = C.feedforward_augmented(A1, B1)
    printed_Af = np.array([[0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, -1.8786, 0, 4.1026, 0],
                           [0, 0, 0, 0, 1], [0, 20.2622, 0, 31.3281, 0]])  # (3.39)
    np.testing.assert_allclose(Af, printed_Af, rtol=5e-4, atol=0)
    np.testing.assert_allclose(Bf, [0, 0, -0.8511, 0, 9.1798], rtol=5e-4)


@pytest.mark.parametrize("kind", ["integral", "feedforward"])
def test_slowest_closed_loop_pole_is_minus_half(kind):
    g = C.design_gains(kind)
    for poles in C.closed_loop_poles(kind, g):
        assert np.all(poles.real < 0)
        assert poles.real.max() == pytest.approx(-0.50, abs=0.01)


def test_unknown_kind_is_rejected():
    with pytest.raises(ValueError, match="allowed: integral"):
        C.design_gains("pid")
