"""The ``dc_motor`` actuator: the firmware's static inverse, the voltage and current limits, and the
quasi-static current against an independent motor model with inductance (scipy)."""

from __future__ import annotations

import typing

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ballplate_cli import api
from ballplate_cli.config.hardware import DCMotorConfig
from ballplate_cli.hardware.actuators import (
    AP_N,
    DC_MOTOR_DRIVES,
    DC_MOTOR_FIELDS,
    actuate,
    dc_motor_envelope,
    dc_motor_time_constants,
    dc_motor_torque,
    dc_motor_voltage,
    design_actuator,
)
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import mass_matrix

P = PlantParameters()
R, L, KT, KE, N, VMAX, ETA = 2.0, 1e-3, 0.025, 0.027, 17.68, 12.0, 0.85
MOTOR = {"resistance": R, "inductance": L, "torque_constant": KT, "back_emf_constant": KE,
         "gear_ratio": N, "voltage_max": VMAX, "efficiency": ETA}


def _ap(**changes):
    return design_actuator({"model": "dc_motor", "dc_motor": {**MOTOR, **changes}}, P)


def _apply(ap, cmd, rates):
    u = np.empty(2)
    actuate(np.asarray(cmd, float), np.array([0, 0, 0, rates[0], 0, 0, 0, rates[1]], float), ap, u)
    return u


def test_static_inverse_round_trip_gives_the_command_below_the_limits():
    ap = _ap()
    rng = np.random.default_rng(1)
    stall, w0 = dc_motor_envelope(ap)
    for _ in range(500):
        rates = rng.uniform(-0.5, 0.5, 2) * w0
        cmd = rng.uniform(-0.4, 0.4, 2) * stall  # |V| < 0.9 V_max
        np.testing.assert_allclose(_apply(ap, cmd, rates), cmd, rtol=1e-12, atol=1e-14)
    # the inverse is the motor's steady state: i = T / (eta N K_t), V = R i + K_e N w
    assert dc_motor_voltage(0.5, 2.0, ap) == pytest.approx(R * 0.5 / (ETA * N * KT) + KE * N * 2.0, rel=1e-14)


def test_voltage_limit_gives_the_stall_torque_and_the_no_load_speed():
    ap = _ap()
    stall, w0 = dc_motor_envelope(ap)
    assert stall == pytest.approx(ETA * N * KT * VMAX / R, rel=1e-14)
    assert w0 == pytest.approx(VMAX / (KE * N), rel=1e-14)
    np.testing.assert_allclose(_apply(ap, [100.0, -100.0], [0.0, 0.0]), [stall, -stall], rtol=1e-14)
    # at the no-load speed full voltage gives no torque; beyond it the motor can only brake
    assert abs(dc_motor_torque(100.0, w0, w0, ap)) < 1e-12 * stall
    assert dc_motor_torque(100.0, 1.5 * w0, 1.5 * w0, ap) == pytest.approx(-0.5 * stall, rel=1e-12)
    assert dc_motor_torque(-100.0, 0.5 * w0, 0.5 * w0, ap) == pytest.approx(-1.5 * stall, rel=1e-12)


def test_voltage_limit_is_the_torque_speed_line_of_the_same_motor():
    """One concept, two parameterisations: dc_motor's voltage limit equals ``torque_speed`` with
    its stall torque and no-load speed (gear_ratio model, torque limit out of the way)."""
    ap = _ap()
    stall, w0 = dc_motor_envelope(ap)
    big = P.replace(torque_max=1e3)
    G = big.gear_ratio
    ts = design_actuator({"torque_speed": {"stall_torque": stall / G, "no_load_speed": w0 * G}}, big)
    rng = np.random.default_rng(2)
    for _ in range(500):
        rates = rng.uniform(-2, 2, 2) * w0
        cmd = rng.uniform(-3, 3, 2) * stall
        np.testing.assert_allclose(_apply(ap, cmd, rates), _apply(ts, cmd, rates), rtol=1e-12,
                                   atol=1e-12 * stall)


def test_current_limit_clips_the_torque():
    ap = _ap(current_max=3.5)
    t_lim = ETA * N * KT * 3.5
    np.testing.assert_allclose(_apply(ap, [5.0, -5.0], [0.0, 0.0]), [t_lim, -t_lim], rtol=1e-14)
    np.testing.assert_allclose(_apply(ap, [0.5 * t_lim, 0.0], [1.0, 0.0]), [0.5 * t_lim, 0.0], rtol=1e-12)


def _motor_with_inductance(L_, torque_cmd, J, b_load, t_end):
    """Independent model: the motor's current i as a state, L di/dt = V - R i - K_e N w, driving a
    rigid load J dw/dt = eta N K_t i - b_load w, with the firmware's voltage of the command."""
    def f(t, s):
        i, w = s
        v = np.clip(R * torque_cmd(t) / (ETA * N * KT) + KE * N * w, -VMAX, VMAX)
        return [(v - R * i - KE * N * w) / L_, (ETA * N * KT * i - b_load * w) / J]
    t = np.linspace(0.0, t_end, 2001)
    sol = solve_ivp(f, (0.0, t_end), [0.0, 0.0], t_eval=t, method="Radau", rtol=1e-10, atol=1e-12)
    assert sol.success
    return t, sol.y[0], sol.y[1]


@pytest.mark.parametrize("amplitude", [0.4, 4.0])  # within the limits, and far beyond them
def test_quasi_static_torque_matches_a_motor_with_inductance(amplitude):
    """With L/R = 0.5 ms the slot's torque at the simulated axle rate equals the torque of the
    motor whose current is a state, to the lag L/R times the command's rate of change; the error
    falls with L (so what is neglected is the inductance, nothing else)."""
    J = mass_matrix(P)[1, 1]
    ap = _ap()

    def cmd(t):
        return amplitude * np.sin(2 * np.pi * t)

    errors = []
    for L_ in (L, L / 10):
        t, i, w = _motor_with_inductance(L_, cmd, J, 0.01, 2.0)
        axle = ETA * N * KT * i
        slot = np.array([dc_motor_torque(cmd(tk), wk, wk, ap) for tk, wk in zip(t, w)])
        late = t > 20 * L_ / R  # after the switch-on transient
        err = np.abs(axle - slot)[late].max()
        assert err < 2.0 * (L_ / R) * 2 * np.pi * amplitude + 1e-9
        errors.append(err)
    assert errors[1] < 0.2 * errors[0]
    if amplitude > 1:
        assert np.abs(slot).max() > 0.5 * dc_motor_envelope(ap)[0]  # the voltage limit was hit


def test_time_constants_and_the_quasi_static_check():
    ap = _ap()
    J = mass_matrix(P)[1, 1]
    tau_e, tau_m = dc_motor_time_constants(ap, J)
    assert tau_e == pytest.approx(L / R) and tau_m == pytest.approx(J * R / (ETA * KT * KE * N ** 2))
    assert tau_e < 1e-3 * tau_m
    with pytest.raises(ValueError, match="inductance"):
        _ap(inductance=0.5 * tau_m * R)
    assert _ap(back_emf_constant=None)[AP_N] == N  # K_e defaults to K_t


@pytest.mark.parametrize("cfg, match", [
    ({"model": "dc_motor"}, "resistance"),
    ({"model": "dc_motor", "dc_motor": {**MOTOR, "resistance": -1.0}}, "resistance"),
    ({"model": "dc_motor", "dc_motor": {**MOTOR, "efficiency": 1.2}}, "efficiency"),
    ({"model": "dc_motor", "dc_motor": {**MOTOR, "volts": 1.0}}, "unknown"),
    ({"model": "dc_motor", "dc_motor": MOTOR, "torque_speed": {"stall_torque": 1, "no_load_speed": 1}},
     "torque_speed"),
    ({"model": "linkage", "dc_motor": MOTOR}, "only to model dc_motor"),
])
def test_bad_dc_motor_is_refused(cfg, match):
    with pytest.raises(ValueError, match=match):
        design_actuator(cfg, P)


@pytest.mark.parametrize("motor, field, text", [
    ({**MOTOR, "resistance": -1.0}, "actuator.dc_motor.resistance", "greater than 0"),
    ({k: v for k, v in MOTOR.items() if k != "voltage_max"}, "actuator.dc_motor.voltage_max", "required"),
    ({**MOTOR, "inductance": -1e-3}, "actuator.dc_motor.inductance", "greater than or equal to 0"),
    ({**MOTOR, "efficiency": 0}, "actuator.dc_motor.efficiency", "greater than 0"),
    ({**MOTOR, "current_max": "lots"}, "actuator.dc_motor.current_max", "number"),
])
def test_bad_dc_motor_config_is_a_one_line_error(motor, field, text):
    from ballplate_cli.config import ConfigError

    with pytest.raises(ConfigError) as err:
        api.load({"actuator": {"model": "dc_motor", "dc_motor": motor}})
    msg = str(err.value)
    assert f"{field}:" in msg and text in msg and "\n" not in msg


def test_config_schema_and_component_know_the_same_fields():
    assert list(DCMotorConfig.model_fields) == [*DC_MOTOR_FIELDS, "drive"]
    assert DCMotorConfig.model_fields["drive"].default == DC_MOTOR_DRIVES[0]
    assert set(typing.get_args(DCMotorConfig.model_fields["drive"].annotation)) == set(DC_MOTOR_DRIVES)
    for name, (_, _, _, default) in DC_MOTOR_FIELDS.items():
        field = DCMotorConfig.model_fields[name]
        assert (None if field.is_required() else field.default) == default, name


# --- the sampled drive: voltages set at each sample and held -------------------------------------

def _sampled_run(drive: str, **extra):
    cfg = api.load({"plant": {"model": "coupled"}, "controller": {"kind": "feedforward", "sample_rate": 100},
                    "duration": 2.0, "metrics": {"discard_periods": 0}, "setpoint": {"kind": "rose", "n": 2, "d": 1, "r": 0.15, "period": 6.0},
                    "initial_state": {"x": 0.075, "y": 0.075},
                    "actuator": {"model": "dc_motor", "dc_motor": {**MOTOR, "drive": drive, **extra}}})
    return api.simulate(cfg)


def test_a_sampled_drive_holds_the_voltage_set_at_each_sample():
    """With ideal sensors the controller's estimate is the true state, so the voltage of sample k
    is V_k = R T_k / (eta N K_t) + K_e N w(t_k) (within +-V_max), held; in between the axle gets
    eta N K_t (V_k - K_e N w(t)) / R: written out here from the motor's equations, not the slot."""
    traj = _sampled_run("sampled").trajectory
    ts = 0.01
    t, w, cmd, u = traj.t, traj.state[:, 3], traj.torque_cmd[:, 0], traj.torque[:, 0]
    k = np.floor(t / ts + 1e-9).astype(int)
    at_sample = np.abs(t - k * ts) < 1e-9
    # the rate at each sample instant (the last record there: the state the controller saw)
    w_k = np.full(k.max() + 1, np.nan)
    w_k[k[at_sample]] = w[at_sample]
    ok = np.isfinite(w_k[k])
    v = np.clip(R * cmd / (ETA * N * KT) + KE * N * w_k[k], -VMAX, VMAX)
    expected = ETA * N * KT * (v - KE * N * w) / R
    np.testing.assert_allclose(u[ok], expected[ok], rtol=1e-9, atol=1e-12)
    assert ok.mean() > 0.99
    # the back-EMF changes within the sample, so the axle does not get exactly the command
    assert np.max(np.abs(u - cmd)[~at_sample]) > 1e-4


def test_a_continuous_drive_gives_the_command_and_the_sampled_one_differs_from_it():
    cont = _sampled_run("continuous").trajectory
    np.testing.assert_allclose(cont.torque, cont.torque_cmd, rtol=1e-12, atol=1e-12)
    samp = _sampled_run("sampled").trajectory
    assert not np.array_equal(samp.torque, cont.torque)


def test_a_sampled_drive_needs_a_sampled_controller():
    from ballplate_cli.config import ConfigError

    with pytest.raises(ConfigError) as err:
        api.load({"actuator": {"model": "dc_motor", "dc_motor": {**MOTOR, "drive": "sampled"}}})
    assert "actuator.dc_motor.drive" in str(err.value) and "sample_rate" in str(err.value)
    with pytest.raises(ConfigError) as err:
        api.load({"controller": {"sample_rate": 100},
                  "actuator": {"model": "dc_motor", "dc_motor": {**MOTOR, "drive": "pwm"}}})
    assert "actuator.dc_motor.drive" in str(err.value) and "sampled" in str(err.value)
