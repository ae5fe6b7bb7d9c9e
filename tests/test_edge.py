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
    assert res.fastest_stable_found == res.transitions[0]["upper"]
    assert res.edge == res.transitions[2]["upper"]
    assert res.last_unstable == res.transitions[2]["lower"]
    # the stable band [3.37, 5.12) lies below the edge: reported as an island, not as the edge
    assert [(i["lower"], i["upper"]) for i in res.islands] == [
        (res.transitions[0]["upper"], res.transitions[1]["lower"])]


def test_no_change_and_all_unstable():
    always = find_edges({}, 2.0, 3.0, step=0.5, run=lambda c: {"status": "stable"})
    assert always.transitions == [] and always.edge == 2.0 and always.fastest_stable_found == 2.0
    assert always.islands == [] and math.isnan(always.last_unstable)
    assert always.as_dict()["edge_bracket"] == {"lower": None, "upper": 2.0}
    never = find_edges({}, 2.0, 3.0, step=0.5, run=lambda c: {"status": "off_plate"})
    assert math.isnan(never.edge) and math.isnan(never.fastest_stable_found)
    assert never.islands == [] and never.as_dict()["edge_bracket"] is None


#: Stable on a narrow island [3.545, 3.585] inside the coarse interval (3.5, 3.75), and above 3.742
#: (the shape of the trifolium's sliding-mode stability).
def island_run(cfg: dict) -> dict:
    T = cfg["setpoint"]["period"]
    return {"status": "stable" if 3.545 <= T <= 3.585 or T >= 3.742 else "diverged"}


def test_the_edge_is_not_called_the_fastest_stable_period_when_islands_may_lie_below():
    res = find_edges({"setpoint": {}}, 2.0, 10.0, tol=0.01, step=0.25, run=island_run)
    assert res.last_unstable < 3.742 <= res.edge <= res.last_unstable + 0.01
    assert res.islands == []  # the bisection never ran inside the island
    d = res.as_dict()
    assert "fastest_stable" not in d
    assert d["edge"] == res.edge
    assert d["edge_bracket"] == {"lower": res.last_unstable, "upper": res.edge}
    assert d["below_edge"] == {"search": "coarse_grid", "step": 0.25, "exhaustive": False,
                               "islands": []}


def test_scanning_below_the_edge_finds_the_island():
    plain = find_edges({"setpoint": {}}, 2.0, 10.0, tol=0.01, step=0.25, run=island_run)
    res = find_edges({"setpoint": {}}, 2.0, 10.0, tol=0.01, step=0.25, run=island_run,
                     scan_below=0.01)
    assert res.edge == plain.edge and res.last_unstable == plain.last_unstable
    assert res.islands == [{"lower": 3.55, "upper": 3.58, "runs": 4}]
    assert res.fastest_stable_found == 3.55
    assert res.as_dict()["below_edge"]["search"] == "scan"
    assert res.as_dict()["below_edge"]["step"] == 0.01
    scanned = [p for p in res.runs if p < res.last_unstable]
    assert min(scanned) == 2.0 and len(scanned) > (res.last_unstable - 2.0) / 0.01
    with pytest.raises(ValueError, match="scan_below"):
        find_edges({}, 2.0, 3.0, run=island_run, scan_below=0)


def test_edge_command_says_what_it_searched(monkeypatch):
    """Text and JSON name the edge, its bracket, and that the periods below were not exhausted."""
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from ballplate_cli import runner as runner_mod
    from ballplate_cli.cli import app

    monkeypatch.setattr(runner_mod, "run_config", island_run)
    quad = str(Path(__file__).resolve().parents[1] / "configs"
               / "fig3_28_feedforward_quadrifolium_6s.yaml")
    cli = CliRunner()
    res = cli.invoke(app, ["edge", quad, "--between", "3:4"])
    assert res.exit_code == 0, res.output
    out = res.stdout
    assert "fastest stable T_r 3.7" not in out
    assert "stability edge T_r = 3.74" in out and "every period searched from 3.74" in out
    assert "not exhaustively" in out and "--scan-below" in out
    assert "stable islands below the edge: none found" in out
    res = cli.invoke(app, ["edge", quad, "--between", "3:4", "--scan-below", "0.01"])
    assert res.exit_code == 0, res.output
    assert "stable islands below the edge: 3.5500-3.5800 s (4 stable)" in res.stdout
    assert "fastest stable T_r found: 3.5500 s" in res.stdout
    res = cli.invoke(app, ["edge", quad, "--between", "3:4", "--json"])
    obj = json.loads(res.stdout)
    assert obj["below_edge"]["exhaustive"] is False and "fastest_stable" not in obj
    assert obj["edge_bracket"]["upper"] == obj["edge"]
    res = cli.invoke(app, ["edge", quad, "--between", "3:4", "--scan-below", "0"])
    assert res.exit_code == 2 and "--scan-below" in res.output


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
