"""The hardware components in a closed loop, driven from Python in this test.

This small sampled loop (sensor -> estimator -> control law -> delay -> actuator -> held torque on
the coupled plant, RK4 sub-steps), written independently of the compiled loop, checks that the
components work together, and that the compiled loop with the same components in its slots
(:mod:`ballplate_cli.loop.hardware`) reproduces it: with the ideal defaults and with a noisy
sensor, a Kalman filter, a delay and a poke.
"""

from __future__ import annotations

import numpy as np
from reference_delay import delay_init, delay_step, design_delay

from ballplate_cli.analysis.metrics import lsed_normalized
from ballplate_cli.analysis.recovery import recovery_per_event
from ballplate_cli.hardware.actuators import actuate, design_actuator
from ballplate_cli.hardware.disturbances import apply_event, design_disturbances
from ballplate_cli.hardware.estimators import (
    design_estimator,
    design_estimator_state,
    estimate,
    estimator_init,
)
from ballplate_cli.hardware.mismatch import run_rng
from ballplate_cli.hardware.sensors import (
    design_sensor,
    design_sensor_state,
    measure,
    measurement_std,
    sensor_init,
)
from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.hardware import HardwareSpec
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.model.plant import thesis_plant

FS = 200.0
SUB = 5  # RK4 sub-steps per controller sample


def run_loop(scn, sensor=None, estimator=None, actuator=None, delay=0, events=None, seed=0):
    """Sampled closed loop; returns (t, state at the samples (n, 8), status)."""
    ts = 1.0 / FS
    n = int(round(scn.duration * FS))
    control = assemble(make_scenario(kind=scn.kind).slots()).controller
    pp, cp, ws, aux = scn.plant_vector(), scn.design.cp, np.empty(256), np.empty(6)
    tab = scn.setpoint.table(np.arange(n + 1) * ts)
    sp = design_sensor(sensor, FS, scn.duration, run_rng(seed, "loop", "sensors"))
    ss = design_sensor_state(sp)
    sensor_init(sp, ss)
    cam = (sensor or {}).get("position", {}) or {}
    ep = design_estimator(estimator, scn.A, scn.B, ts, measurement_std(sp), cam.get("rate"))
    xe = design_estimator_state(ep)
    ap = design_actuator(actuator, scn.params)
    dl = design_delay(delay)
    delay_init(dl, np.zeros(2))
    ev_t, ev_d = design_disturbances(events, scn.duration, run_rng(seed, "loop", "disturbances"))
    ev_k = np.round(ev_t * FS).astype(int)  # the test's events lie on samples
    x = scn.x0.astype(float).copy()
    z = np.zeros(10)
    y, xhat, u_cmd, u_del, u, u_prev = (np.zeros(8), np.zeros(8), np.zeros(2), np.zeros(2),
                                        np.zeros(2), np.zeros(2))
    k1, k2, k3, k4 = (np.empty(8) for _ in range(4))
    out = np.empty((n + 1, 8))
    h = ts / SUB
    for k in range(n + 1):
        for i in np.flatnonzero(ev_k == k):
            apply_event(int(i), ev_d, x)
        out[k] = x
        if not (np.all(np.isfinite(x)) and abs(x[0]) < scn.params.half_width
                and abs(x[4]) < scn.params.half_width):
            return np.arange(k + 1) * ts, out[:k + 1], "unstable"
        if k == n:
            break
        measure(k, k * ts, x, sp, ss, y)
        if k == 0:
            estimator_init(ep, y, xe)
        estimate(k, y, u_prev, ep, xe, xhat)
        z[:8] = xhat
        control(k * ts, z, np.ascontiguousarray(tab[k].reshape(12)), cp, u_cmd, aux, ws, np.empty(10))
        z[8] += ts * (tab[k, 0, 0] - xhat[0])
        z[9] += ts * (tab[k, 1, 0] - xhat[4])
        delay_step(k, u_cmd, dl, u_del)
        actuate(u_del, x, ap, u)
        for _ in range(SUB):  # torque held over the sample (actuator evaluated at the sample)
            thesis_plant(x, u, pp, k1)
            thesis_plant(x + h / 2 * k1, u, pp, k2)
            thesis_plant(x + h / 2 * k2, u, pp, k3)
            thesis_plant(x + h * k3, u, pp, k4)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u_prev[:] = u
    return np.arange(n + 1) * ts, out, "stable"


def _scenario(duration=24.0, **kw):
    return make_scenario(kind="feedforward", model="coupled", period=6.0, duration=duration,
                         method="rk4", dt=1.0 / (FS * SUB), sample_rate=FS, **kw)


def test_ideal_components_reproduce_todays_sampled_kernel():
    scn = _scenario(duration=6.0)
    t, xs, status = run_loop(scn)
    ref = simulate(scn)
    assert status == "stable" and ref.status == "stable"
    np.testing.assert_allclose(xs, ref.state[::SUB], rtol=0, atol=1e-10)


def _lsed(scn, t, xs):
    return lsed_normalized(xs[:, [0, 4]], scn.setpoint.desired_xy(t))


def test_kalman_beats_finite_differences_in_the_loop():
    """Both stay stable at 0.1 mm position noise, and the Kalman filter tracks better; at 1 mm
    the Kalman filter stays within 10 % of the ideal sensor's LSED. (The naive
    finite_difference loses the ball from about 0.3 mm on with the thesis's gains at 200 Hz,
    for every cutoff tried: 0.5 - 50 Hz.)"""
    scn = _scenario(duration=12.0)
    t, ideal, _ = run_loop(scn)
    res = {}
    for kind in ("kalman", "finite_difference"):
        t, xs, status = run_loop(scn, {"position": {"noise": 1e-4}}, {"kind": kind})
        assert status == "stable", kind
        res[kind] = _lsed(scn, t, xs)
    assert _lsed(scn, t, ideal) < res["kalman"] < res["finite_difference"], res
    t, xs, status = run_loop(scn, {"position": {"noise": 1e-3}}, {"kind": "kalman"})
    assert status == "stable"
    assert _lsed(scn, t, xs) < 1.1 * _lsed(scn, t, ideal)


def test_delay_latency_encoder_linkage_and_a_poke_together_with_kalman():
    scn = _scenario(duration=12.0)
    sensor = {"position": {"noise": 0.001, "latency": 0.005}, "angle": {"counts_per_rev": 4096}}
    t, xs, status = run_loop(scn, sensor, {"kind": "kalman"}, {"model": "linkage"}, 1,
                             [{"kind": "poke", "time": 7.0, "velocity": [0.05, 0.0]}])
    assert status == "stable"
    rec = recovery_per_event(t, xs[:, [0, 4]], scn.setpoint.desired_xy(t), [7.0])[0]
    assert rec["peak_deviation"] > 0.005  # the poke shows
    assert 0.0 < rec["recovery_time"] < 2.0  # ... and the ball comes back within 5 mm


def test_compiled_loop_with_hardware_reproduces_the_python_loop():
    """Sensor noise + bias + encoder, Kalman filter, one-sample delay and a poke: the compiled
    loop's slots give the same run as the Python loop above (gear-ratio actuator: the linkage
    is evaluated continuously in the compiled loop but held per sample here)."""
    sensor = {"position": {"noise": 0.001, "bias": [0.0005, 0.0]}, "angle": {"counts_per_rev": 4096}}
    events = [{"kind": "poke", "time": 3.0, "velocity": [0.05, -0.02]}]
    hw = HardwareSpec(sensors=sensor, estimator={"kind": "kalman"}, disturbances=tuple(events), seed=3,
                      run_key="loop")
    scn = _scenario(duration=6.0, delay=1, hardware=hw)
    t, xs, status = run_loop(scn, sensor, {"kind": "kalman"}, None, 1, events, seed=3)
    traj = simulate(scn)
    assert status == "stable" and traj.status == "stable"
    # the compiled loop records the post-event state at the poke; compare on the sample grid
    np.testing.assert_allclose(traj.state[::SUB][:len(xs)], xs, rtol=0, atol=1e-9)
