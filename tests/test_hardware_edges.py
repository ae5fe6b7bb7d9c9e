"""Plate-edge barrier, u-joint angle stop and the motors-off resting start."""

from __future__ import annotations

import numpy as np
import pytest

from ballplate_cli.hardware.edges import angle_stop, edge_bounce, resting_state
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import rhs

P = PlantParameters()
HW = P.half_width


@pytest.mark.parametrize("e", [0.0, 0.5, 0.8, 1.0])
def test_bounce_keeps_the_tangential_velocity_and_scales_the_normal_one(e):
    x = np.array([HW + 0.002, 0.7, 0.05, 0.3, 0.1, -0.4, -0.02, 0.1])
    x1 = x.copy()
    assert edge_bounce(x1, HW, e)
    assert x1[1] == pytest.approx(-e * 0.7, abs=1e-15)   # normal: reversed and scaled
    assert x1[5] == x[5]                                 # tangential: kept
    assert x1[0] == pytest.approx(HW - e * 0.002)        # overshoot reflected, on the plate
    np.testing.assert_array_equal(x1[[2, 3, 4, 6, 7]], x[[2, 3, 4, 6, 7]])
    y = np.array([0.0, 0.2, 0, 0, -HW - 0.001, -0.5, 0, 0])  # the -y barrier
    assert edge_bounce(y, HW, e)
    assert y[5] == pytest.approx(0.5 * e) and y[1] == 0.2 and y[4] >= -HW


def test_bounce_in_a_corner_and_no_bounce_inside_or_moving_inward():
    x = np.array([HW + 1e-3, 1.0, 0, 0, HW + 1e-3, 2.0, 0, 0])
    assert edge_bounce(x, HW, 0.5)
    np.testing.assert_allclose(x[[1, 5]], [-0.5, -1.0])
    inside = np.array([HW - 1e-6, 1.0, 0, 0, 0.0, 1.0, 0, 0])
    assert not edge_bounce(inside.copy(), HW, 0.5)
    inward = np.array([HW + 1e-4, -0.3, 0, 0, 0, 0, 0, 0])
    assert edge_bounce(inward, HW, 0.5)
    assert inward[1] == -0.3 and inward[0] <= HW  # already leaving: only put back on the plate


@pytest.mark.parametrize("e", [0.0, 0.3])
def test_angle_stop_clamps_and_zeroes_or_bounces_the_rate(e):
    lim = 0.2
    x = np.array([0, 0, 0.21, 1.5, 0, 0, -0.25, -0.4])
    assert angle_stop(x, lim, e)
    np.testing.assert_allclose(x[[2, 6]], [lim, -lim])
    np.testing.assert_allclose(x[[3, 7]], [-e * 1.5, e * 0.4])
    x = np.array([0, 0, 0.1, 5.0, 0, 0, -0.1, -5.0])
    assert not angle_stop(x, lim, e) and x[3] == 5.0


@pytest.mark.parametrize("direction", [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1)])
def test_resting_state_is_at_rest_on_the_stops_with_motors_off(direction):
    lim = 0.15
    x0 = resting_state(P, lim, direction)
    assert np.all(x0[[1, 3, 5, 7]] == 0)
    # Motors off, free plant: the ball pushes outward and the plate falls onto its stops.
    d = rhs("coupled", x0, np.zeros(2), P)
    for pos, ang in ((0, 2), (4, 6)):
        s = np.sign(x0[pos])
        if s != 0:
            assert d[pos + 1] * s > 0, "ball pushed against the barrier"
            assert d[ang + 1] * np.sign(x0[ang]) > 0, "plate pushed onto its stop"
    # ... and with barrier and stops it stays there (RK4, motors off, 1 s).
    x, h = x0.copy(), 1e-3
    for _ in range(1000):
        k1 = rhs("coupled", x, np.zeros(2), P)
        k2 = rhs("coupled", x + h / 2 * k1, np.zeros(2), P)
        k3 = rhs("coupled", x + h / 2 * k2, np.zeros(2), P)
        k4 = rhs("coupled", x + h * k3, np.zeros(2), P)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        edge_bounce(x, HW, 0.0)
        angle_stop(x, lim, 0.0)
    np.testing.assert_allclose(x[[0, 2, 4, 6]], x0[[0, 2, 4, 6]], atol=1e-5)


def test_resting_state_refuses_bad_limits():
    with pytest.raises(ValueError, match="angle limit"):
        resting_state(P, 2.0)
    with pytest.raises(ValueError, match="direction"):
        resting_state(P, 0.1, (0, 0))
