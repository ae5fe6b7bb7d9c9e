"""Friction plant (``ballplate_cli.model.plant:thesis_plant_friction``): axle viscous and Coulomb
friction and the ball's rolling resistance, checked against closed forms and the energy balance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_input, random_state
from scipy.integrate import solve_ivp

from ballplate_cli import api
from ballplate_cli.loop.scenario import FRICTION_PLANT, make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.model import plant
from ballplate_cli.model.params import FrictionParameters, PlantParameters

MODELS = [("coupled", "beta_outer"), ("coupled", "gamma_outer"), ("decoupled", "beta_outer"),
          ("linear", "beta_outer")]
P = PlantParameters()
#: A plate alone on its axle: ball and gravity so small that the plate is a free rotor.
ROTOR = P.replace(m_b=1e-6, z_p=1e-6, g=1e-3)
#: A plate too heavy to move: the ball rolls on a level, clamped plate.
CLAMPED = P.replace(I_p=1e7, I_pzz=1e7, m_p=1e3, z_p=1e-6)


def _rhs(model, axle, params, friction):
    pp = plant.friction_plant_vector(model, params, friction, axle)
    u = np.zeros(2)

    def f(t, x):
        dx = np.empty(8)
        plant.thesis_plant_friction(np.ascontiguousarray(x), u, pp, dx)
        return dx
    return f, pp


@pytest.mark.parametrize("model, axle", MODELS)
def test_zero_friction_is_the_default_plant_bit_for_bit(model, axle):
    pv = plant.plant_vector(model, P, axle)
    fv = plant.friction_plant_vector(model, P, FrictionParameters(), axle)
    rng = np.random.default_rng(5)
    a, b = np.empty(8), np.empty(8)
    for _ in range(300):
        x, u = random_state(rng), random_input(rng)
        plant.thesis_plant(x, u, pv, a)
        plant.thesis_plant_friction(x, u, fv, b)
        assert np.array_equal(a, b)


def test_linear_models_force_response_is_its_input_matrix():
    """The linear model takes friction through M(0)^-1, whose axle columns are B."""
    _, B = plant.linear_matrices(P)
    minv = np.linalg.inv(plant.mass_matrix(P))
    np.testing.assert_allclose(minv[:, [1, 3]], B[[1, 3, 5, 7]], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("model, axle", MODELS)
def test_viscous_axle_spins_down_exponentially(model, axle):
    b = 0.02
    f, _ = _rhs(model, axle, ROTOR, FrictionParameters(viscous=(b, 0.0)))
    J = plant.mass_matrix(ROTOR, axle)[1, 1]
    w0 = 0.2  # slow enough that the (tiny) ball is not flung out, which would change J
    t = np.linspace(0.0, 3.0 * J / b, 40)
    sol = solve_ivp(f, (0.0, t[-1]), [0, 0, 0, w0, 0, 0, 0, 0], t_eval=t, rtol=1e-11, atol=1e-13)
    assert sol.success
    np.testing.assert_allclose(sol.y[3], w0 * np.exp(-b * t / J), rtol=2e-4)


@pytest.mark.parametrize("model, axle", MODELS)
def test_coulomb_friction_stops_the_axle_in_the_analytic_time(model, axle):
    tc, ws, w0 = 0.05, 1e-4, 1.0
    f, _ = _rhs(model, axle, ROTOR, FrictionParameters(coulomb=(0.0, tc), axle_smoothing=ws))
    J = plant.mass_matrix(ROTOR, axle)[3, 3]
    t_stop = J * w0 / tc
    tau = J * ws / tc  # the smoothed friction's time constant below w_s
    t = np.array([0.25, 0.5, 0.75, 0.95]) * t_stop
    x0 = [0, 0, 0, 0, 0, 0, 0, w0]
    sol = solve_ivp(f, (0.0, t_stop + 30 * tau), x0, method="LSODA", rtol=1e-10, atol=1e-12,
                    dense_output=True)
    assert sol.success
    np.testing.assert_allclose(sol.sol(t)[7], w0 - tc * t / J, rtol=1e-4)
    assert abs(sol.sol(t_stop + 30 * tau)[7]) < ws  # stopped (within the smoothing)
    assert abs(sol.sol(t_stop - 30 * tau)[7] - 30 * tau * tc / J) < 2 * ws


def test_rolling_resistance_decelerates_the_ball_at_five_sevenths_c_rr_g():
    """On a plate that cannot move the rolling ball (m_eff = 7/5 m_b) decelerates at
    5/7 c_rr g until it stops."""
    c_rr, v0 = 0.01, 0.1
    f, _ = _rhs("coupled", "beta_outer", CLAMPED, FrictionParameters(rolling=c_rr))
    a = 5.0 / 7.0 * c_rr * CLAMPED.g
    t = np.linspace(0.0, 0.9 * v0 / a, 10)
    sol = solve_ivp(f, (0.0, t[-1]), [0, 0.6 * v0, 0, 0, 0, 0.8 * v0, 0, 0], t_eval=t, rtol=1e-11,
                    atol=1e-13)
    speed = np.hypot(sol.y[1], sol.y[5])
    np.testing.assert_allclose(speed, v0 - a * t, rtol=1e-5)
    np.testing.assert_allclose(sol.y[5] / sol.y[1], 0.8 / 0.6, rtol=1e-9)  # straight line


@pytest.mark.parametrize("axle", ["beta_outer", "gamma_outer"])
def test_friction_power_is_the_energy_loss_and_never_positive(axle):
    fr = FrictionParameters(viscous=(0.01, 0.02), coulomb=(0.03, 0.01), rolling=0.005)
    f, pp = _rhs("coupled", axle, P, fr)
    f0, _ = _rhs("coupled", axle, P, FrictionParameters())
    rng = np.random.default_rng(9)
    h = 1e-6
    for _ in range(50):
        x = random_state(rng)
        dE = (plant.energy(x + h * f(0, x), P, axle) - plant.energy(x - h * f(0, x), P, axle)) / (2 * h)
        rx, rb, ry, rg = plant.friction_forces(x, pp)
        power = -(rx * x[1] + rb * x[3] + ry * x[5] + rg * x[7])
        assert power <= 0
        assert dE == pytest.approx(power, rel=1e-5, abs=1e-9)
        dE0 = (plant.energy(x + h * f0(0, x), P, axle) - plant.energy(x - h * f0(0, x), P, axle)) / (2 * h)
        assert abs(dE0) < 1e-7


def test_energy_decreases_monotonically_with_friction_and_zero_torque():
    fr = FrictionParameters(viscous=(0.01, 0.01), coulomb=(0.02, 0.02), rolling=0.005)
    f, _ = _rhs("coupled", "beta_outer", P, fr)
    x0 = [0.05, 0.1, 0.01, 0.3, -0.05, -0.05, -0.02, -0.2]
    t = np.linspace(0.0, 1.0, 201)
    sol = solve_ivp(f, (0.0, 1.0), x0, t_eval=t, rtol=1e-11, atol=1e-13)
    E = np.array([plant.energy(sol.y[:, k], P) for k in range(t.size)])
    assert np.all(np.diff(E) < 1e-12)
    assert E[-1] < E[0] - 1e-3


def _same_trajectory(a, b):
    for name in ("t", "state", "integral", "torque", "torque_cmd", "torque_ff", "torque_fb"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.status == b.status


def test_friction_plant_with_zero_friction_runs_the_default_loop_bit_for_bit(monkeypatch):
    kw = dict(kind="feedforward", period=6.0, duration=3.0)
    ref = simulate(make_scenario(**kw))
    scn = make_scenario(**kw, friction=FrictionParameters())
    monkeypatch.setattr(type(scn), "has_friction", property(lambda self: True))
    assert scn.slots().plant == FRICTION_PLANT
    _same_trajectory(simulate(scn), ref)


def test_example_rig_runs_stable_and_off_switches_give_the_thesis_run():
    rig = api.simulate("configs/rig_dc_motor_friction.yaml")
    assert rig.status == "stable"
    assert rig.config["plant"]["friction"]["rolling"] == 0.005
    off = api.simulate("configs/rig_dc_motor_friction.yaml", ["plant.friction=null", "actuator=null"])
    thesis = api.simulate("configs/fig3_28_feedforward_quadrifolium_6s.yaml")
    _same_trajectory(off.trajectory, thesis.trajectory)
    assert off.metrics["lsed_normalized"] == thesis.metrics["lsed_normalized"]
    def same(c):
        return {k: v for k, v in c.items() if k not in ("name", "output")}
    assert same(off.config) == same(thesis.config)
    # zero friction is no friction: the same resolved config (run id) as none
    zero = api.simulate("configs/fig3_28_feedforward_quadrifolium_6s.yaml",
                        ["plant.friction.viscous=0", "plant.friction.rolling=0"])
    assert zero.config == thesis.config
    _same_trajectory(zero.trajectory, thesis.trajectory)
    assert rig.metrics["lsed_normalized"] > thesis.metrics["lsed_normalized"]


@pytest.mark.parametrize("section, match", [
    ({"viscous": -0.1}, "plant.friction.viscous: must be >= 0"),
    ({"coulomb": [0.1, 0.2, 0.3]}, "plant.friction.coulomb: must be a number or a list of two"),
    ({"axle_smoothing": 0}, "plant.friction.axle_smoothing"),
    ({"rolling": -1}, "plant.friction.rolling"),
    ({"rolling_smoothing": -1}, "plant.friction.rolling_smoothing"),
    ({"stiction": 1}, "plant.friction.stiction"),
])
def test_bad_friction_is_a_one_line_error(section, match):
    from ballplate_cli.config import ConfigError

    with pytest.raises(ConfigError) as err:
        api.load({"plant": {"friction": section}})
    assert match in str(err.value) and "\n" not in str(err.value)


def test_friction_parameters_refuse_impossible_values():
    with pytest.raises(ValueError, match="viscous"):
        FrictionParameters(viscous=(-1.0, 0.0))
    with pytest.raises(ValueError, match="axle_smoothing"):
        FrictionParameters(axle_smoothing=0.0)
    assert not FrictionParameters().active and FrictionParameters(rolling=1e-3).active
    assert math.isclose(FrictionParameters(coulomb=(1, 2)).vector()[3], 2.0)


def test_smoothing_without_its_friction_is_reported_as_ineffective():
    from ballplate_cli.config import ineffective_settings

    cfg = api.load({"plant": {"friction": {"viscous": 0.01, "axle_smoothing": 0.1, "rolling_smoothing": 0.01}}})
    assert [f for f, _ in ineffective_settings(cfg)] == ["plant.friction.axle_smoothing",
                                                          "plant.friction.rolling_smoothing"]
    cfg = api.load({"plant": {"friction": {"coulomb": 0.01, "axle_smoothing": 0.1}}})
    assert ineffective_settings(cfg) == []
