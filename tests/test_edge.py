"""``ballplate edge``: coarse grid + bisection of every stability change in T_r."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballplate_cli.config import load_raw_config
from ballplate_cli.runner import run_config
from ballplate_cli.study.edge import coarse_grid, find_edges

#: Non-monotone fake stability: stable on [3.37, 5.12) and [5.61, inf).
FAKE_CHANGES = (3.37, 5.12, 5.61)


def fake_run(cfg: dict) -> dict:
    T = cfg["setpoint"]["period"]
    n_below = sum(T >= c for c in FAKE_CHANGES)
    return {"status": "stable" if n_below % 2 == 1 else "diverged"}


def test_every_change_is_bisected_to_tol():
    res = find_edges({"setpoint": {}}, 2.0, 10.0, tol=0.01, step=0.25, run=fake_run)
    assert len(res.transitions) == 3
    for tr, c in zip(res.transitions, FAKE_CHANGES):
        assert tr["upper"] - tr["lower"] <= 0.01 + 1e-12
        assert tr["lower"] < c <= tr["upper"]
    assert [tr["stable_above"] for tr in res.transitions] == [True, False, True]
    assert res.fastest_stable == res.transitions[0]["upper"]
    assert res.edge == res.transitions[2]["upper"]


def test_no_change_and_all_unstable():
    always = find_edges({}, 2.0, 3.0, step=0.5, run=lambda c: {"status": "stable"})
    assert always.transitions == [] and always.edge == 2.0 and always.fastest_stable == 2.0
    never = find_edges({}, 2.0, 3.0, step=0.5, run=lambda c: {"status": "off_plate"})
    assert math.isnan(never.edge) and math.isnan(never.fastest_stable)


def test_coarse_grid_includes_the_end():
    assert coarse_grid(2.0, 3.0, 0.4) == [2.0, 2.4, 2.8, 3.0]
    with pytest.raises(ValueError):
        coarse_grid(3.0, 2.0, 0.1)


def test_feedforward_edge_agrees_with_a_fine_sweep():
    """Thesis FF on the quadrifolium loses the ball below about 3.6 s (Section 3.3.2)."""
    raw = load_raw_config("configs/fig3_29_feedforward_quadrifolium_3p75s.yaml")
    res = find_edges(raw, 3.25, 4.0, tol=0.02, step=0.25)
    assert len(res.transitions) == 1
    tr = res.transitions[0]
    assert not tr["stable_below"] and tr["stable_above"]
    fine = np.round(np.arange(tr["lower"] - 0.1, tr["upper"] + 0.1 + 1e-9, 0.01), 10)
    stable = []
    for T in fine:
        cfg = dict(raw, setpoint=dict(raw["setpoint"], period=float(T)), duration=None)
        stable.append(run_config(cfg)["status"] == "stable")
    stable = np.array(stable)
    last_unstable = fine[np.flatnonzero(~stable).max()]
    fine_edge = fine[np.flatnonzero(~stable).max() + 1]
    assert not stable[0] and stable[-1]
    # both locate the edge in an interval; the fine sweep's (last unstable, first stable above]
    # and the bisection's (lower, upper] must overlap
    assert last_unstable < tr["upper"] and tr["lower"] < fine_edge
