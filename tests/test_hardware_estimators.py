"""Estimators: ZOH model, Riccati gain, zero-noise convergence, Kalman vs differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from ballplate_cli.hardware import estimators as est
from ballplate_cli.hardware.mismatch import run_rng
from ballplate_cli.hardware.sensors import (
    design_sensor,
    design_sensor_state,
    measure,
    measurement_std,
    sensor_init,
)
from ballplate_cli.model.plant import linear_matrices

FS = 200.0
TS = 1.0 / FS
A, B = linear_matrices()


def _block(ep, slot, shape):
    o = int(ep[slot])
    return ep[o:o + int(np.prod(shape))].reshape(shape)


def test_zoh_discretization_matches_integrating_the_continuous_model():
    Ad, Bd = est.discretize_zoh(A, B, TS)
    n = 2000
    h = TS / n

    def flow(x, u):
        for _ in range(n):  # RK4 of dx/dt = A x + B u
            k1 = A @ x + B @ u
            k2 = A @ (x + h / 2 * k1) + B @ u
            k3 = A @ (x + h / 2 * k2) + B @ u
            k4 = A @ (x + h * k3) + B @ u
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    for j in range(8):
        np.testing.assert_allclose(flow(np.eye(8)[j], np.zeros(2)), Ad[:, j], atol=1e-12)
    for j in range(2):
        np.testing.assert_allclose(flow(np.zeros(8), np.eye(2)[j]), Bd[:, j], atol=1e-12)


def _kalman_ep(gain="steady_state", pos_std=0.001, ang_std=1e-4, camera_rate=None):
    std = np.array([pos_std, np.inf, ang_std, np.inf] * 2)
    return est.design_estimator({"kind": "kalman", "gain": gain}, A, B, TS, std, camera_rate)


def test_steady_state_gain_is_the_discrete_riccati_solution():
    ep = _kalman_ep()
    Ad, Q = _block(ep, est.EP_OFF_AD, (8, 8)), _block(ep, est.EP_OFF_Q, (8, 8))
    idx = [0, 2, 4, 6]
    C = np.eye(8)[idx]
    R = np.diag(_block(ep, est.EP_OFF_R, (8,))[idx])
    np.testing.assert_allclose(R, np.diag([1e-6, 1e-8] * 2))
    P = scipy.linalg.solve_discrete_are(Ad.T, C.T, Q, R)
    K_formula = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    K = _block(ep, est.EP_OFF_K, (8, 8))
    np.testing.assert_allclose(K[:, idx], K_formula, rtol=1e-9, atol=1e-12)
    assert not K[:, [1, 3, 5, 7]].any()
    # Independent: iterate the Riccati difference equation (no scipy) to its fixed point.
    Pi = Q.copy()
    for _ in range(20000):
        S = C @ Pi @ C.T + R
        Pn = Ad @ Pi @ Ad.T - Ad @ Pi @ C.T @ np.linalg.solve(S, C @ Pi @ Ad.T) + Q
        if np.abs(Pn - Pi).max() < 1e-16:
            break
        Pi = Pn
    K_iter = Pi @ C.T @ np.linalg.inv(C @ Pi @ C.T + R)
    # (the axes are decoupled: the solver leaves cross terms of ~1e-8 of the largest gain)
    np.testing.assert_allclose(K[:, idx], K_iter, rtol=1e-6, atol=1e-8 * np.abs(K).max())


def _dlqr(Ad, Bd):
    P = scipy.linalg.solve_discrete_are(Ad, Bd, np.diag([100, 1, 10, 1] * 2), np.eye(2))
    return np.linalg.solve(np.eye(2) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def _simulate(ep, cfg_sensor, n, x0, seed=0, accel_std=0.0):
    """Linear discrete closed loop (LQR on the true state plus a known excitation), measured by
    the sensor model and estimated by ``ep``; returns true states and estimates (n, 8)."""
    Ad, Bd = est.discretize_zoh(A, B, TS)
    K = _dlqr(Ad, Bd)
    rng = np.random.default_rng(seed)
    sp = design_sensor(cfg_sensor, FS, n * TS, run_rng(seed, "est", "sensors"))
    ss = design_sensor_state(sp)
    sensor_init(sp, ss)
    xe = est.design_estimator_state(ep)
    xs, xh = np.empty((n, 8)), np.empty((n, 8))
    x, u_prev, y, xhat = np.array(x0, float), np.zeros(2), np.empty(8), np.empty(8)
    for k in range(n):
        measure(k, k * TS, x, sp, ss, y)
        if k == 0:
            est.estimator_init(ep, y, xe)
        est.estimate(k, y, u_prev, ep, xe, xhat)
        xs[k], xh[k] = x, xhat
        t = k * TS
        u = -K @ x + 0.3 * np.array([math.sin(2.1 * t), math.cos(3.3 * t)])
        w = np.zeros(8)
        w[[1, 5]] = accel_std * TS * rng.standard_normal(2)
        x = Ad @ x + Bd @ u + w
        u_prev = u
    return xs, xh


@pytest.mark.parametrize("gain", ["steady_state", "time_varying"])
def test_zero_noise_kalman_estimate_converges_to_the_true_state(gain):
    ep = _kalman_ep(gain)
    x0 = [0.1, 0.3, 0.02, -0.4, -0.05, -0.2, 0.01, 0.5]  # velocities unknown to the filter
    xs, xh = _simulate(ep, {"position": {"noise": 0.0}}, 1000, x0)
    assert np.abs(xh[0, [1, 3, 5, 7]]).max() == 0.0  # starts at rest
    err = np.abs(xh - xs)
    assert err[:20, [1, 5]].max() > 0.05
    assert err[-100:].max() < 1e-9


def test_time_varying_covariance_converges_to_the_riccati_solution():
    ep = _kalman_ep("time_varying")
    xs, xh = _simulate(ep, {"position": {"noise": 0.001}}, 3000, np.zeros(8))
    xe = est.design_estimator_state(ep)
    y = np.zeros(8)
    est.estimator_init(ep, y, xe)
    xhat = np.empty(8)
    for k in range(3000):
        est.estimate(k, y, np.zeros(2), ep, xe, xhat)
    Ad, Q = _block(ep, est.EP_OFF_AD, (8, 8)), _block(ep, est.EP_OFF_Q, (8, 8))
    P_post = xe[est.XE_P:est.XE_P + 64].reshape(8, 8)
    idx = [0, 2, 4, 6]
    C = np.eye(8)[idx]
    R = np.diag(_block(ep, est.EP_OFF_R, (8,))[idx])
    P_dare = scipy.linalg.solve_discrete_are(Ad.T, C.T, Q, R)
    np.testing.assert_allclose(Ad @ P_post @ Ad.T + Q, P_dare, rtol=1e-6, atol=1e-9 * np.abs(P_dare).max())


def _rms_velocity_error(ep, sensor, seed):
    xs, xh = _simulate(ep, sensor, 4000, np.zeros(8), seed=seed, accel_std=0.5)
    e = (xh - xs)[1000:, [1, 5]]
    return float(np.sqrt((e ** 2).mean()))


@pytest.mark.parametrize("seed", [0, 1])
def test_kalman_beats_finite_differences_on_noisy_measurements(seed):
    sensor = {"position": {"noise": 0.001}, "angle": {"counts_per_rev": 4096}}
    sp = design_sensor(sensor, FS, 1.0, np.random.default_rng(0))
    std = measurement_std(sp)
    kf = est.design_estimator({"kind": "kalman"}, A, B, TS, std)
    fd = est.design_estimator({"kind": "finite_difference"}, A, B, TS, std)
    e_kf, e_fd = _rms_velocity_error(kf, sensor, seed), _rms_velocity_error(fd, sensor, seed)
    assert e_kf < 0.5 * e_fd, (e_kf, e_fd)


def test_finite_difference_low_pass_and_slow_camera():
    ep = est.design_estimator({"kind": "finite_difference", "cutoff": 5.0}, A, B, TS,
                              np.array([0.0, np.inf, 0.0, np.inf] * 2), camera_rate=50.0)
    alpha = 1 - math.exp(-2 * math.pi * 5.0 * TS)
    assert ep[est.EP_ALPHA] == pytest.approx(alpha)
    xe = est.design_estimator_state(ep)
    slope = np.array([0.2, 0, 0.1, 0, -0.3, 0, 0.05, 0])
    y, xhat = np.zeros(8), np.empty(8)
    est.estimator_init(ep, y, xe)
    vb = []
    for k in range(400):
        t = k * TS
        frame_t = math.floor(k / 4) * 4 * TS  # 50 Hz camera, held frames
        y = np.array([slope[0] * frame_t, 0, slope[2] * t, 0, slope[4] * frame_t, 0, slope[6] * t, 0])
        est.estimate(k, y, np.zeros(2), ep, xe, xhat)
        vb.append(xhat[3])
    np.testing.assert_allclose(xhat[[1, 3, 5, 7]], slope[[0, 2, 4, 6]], rtol=1e-6)
    # beta's rate (every sample) follows the first-order step response
    expected = 0.1 * (1 - (1 - alpha) ** np.arange(1, 11))
    np.testing.assert_allclose(vb[1:11], expected, rtol=1e-9)


def test_none_passes_the_measurement_and_refuses_missing_velocities():
    ep = est.design_estimator(None, A, B, None, np.zeros(8))
    xe, xhat = est.design_estimator_state(ep), np.empty(8)
    y = np.arange(8.0)
    est.estimator_init(ep, y, xe)
    est.estimate(5, y, np.zeros(2), ep, xe, xhat)
    np.testing.assert_array_equal(xhat, y)
    with pytest.raises(ValueError, match="velocit"):
        est.design_estimator({"kind": "none"}, A, B, TS, np.array([0.001, np.inf] * 4))


@pytest.mark.parametrize("cfg, match", [
    ({"kind": "ekf"}, "kind"),
    ({"kind": "kalman", "gain": "fast"}, "gain"),
    ({"kind": "finite_difference", "cutoff": -1}, "cutoff"),
    ({"kind": "kalman", "process_noise": {"ball": -1}}, "ball"),
    ({"kind": "kalman", "tuning": 1}, "unknown"),
])
def test_bad_estimator_config_is_refused(cfg, match):
    with pytest.raises(ValueError, match=match):
        est.design_estimator(cfg, A, B, TS, np.array([0.001, np.inf] * 4))


def test_slow_camera_forces_the_time_varying_filter_and_still_converges():
    ep = _kalman_ep("steady_state", camera_rate=None)
    assert ep[est.EP_TV] == 0.0
    std = np.array([0.0, np.inf, 0.0, np.inf] * 2)
    ep = est.design_estimator({"kind": "kalman"}, A, B, TS, std, camera_rate=30.0)
    assert ep[est.EP_TV] == 1.0
    x0 = [0.1, 0.3, 0.02, -0.4, -0.05, -0.2, 0.01, 0.5]
    xs, xh = _simulate(ep, {"position": {"rate": 30.0}}, 1500, x0)
    assert np.abs(xh - xs)[-100:].max() < 1e-8


def test_finite_difference_position_low_pass_is_a_first_order_step_response():
    ep = est.design_estimator({"kind": "finite_difference", "cutoff": None, "position_cutoff": 3.0},
                              A, B, TS, np.array([0.0, np.inf] * 4))
    beta = 1 - math.exp(-2 * math.pi * 3.0 * TS)
    xe, xhat = est.design_estimator_state(ep), np.empty(8)
    est.estimator_init(ep, np.zeros(8), xe)
    step = np.array([0.01, 0, 0.02, 0, -0.01, 0, 0.0, 0])
    pos, vel = [], []
    for k in range(1, 30):
        est.estimate(k, step, np.zeros(2), ep, xe, xhat)
        pos.append(xhat[0])
        vel.append(xhat[1])
    expected = 0.01 * (1 - (1 - beta) ** np.arange(1, 30))
    np.testing.assert_allclose(pos, expected, rtol=1e-12)
    np.testing.assert_allclose(vel, np.diff(np.concatenate([[0.0], expected])) / TS, rtol=1e-9)


def _filter_problem(ts, std):
    Ad, _ = est.discretize_zoh(A, B, ts)
    Q = est.process_noise(ts, 0.1, 1.0)
    C = np.eye(8)[[0, 2, 4, 6]]
    return Ad, C, Q, np.diag(np.square(std))


def test_riccati_doubling_agrees_with_scipy_where_scipy_solves_it():
    Ad, C, Q, R = _filter_problem(TS, [1e-3, 1e-4, 1e-3, 1e-4])
    P_scipy = scipy.linalg.solve_discrete_are(Ad.T, C.T, Q, R)
    P = est.riccati_doubling(Ad.T, C.T, Q, R)
    np.testing.assert_allclose(P, P_scipy, rtol=1e-8, atol=1e-10 * np.abs(P_scipy).max())


def test_badly_scaled_filter_falls_back_to_doubling_and_solves_the_riccati_equation():
    """Exact encoders (the 1e-6 rad floor) beside a 1 mm camera at 500 Hz: SciPy's QZ solver
    gives up on some machines ("too far from generalized Schur form") and returns a P with a
    Riccati residual of ~1e-8 on others; either way the design must succeed, and its P must
    satisfy the Riccati equation and be the fixed point of the filter recursion."""
    ts = 1.0 / 500.0
    Ad, C, Q, R = _filter_problem(ts, [1e-3, 1e-6, 1e-3, 1e-6])
    P, K = est.steady_state_gain(Ad, C, Q, R)
    S = C @ P @ C.T + R
    residual = Ad @ P @ Ad.T - P - Ad @ P @ C.T @ np.linalg.solve(S, C @ P @ Ad.T) + Q
    assert np.abs(residual).max() <= 1e-12 * np.abs(P).max()
    Pi = np.eye(8) * 1e-2  # iterate the filter's covariance recursion (no solver at all)
    for _ in range(20000):
        Pm = Ad @ Pi @ Ad.T + Q
        Kk = Pm @ C.T @ np.linalg.inv(C @ Pm @ C.T + R)
        Pi = (np.eye(8) - Kk @ C) @ Pm
    np.testing.assert_allclose(Ad @ Pi @ Ad.T + Q, P, rtol=1e-6, atol=1e-9 * np.abs(P).max())
    np.testing.assert_allclose(K, P @ C.T @ np.linalg.inv(S), rtol=1e-12)
    std = np.array([1e-3, np.inf, 0.0, np.inf] * 2)  # and through the designer, as a config does
    ep = est.design_estimator({"kind": "kalman"}, A, B, ts, std)
    assert np.isfinite(ep).all()


def _poor_scipy(factor):
    """SciPy's solver with its answer spoiled by ``factor`` (what it returns on some machines
    for badly scaled filters), or raising (what it does on others) when ``factor`` is None."""
    real = scipy.linalg.solve_discrete_are

    def solve(a, b, q, r):
        if factor is None:
            raise ValueError("too far from generalized Schur form")
        return real(a, b, q, r) * factor
    return solve


@pytest.mark.parametrize("factor", [None, 1.0 + 1e-6])
def test_the_fallback_is_chosen_by_the_residual_not_by_an_exception(monkeypatch, factor):
    Ad, C, Q, R = _filter_problem(TS, [1e-3, 1e-4, 1e-3, 1e-4])
    exact = est.riccati_doubling(Ad.T, C.T, Q, R)
    monkeypatch.setattr(est.scipy.linalg, "solve_discrete_are", _poor_scipy(factor))
    monkeypatch.setattr(est, "_GAIN_CACHE", {})  # solve it here, with the spoiled solver
    P, _ = est.steady_state_gain(Ad, C, Q, R)
    assert est.riccati_residual(Ad.T, C.T, Q, R, P) <= est.RICCATI_RTOL
    np.testing.assert_array_equal(P, exact)


def test_a_repeated_design_is_solved_once_and_handed_out_as_copies(monkeypatch):
    Ad, C, Q, R = _filter_problem(TS, [1e-3, 1e-4, 1e-3, 1e-4])
    monkeypatch.setattr(est, "_GAIN_CACHE", {})
    calls = []
    real = est._solve_steady_state_gain
    monkeypatch.setattr(est, "_solve_steady_state_gain", lambda *a: calls.append(1) or real(*a))
    P1, K1 = est.steady_state_gain(Ad, C, Q, R)
    P1[0, 0] = K1[0, 0] = np.nan  # a caller's change does not reach the next caller
    P2, K2 = est.steady_state_gain(Ad.copy(), C, Q, R)
    assert len(calls) == 1 and np.isfinite(P2[0, 0]) and np.isfinite(K2[0, 0])
    np.testing.assert_array_equal(P2, real(Ad, C, Q, R)[0])
    est.steady_state_gain(Ad, C, Q, 2 * R)  # another design is solved
    assert len(calls) == 2


def test_an_accurate_scipy_solution_is_kept():
    Ad, C, Q, R = _filter_problem(TS, [1e-3, 1e-4, 1e-3, 1e-4])
    P_scipy = scipy.linalg.solve_discrete_are(Ad.T, C.T, Q, R)
    if est.riccati_residual(Ad.T, C.T, Q, R, P_scipy) > est.RICCATI_RTOL:
        pytest.skip("SciPy's solver is not accurate on this problem on this machine")
    P, _ = est.steady_state_gain(Ad, C, Q, R)
    np.testing.assert_array_equal(P, P_scipy)
