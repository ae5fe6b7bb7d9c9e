"""Similarity measures (analysis.similarity): against similaritymeasures, against direct recursive
definitions on small cases, and the invariants between them."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from ballplate_cli.analysis import similarity as S
from ballplate_cli.analysis.metrics import lsed_normalized, max_error


def _d(a, b):
    return math.dist(a, b)


def dtw_recursive(a, b):
    @functools.lru_cache(None)
    def c(i, j):
        if i == 0 and j == 0:
            return _d(a[0], b[0])
        best = min(c(i - 1, j) if i else math.inf, c(i, j - 1) if j else math.inf,
                   c(i - 1, j - 1) if i and j else math.inf)
        return _d(a[i], b[j]) + best
    return c(len(a) - 1, len(b) - 1)


def frechet_recursive(a, b):
    @functools.lru_cache(None)
    def c(i, j):
        if i == 0 and j == 0:
            return _d(a[0], b[0])
        best = min(c(i - 1, j) if i else math.inf, c(i, j - 1) if j else math.inf,
                   c(i - 1, j - 1) if i and j else math.inf)
        return max(best, _d(a[i], b[j]))
    return c(len(a) - 1, len(b) - 1)


def lcss_recursive(a, b, eps):
    @functools.lru_cache(None)
    def L(i, j):  # longest common subsequence of a[:i], b[:j]
        if i == 0 or j == 0:
            return 0
        if _d(a[i - 1], b[j - 1]) <= eps:
            return L(i - 1, j - 1) + 1
        return max(L(i - 1, j), L(i, j - 1))
    return L(len(a), len(b))


def edr_recursive(a, b, eps):
    @functools.lru_cache(None)
    def E(i, j):  # edits turning a[:i] into b[:j]
        if i == 0:
            return j
        if j == 0:
            return i
        sub = 0 if _d(a[i - 1], b[j - 1]) <= eps else 1
        return min(E(i - 1, j - 1) + sub, E(i - 1, j) + 1, E(i, j - 1) + 1)
    return E(len(a), len(b))


def _cases():
    rng = np.random.default_rng(1)
    for n, m in [(1, 1), (1, 4), (3, 4), (5, 5), (7, 3), (8, 8)]:
        yield rng.uniform(-0.1, 0.1, (n, 2)), rng.uniform(-0.1, 0.1, (m, 2))


@pytest.mark.parametrize("case", list(range(6)))
def test_kernels_match_direct_definitions(case):
    a, b = list(_cases())[case]
    ta, tb = tuple(map(tuple, a)), tuple(map(tuple, b))
    assert S.dtw_normalized(a, b) == pytest.approx(dtw_recursive(ta, tb) / len(a), rel=1e-12)
    assert S.frechet(a, b) == pytest.approx(frechet_recursive(ta, tb), rel=1e-12)
    for eps in (0.0, 0.03, 0.08, 1.0):
        assert S.lcss(a, b, eps) == pytest.approx(1 - lcss_recursive(ta, tb, eps) / min(len(a), len(b)))
        assert S.edr(a, b, eps) == pytest.approx(edr_recursive(ta, tb, eps) / max(len(a), len(b)))


def test_dtw_and_frechet_match_similaritymeasures():
    sm = pytest.importorskip("similaritymeasures")
    rng = np.random.default_rng(4)
    a = np.cumsum(rng.normal(0, 0.01, (60, 2)), axis=0)
    b = np.cumsum(rng.normal(0, 0.01, (45, 2)), axis=0)
    r, _ = sm.dtw(a, b)
    assert S.dtw_normalized(a, b) == pytest.approx(r / len(a), rel=1e-12)
    assert S.frechet(a, b) == pytest.approx(sm.frechet_dist(a, b), rel=1e-12)


def _lagged_circle(n=361, lag=0.3, shrink=0.97):
    th = np.linspace(0, 4 * np.pi, n)
    ref = 0.15 * np.column_stack([np.cos(th), np.sin(th)])
    resp = shrink * 0.15 * np.column_stack([np.cos(th - lag), np.sin(th - lag)])
    return resp, ref


def test_invariants_on_a_lagged_circle():
    resp, ref = _lagged_circle()
    m = S.measures(resp, ref, list(S.MEASURES))
    assert list(m) == ["lsed_normalized", "dtw_normalized", "frechet", "lcss", "edr", "max_error"]
    assert m["dtw_normalized"] <= m["lsed_normalized"]
    assert m["frechet"] <= m["max_error"] + 1e-15
    # a phase lag is mostly forgiven by the flexible measures
    assert m["dtw_normalized"] < 0.5 * m["lsed_normalized"]
    assert 0 <= m["lcss"] <= 1 and 0 <= m["edr"] <= 1
    assert m["lsed_normalized"] == lsed_normalized(resp, ref)
    assert m["max_error"] == max_error(resp, ref)


def test_all_zero_for_identical_paths():
    _, ref = _lagged_circle()
    m = S.measures(ref, ref.copy(), list(S.MEASURES), threshold=0.0)
    assert all(v == 0.0 for v in m.values()), m


def test_threshold_orders_lcss_and_edr():
    resp, ref = _lagged_circle(lag=0.05)
    loose = S.measures(resp, ref, ["lcss", "edr"], threshold=0.05)
    tight = S.measures(resp, ref, ["lcss", "edr"], threshold=0.001)
    assert loose["lcss"] <= tight["lcss"] and loose["edr"] <= tight["edr"]
    assert loose["lcss"] == 0.0


def test_on_a_simulated_run():
    from ballplate_cli.analysis import metrics as M
    from ballplate_cli.loop.scenario import make_scenario
    from ballplate_cli.runner import run_scenario

    scn = make_scenario(kind="integral", period=6.0)
    traj, met = run_scenario(scn)
    ts = M.steady_state_times(6.0)
    resp = M.hermite_resample(traj.t, traj.state[:, [0, 4]], traj.state[:, [1, 5]], ts)
    ref = scn.setpoint.desired_xy(ts)
    m = S.measures(resp, ref, ["lsed", "dtw", "frechet", "max_error"])
    assert m["lsed_normalized"] == pytest.approx(met["lsed_normalized"], rel=1e-12)
    assert 0 < m["dtw_normalized"] <= m["lsed_normalized"]
    assert 0 < m["frechet"] <= m["max_error"]


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="unknown similarity measure 'dtx'; allowed: lsed, dtw"):
        S.measures(np.zeros((3, 2)), np.zeros((3, 2)), ["dtx"])
    with pytest.raises(ValueError, match="same shape"):
        S.measures(np.zeros((3, 2)), np.zeros((4, 2)), ["dtw"])
    with pytest.raises(ValueError, match="threshold"):
        S.lcss(np.zeros((3, 2)), np.zeros((3, 2)), -1.0)
    with pytest.raises(ValueError, match="non-empty"):
        S.frechet(np.zeros((0, 2)), np.zeros((3, 2)))
