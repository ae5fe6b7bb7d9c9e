"""Actuators (thesis Section 2.4): gear ratio, crank-rod linkage, torque-speed limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize

from ballplate_cli.hardware.actuators import (
    AP_ARM,
    AP_CRANK,
    AP_DIR,
    AP_ROD,
    actuate,
    design_actuator,
    linkage_motor_angle,
    linkage_ratio,
)
from ballplate_cli.model.params import PlantParameters

P = PlantParameters()


def _apply(ap, u_cmd, beta=0.0, beta_dot=0.0, gamma=0.0, gamma_dot=0.0):
    u = np.empty(2)
    actuate(np.asarray(u_cmd, float), np.array([0, 0, beta, beta_dot, 0, 0, gamma, gamma_dot]), ap, u)
    return u


def test_gear_ratio_is_todays_saturation_exactly():
    ap = design_actuator(None, P)
    rng = np.random.default_rng(0)
    for _ in range(200):
        cmd = rng.uniform(-3, 3, 2)
        x = rng.uniform(-1, 1, 8)
        u = np.empty(2)
        actuate(cmd, x, ap, u)
        np.testing.assert_array_equal(u, np.clip(cmd, -P.torque_max, P.torque_max))


@pytest.mark.parametrize("direction", ["outward", "inward"])
@pytest.mark.parametrize("rod", [0.05, 0.15, 0.4])
def test_linkage_at_zero_angle_reduces_to_the_gear_ratio(direction, rod):
    ap = design_actuator({"model": "linkage", "rod_length": rod, "crank_direction": direction}, P)
    n0 = linkage_ratio(0.0, ap)
    assert round(n0, 2) == 2.21  # thesis Section 2.4
    assert n0 == pytest.approx(0.25 / 0.113, rel=1e-12)
    assert linkage_motor_angle(0.0, ap) == pytest.approx(0.0, abs=1e-12)
    # small commands pass unchanged at level; the motor's 0.6 N m saturates at 0.6 x 2.21
    np.testing.assert_allclose(_apply(ap, [0.5, -0.3]), [0.5, -0.3], rtol=1e-14)
    np.testing.assert_allclose(_apply(ap, [5.0, -5.0]), [0.6 * n0, -0.6 * n0], rtol=1e-14)


def _crank_tip(phi, ap):
    a, rc, L, d = ap[AP_ARM], ap[AP_CRANK], ap[AP_ROD], ap[AP_DIR]
    return np.array([a - d * rc + d * rc * math.cos(phi), -L + d * rc * math.sin(phi)])


def _independent_phi(theta, ap):
    """Solve the loop closure |P(theta) - C(phi)| = L for phi near 0 by root bracketing."""
    a, L = ap[AP_ARM], ap[AP_ROD]
    p = np.array([a * math.cos(theta), a * math.sin(theta)])
    f = lambda phi: np.linalg.norm(p - _crank_tip(phi, ap)) - L  # noqa: E731
    grid = np.linspace(-1.2, 1.2, 241)
    vals = [f(g) for g in grid]
    roots = [scipy.optimize.brentq(f, grid[i], grid[i + 1], xtol=1e-15)
             for i in range(len(grid) - 1) if vals[i] * vals[i + 1] < 0]
    return min(roots, key=abs)


@pytest.mark.parametrize("direction", ["outward", "inward"])
def test_linkage_ratio_is_the_virtual_work_ratio_of_the_closed_loop(direction):
    ap = design_actuator({"model": "linkage", "crank_direction": direction}, P)
    d = ap[AP_DIR]
    h = 1e-6
    for theta in (-0.25, -0.1, 0.03, 0.15, 0.25):
        phi = linkage_motor_angle(theta, ap)
        assert phi == pytest.approx(_independent_phi(theta, ap), abs=1e-9)
        pt = np.array([P.half_width * math.cos(theta), P.half_width * math.sin(theta)])
        assert np.linalg.norm(pt - _crank_tip(phi, ap)) == pytest.approx(ap[AP_ROD], rel=1e-12)
        dphi = (_independent_phi(theta + h, ap) - _independent_phi(theta - h, ap)) / (2 * h)
        assert linkage_ratio(theta, ap) == pytest.approx(d * dphi, rel=1e-6)


def test_long_rod_limit_matches_the_closed_form():
    """L -> infinity: the rod stays vertical, r_c sin(phi) = a sin(theta), so
    n = a cos(theta) / (r_c cos(phi))."""
    ap = design_actuator({"model": "linkage", "rod_length": 1e5}, P)
    a, rc = P.half_width, P.crank_length
    for theta in (-0.3, -0.1, 0.2, 0.4):
        phi = math.asin(a * math.sin(theta) / rc)
        assert linkage_ratio(theta, ap) == pytest.approx(a * math.cos(theta) / (rc * math.cos(phi)),
                                                         rel=1e-4)


def test_uncompensated_linkage_is_a_model_error_compensated_is_not():
    cfg = {"model": "linkage"}
    ap = design_actuator(cfg, P)
    apc = design_actuator({**cfg, "compensate": True}, P)
    beta, gamma = 0.2, -0.15
    n_b, n_g = linkage_ratio(beta, ap), linkage_ratio(gamma, ap)
    G = P.gear_ratio
    np.testing.assert_allclose(_apply(ap, [0.3, 0.2], beta=beta, gamma=gamma),
                               [0.3 * n_b / G, 0.2 * n_g / G], rtol=1e-14)
    np.testing.assert_allclose(_apply(apc, [0.3, 0.2], beta=beta, gamma=gamma), [0.3, 0.2],
                               rtol=1e-14)


@pytest.mark.parametrize("model", ["gear_ratio", "linkage"])
def test_torque_speed_limit_of_a_voltage_limited_motor(model):
    stall, w0 = 1.0, 40.0
    ap = design_actuator({"model": model,
                          "torque_speed": {"stall_torque": stall, "no_load_speed": w0}}, P)
    G = P.gear_ratio
    rate = 0.5 * w0 / G  # motor at half its no-load speed (at level: ratio G)
    u = _apply(ap, [10.0, -10.0], beta_dot=rate, gamma_dot=rate)
    tm_cont = P.torque_max / G if model == "gear_ratio" else P.motor_torque
    assert u[0] == pytest.approx(G * min(tm_cont, stall * 0.5), rel=1e-12)   # driving: 1 - w/w0
    assert u[1] == pytest.approx(-G * min(tm_cont, stall * 1.5), rel=1e-12)  # braking: 1 + w/w0
    # faster than no-load: the motor can only brake
    u = _apply(ap, [10.0, 10.0], beta_dot=1.5 * w0 / G, gamma_dot=0.0)
    assert u[0] == pytest.approx(-0.5 * stall * G, rel=1e-12)
    assert u[1] == pytest.approx(G * tm_cont, rel=1e-12)


@pytest.mark.parametrize("cfg, match", [
    ({"model": "belt"}, "model"),
    ({"model": "linkage", "rod_length": 0}, "rod_length"),
    ({"model": "linkage", "crank_direction": "up"}, "crank_direction"),
    ({"torque_speed": {"stall_torque": 1.0}}, "no_load_speed"),
    ({"gear": 2.0}, "unknown"),
])
def test_bad_actuator_config_is_refused(cfg, match):
    with pytest.raises(ValueError, match=match):
        design_actuator(cfg, P)
