"""``controller.kind: optimal_tracking`` in the compiled loop.

The compiled loop's law is checked against the SciPy closed loop of
:mod:`ballplate_cli.control.optimal_tracking.reference_loop` (written separately around the same
offline reference), and the controller against its quadrifolium targets (LSED < 1 mm at T_r = 3.5 s, at
least 10x below feed-forward at 6 s).
"""

import numpy as np
import pytest

from ballplate_cli.control.optimal_tracking.design import TrackingDesign
from ballplate_cli.control.optimal_tracking.reference_loop import simulate_reference_loop
from ballplate_cli.control.optimal_tracking.solver import solve_reference
from ballplate_cli.control.optimal_tracking.transition import solve_transition
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.runner import run_scenario

OPT = {"n_intervals": 60}


def test_compiled_loop_matches_the_scipy_reference_loop(tmp_path, monkeypatch):
    monkeypatch.setenv("BALLPLATE_CACHE_DIR", str(tmp_path))
    scn = make_scenario(kind="optimal_tracking", period=4.0, duration=8.0, optimal=OPT, rtol=1e-9, atol=1e-12)
    traj = simulate(scn)
    td = TrackingDesign(period=4.0, n_intervals=60, params=scn.params)
    orbit = solve_reference(td)
    tr = solve_transition(td, orbit, scn.x0)
    assert scn.design.info["transition"] == "planned"
    ref = simulate_reference_loop(orbit, td, scn.x0, 8.0, transition=tr, rtol=1e-10, atol=1e-12)
    assert traj.status == "stable" and ref["success"]
    for j in range(8):  # (linear interpolation of the adaptive record onto SciPy's times: ~1e-5)
        got = np.interp(ref["t"], traj.t, traj.state[:, j])
        assert np.abs(got - ref["state"][:, j]).max() < 1e-4 * max(1.0, np.abs(ref["state"][:, j]).max()), j


@pytest.mark.parametrize("period", [3.5, 6.0])
def test_quadrifolium_targets(period, tmp_path, monkeypatch):
    """T_r = 3.5 s (feed-forward loses the ball): LSED < 1 mm; T_r = 6 s: >= 10x below FF."""
    monkeypatch.setenv("BALLPLATE_CACHE_DIR", str(tmp_path))
    _, ff = run_scenario(make_scenario(kind="feedforward", period=period))
    _, opt = run_scenario(make_scenario(kind="optimal_tracking", period=period))
    assert opt["status"] == "stable"
    assert opt["peak_torque"] <= 1.33 + 1e-12
    if period == 3.5:
        assert ff["status"] != "stable" and opt["lsed_normalized"] < 1e-3
    else:
        assert opt["lsed_normalized"] * 10 <= ff["lsed_normalized"]


def test_a_solver_failure_is_a_run_status(monkeypatch, tmp_path):
    from ballplate_cli.control.optimal_tracking import controller
    from ballplate_cli.control.optimal_tracking.design import OptimalReference
    from ballplate_cli.runner import run_config

    def failing(design, *a, **k):
        return OptimalReference(t=np.zeros(0), state=np.zeros((0, 8)), torque=np.zeros((0, 2)),
                                period=design.period, status="failed", message="Infeasible_Problem_Detected",
                                objective=np.nan, rms_error=np.nan, max_error=np.nan)

    monkeypatch.setattr(controller, "solve_reference", failing)
    out = run_config({"controller": {"kind": "optimal_tracking"}})
    assert out["status"] == "solver_failed" and "Infeasible_Problem_Detected" in out["error"]
