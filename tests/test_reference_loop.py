"""The optimal reference under saturated LQR feedback (Python reference loop) meets its
quadrifolium targets: 10x below the thesis's feed-forward at T_r = 6 s, < 1 mm at 3.5 s."""

from __future__ import annotations

import numpy as np
import pytest

from ballplate_cli.analysis import metrics as M
from ballplate_cli.config import config_from_dict, load_config, load_raw_config
from ballplate_cli.control.optimal_tracking import solve_reference
from ballplate_cli.control.optimal_tracking.reference_loop import (
    design_from_config,
    simulate_reference_loop,
)
from ballplate_cli.runner import run_config
from ballplate_cli.setpoints.setpoint import rose_curve

CONFIG = "configs/fig3_28_feedforward_quadrifolium_6s.yaml"


def _loop_lsed(T: float, tmp_path, n_intervals: int) -> tuple[float, float]:
    cfg = load_config(CONFIG, [f"setpoint.period={T}"])
    d = design_from_config(cfg, {"n_intervals": n_intervals})
    ref = solve_reference(d, directory=tmp_path)
    assert ref.ok, ref.message
    res = simulate_reference_loop(ref, d, cfg.initial_state_vector(), 4 * T, tau=1.0)
    assert res["success"] and np.abs(res["torque"]).max() <= d.params.torque_max + 1e-12
    ts = M.steady_state_times(T, 4, 2, 30.0)
    xy = res["dense"](ts)[[0, 4]].T
    x, y = rose_curve(2, 1, 0.15, T)
    return M.lsed_normalized(xy, np.column_stack([x(ts), y(ts)])), ref.max_error


@pytest.mark.parametrize("T", [3.5, 6.0])
def test_quadrifolium_targets(T, tmp_path):
    lsed, _ = _loop_lsed(T, tmp_path, 100)
    raw = load_raw_config(CONFIG)
    ff = run_config(config_from_dict(dict(raw, setpoint=dict(raw["setpoint"], period=T))).resolved())
    if T == 3.5:
        assert ff["status"] != "stable"  # the thesis's FF loses the ball here
        assert lsed < 1e-3
    else:
        assert ff["status"] == "stable" and lsed < ff["lsed_normalized"] / 10


def test_design_from_config():
    cfg = load_config(CONFIG, ["plant.model=linear", "setpoint.period=4.5"])
    d = design_from_config(cfg, {"margin": 0.2})
    assert (d.model, d.period, d.margin, d.n, d.d, d.r) == ("linear", 4.5, 0.2, 2, 1, 0.15)
    with pytest.raises(ValueError, match="unknown optimal_tracking option"):
        design_from_config(cfg, {"gain": 1})
    with pytest.raises(ValueError, match="rose"):
        design_from_config(load_config("configs/fig3_27_feedforward_step.yaml"))


def test_transition_onto_the_orbit(tmp_path):
    from scipy.integrate import solve_ivp

    from ballplate_cli.control.optimal_tracking.table import reference_table
    from ballplate_cli.control.optimal_tracking.transition import solve_transition, transition_at
    from ballplate_cli.model.plant import rhs

    T = 3.5
    cfg = load_config(CONFIG, [f"setpoint.period={T}"])
    d = design_from_config(cfg, {"n_intervals": 80})
    orbit = solve_reference(d, directory=tmp_path)
    x0 = cfg.initial_state_vector()
    tr = solve_transition(d, orbit, x0, directory=tmp_path)
    assert tr.ok, tr.message
    np.testing.assert_allclose(tr.state[0], x0, atol=1e-12)
    assert np.abs(tr.torque).max() <= d.torque_bound + 1e-8
    h = T / d.n_intervals
    u0, u1 = tr.torque[-1], orbit.torque[0]  # the last interval ends on the orbit's first point
    sol = solve_ivp(lambda t, s: rhs("coupled", s, u0 + (u1 - u0) * t / h), (0, h), tr.state[-1],
                    method="DOP853", rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(sol.y[:, -1], orbit.state[0], atol=2e-5)
    cp, cpt = reference_table(orbit), reference_table(tr)
    x, u = np.empty(8), np.empty(2)
    transition_at(T - 1e-9, cp, cpt, x, u)
    np.testing.assert_allclose(x, orbit.state[0], atol=1e-6)
    transition_at(0.0, cp, cpt, x, u)
    np.testing.assert_allclose(x, x0, atol=1e-12)
    assert solve_transition(d, orbit, x0, directory=tmp_path).from_cache
    # with the planned transition the steady state is closer to the curve than with the blend
    ts = M.steady_state_times(T, 4, 2, 30.0)
    xd, yd = rose_curve(2, 1, 0.15, T)
    lsed = {}
    for name, trans in (("blend", None), ("transition", tr)):
        res = simulate_reference_loop(orbit, d, x0, 4 * T, tau=1.0, transition=trans)
        lsed[name] = M.lsed_normalized(res["dense"](ts)[[0, 4]].T, np.column_stack([xd(ts), yd(ts)]))
    assert lsed["transition"] < 0.5 * lsed["blend"] and lsed["transition"] < 1e-3
