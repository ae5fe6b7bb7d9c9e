"""The offline periodic optimal reference (CasADi/IPOPT) and its compiled lookup."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ballplate_cli.control import limits as L
from ballplate_cli.control.optimal_tracking import (
    TrackingDesign,
    reference_at,
    reference_table,
    solve_reference,
)
from ballplate_cli.control.optimal_tracking import solver as S
from ballplate_cli.model.plant import axis_matrices, rhs
from ballplate_cli.paths import CACHE_ENV
from ballplate_cli.setpoints.setpoint import AxisFilters, build_setpoint, rose_curve

N = 60


@pytest.fixture(scope="module")
def saturated():
    """Quadrifolium at T_r = 3 s: exact tracking needs about 2 N m, more than allowed."""
    return S.solve_uncached(TrackingDesign(period=3.0, n_intervals=N, margin=0.1))


def test_linear_unsaturated_equals_consistent_feedforward():
    T = 6.0
    ref = S.solve_uncached(TrackingDesign(period=T, model="linear", saturate=False, n_intervals=N))
    assert ref.ok, ref.message
    A1, B1, A2, B2 = axis_matrices()
    sp = build_setpoint(rose_curve(2, 1, 0.15, T),
                        (AxisFilters.from_axis(A1, B1), AxisFilters.from_axis(A2, B2)),
                        "none", 1.0, np.zeros(8))
    tab = sp.table(ref.t)  # pos, vel, acc, ang, ang_rate, torque_ff per axis
    for i in range(2):
        s = ref.state[:, 4 * i:4 * i + 4]
        np.testing.assert_allclose(s[:, 0], tab[:, i, 0], atol=1e-9)
        np.testing.assert_allclose(s[:, 1], tab[:, i, 1], atol=1e-5)
        np.testing.assert_allclose(s[:, 2], tab[:, i, 3], atol=1e-5)
        np.testing.assert_allclose(s[:, 3], tab[:, i, 4], atol=1e-4)
        # torques are piecewise linear in the NLP (midpoint = mean of the ends), so the node
        # values differ from the smooth feed-forward by O(h^2): about 1.5 % at N = 60
        np.testing.assert_allclose(ref.torque[:, i], tab[:, i, 5], atol=0.03 * np.abs(tab[:, i, 5]).max())


def test_coupled_feasible_equals_exact_nonlinear_feedforward():
    T = 6.0
    ref = S.solve_uncached(TrackingDesign(period=T, n_intervals=N))
    assert ref.ok and ref.max_error < 1e-9
    ex = L.coupled_exact(2, 1, 0.15, T, n_points=N)
    np.testing.assert_allclose(ref.state[:, [2, 6]], ex.state[:, [2, 6]], atol=1e-5)
    np.testing.assert_allclose(ref.torque, ex.torque, atol=0.03 * ex.peak_torque)  # O(h^2), above


def _segment_errors(ref):
    h = ref.period / ref.t.size
    errs = []
    for k in range(ref.t.size):
        k1 = (k + 1) % ref.t.size
        u0, u1 = ref.torque[k], ref.torque[k1]
        sol = solve_ivp(lambda t, s: rhs("coupled", s, u0 + (u1 - u0) * t / h), (0, h),
                        ref.state[k], method="DOP853", rtol=1e-11, atol=1e-13)
        errs.append(np.abs(sol.y[:, -1] - ref.state[k1]))
    return np.max(errs, axis=0)


def test_saturated_reference_respects_limit_and_obeys_coupled_dynamics(saturated):
    ref = saturated
    assert ref.ok, ref.message
    bound = 1.33 * 0.9
    assert np.abs(ref.torque).max() <= bound + 1e-8
    assert np.abs(ref.torque).max() > bound - 1e-6  # the bound is active (exact tracking infeasible)
    assert 1e-3 < ref.max_error < 0.05  # the curve is followed, not exactly
    err = _segment_errors(ref)
    assert err[[0, 4]].max() < 2e-6 and err[[2, 6]].max() < 1e-5  # [m], [rad]
    assert err[[1, 5]].max() < 1e-5 and err[[3, 7]].max() < 2e-5  # [m/s], [rad/s]


def test_reference_table_and_lookup(saturated):
    ref = saturated
    cp = reference_table(ref)
    assert cp.dtype == np.float64 and cp.size == 2 + 11 * N
    assert cp[0] == N and cp[1] == ref.period
    x, u = np.empty(8), np.empty(2)
    for k in (0, 17, N - 1):
        for t in (ref.t[k], ref.t[k] + 2 * ref.period, ref.t[k] - ref.period):
            reference_at(t, cp, x, u)
            np.testing.assert_allclose(x, ref.state[k], atol=1e-12)
            np.testing.assert_allclose(u, ref.torque[k], atol=1e-12)
    h = ref.period / N
    reference_at(ref.t[-1] + h / 2, cp, x, u)  # wraps onto the first point
    np.testing.assert_allclose(u, (ref.torque[-1] + ref.torque[0]) / 2, atol=1e-12)
    # between grid points: the Hermite interpolant of an exact trajectory is 4th-order accurate
    ex = L.coupled_exact(2, 1, 0.15, 6.0, n_points=2 * N)
    fake = S.OptimalReference(t=ex.t[::2], state=ex.state[::2], torque=ex.torque[::2], period=6.0,
                              status="solved", message="", objective=0.0, rms_error=0.0,
                              max_error=0.0)
    cpe = reference_table(fake)
    for k in range(1, 2 * N, 2):
        reference_at(ex.t[k], cpe, x, u)
        np.testing.assert_allclose(x[[0, 2, 4, 6]], ex.state[k, [0, 2, 4, 6]], atol=1e-5)
        np.testing.assert_allclose(x[[1, 3, 5, 7]], ex.state[k, [1, 3, 5, 7]], atol=5e-4)


def test_cache_hit_does_not_resolve(tmp_path, monkeypatch):
    d = TrackingDesign(period=6.0, model="linear", n_intervals=16)
    folder = tmp_path / "optimal"
    first = solve_reference(d, directory=folder)
    assert first.ok and not first.from_cache
    assert (folder / f"{d.key()}.npz").exists()

    def boom(*a, **k):
        raise AssertionError("the cache hit solved again")

    monkeypatch.setattr(S, "solve_uncached", boom)
    second = solve_reference(d, directory=folder)
    assert second.from_cache and second.message == first.message
    np.testing.assert_array_equal(second.state, first.state)
    np.testing.assert_array_equal(second.torque, first.torque)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))  # the root of the caches; solutions in optimal/
    assert solve_reference(d).from_cache
    with pytest.raises(AssertionError):  # any change of an input is a different key
        solve_reference(d.replace(margin=0.2), directory=folder)


def test_solver_failure_is_a_status_not_an_exception():
    ref = S.solve_uncached(TrackingDesign(period=3.0, model="linear", n_intervals=16, max_iter=1))
    assert ref.status == "failed" and ref.message == "Maximum_Iterations_Exceeded"
    with pytest.raises(ValueError, match="failed"):
        reference_table(ref)


def test_warm_start_across_periods(tmp_path):
    d = TrackingDesign(model="linear", n_intervals=24)
    out = S.solve_periods(d, [3.0, 3.25], directory=tmp_path)
    cold = S.solve_uncached(d.replace(period=3.0))
    assert out[3.0].ok and out[3.25].ok
    np.testing.assert_allclose(out[3.0].state, cold.state, atol=1e-6)


def test_failed_warm_start_falls_back_to_cold(tmp_path):
    d = TrackingDesign(period=3.0, model="linear", n_intervals=16)
    bad = S.OptimalReference(t=np.zeros(16), state=np.full((16, 8), 1e3), torque=np.full((16, 2), 1e3),
                             period=3.0, status="solved", message="", objective=0.0, rms_error=0.0,
                             max_error=0.0)
    # from the default guess IPOPT needs 6 iterations here, from this guess 11: limit 8
    assert not S.solve_uncached(d.replace(max_iter=8), bad).ok
    ref = solve_reference(d.replace(max_iter=8), bad, directory=tmp_path)
    assert ref.ok


def test_transition_cache_is_keyed_by_the_orbit_it_ends_on(tmp_path):
    """A transition planned with one design onto two different orbits (the orbit's margin
    differs from the transition's) is two cache entries: the second solve must not load the
    first one, and each ends on its own orbit's first point."""
    from ballplate_cli.control.optimal_tracking.transition import solve_transition, transition_key

    tr_design = TrackingDesign(period=3.0, n_intervals=N, margin=0.1)
    orbits = [solve_reference(tr_design.replace(margin=m), directory=tmp_path) for m in (0.1, 0.01)]
    assert all(o.ok for o in orbits)
    assert np.abs(orbits[0].state[0] - orbits[1].state[0]).max() > 1e-4  # really different orbits
    x0 = np.zeros(8)
    assert transition_key(tr_design, orbits[0], x0) != transition_key(tr_design, orbits[1], x0)
    for orbit in orbits:
        tr = solve_transition(tr_design, orbit, x0, directory=tmp_path)
        assert tr.ok, tr.message
        assert not tr.from_cache
        h = orbit.period / N
        u0, u1 = tr.torque[-1], orbit.torque[0]  # the last interval ends on this orbit's start
        sol = solve_ivp(lambda t, s: rhs("coupled", s, u0 + (u1 - u0) * t / h), (0, h),
                        tr.state[-1], method="DOP853", rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(sol.y[:, -1], orbit.state[0], atol=2e-5)
    # and the cache still hits for the same (design, orbit, x0)
    assert solve_transition(tr_design, orbits[1], x0, directory=tmp_path).from_cache
