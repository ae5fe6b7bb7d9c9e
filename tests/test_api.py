"""The Python API (ballplate_cli.simulate, sweep, linear_model, controller_gains, state_space),
trajectory tables and fixed-rate resampling, and the frequency responses behind model --bode."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import ballplate_cli as bp
from ballplate_cli.cli import app
from ballplate_cli.config import ConfigError, load_config
from ballplate_cli.control.frequency import ball_to_angle_response, closed_loop_response
from ballplate_cli.control.lqr import design_gains
from ballplate_cli.model.plant import axis_matrices
from ballplate_cli.setpoints.setpoint import AxisFilters

ROOT = Path(__file__).resolve().parents[1]
FF6 = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
SHORT = {"duration": 6.5, "metrics": {"discard_periods": 1}}


def test_simulate_accepts_path_dict_and_config_and_matches_the_cli(tmp_path):
    by_path = bp.simulate(FF6)
    by_cfg = bp.simulate(load_config(FF6))
    res = CliRunner().invoke(app, ["simulate", str(FF6), "--out", str(tmp_path), "--json",
                                   "--no-figures"])
    cli = json.loads(res.stdout)
    assert set(by_path.metrics) == set(cli)
    for key in ("status", "lsed_normalized", "max_error", "peak_torque", "controller", "tau"):
        assert by_path.metrics[key] == cli[key] == by_cfg.metrics[key]
    assert by_path.status == "stable" and by_path.metrics["out_dir"] is None
    assert by_path.config == load_config(FF6).resolved()
    by_dict = bp.simulate({"controller": {"kind": "integral"}}, overrides=["setpoint.period=5"])
    assert by_dict.config["controller"]["kind"] == "integral"
    assert by_dict.config["setpoint"]["period"] == 5.0
    assert by_dict.metrics["lsed_normalized"] > 10 * by_path.metrics["lsed_normalized"]


def test_simulate_reports_ignored_settings_and_bad_input():
    run = bp.simulate(dict(SHORT, integrator={"dt": 0.004}))
    assert len(run.warnings) == 1 and "integrator.dt" in run.warnings[0]
    with pytest.raises(ConfigError, match="controller.kind"):
        bp.simulate({}, overrides=["controller.kind=pid"])


def test_to_pandas_columns_match_the_arrays():
    traj = bp.simulate(SHORT).trajectory
    df = traj.to_pandas()
    assert list(df.columns[:11]) == ["t", "x", "x_dot", "beta", "beta_dot", "y", "y_dot",
                                     "gamma", "gamma_dot", "T_beta", "T_gamma"]
    assert {"x_s", "beta_s_dot", "gamma_s", "x_d", "y_d", "e_x", "e_y", "e_x_d", "int_e_x",
            "T_hat_beta", "T_tilde_gamma", "s1"} <= set(df.columns)
    np.testing.assert_array_equal(df["gamma_dot"], traj.state[:, 7])
    np.testing.assert_array_equal(df["T_gamma"], traj.torque[:, 1])
    np.testing.assert_array_equal(df["y_s"], traj.setpoint[:, 4])
    np.testing.assert_allclose(df["e_x"], df["x_s"] - df["x"])
    np.testing.assert_allclose(df["e_y_d"], df["y_d"] - df["y"])
    assert df.attrs["status"] == "stable"


def test_export_csv_and_parquet_round_trip(tmp_path):
    traj = bp.simulate(SHORT).trajectory
    ref = traj.to_pandas()
    for fmt in ("csv", "parquet"):
        path = traj.export(tmp_path / f"traj.{fmt}")
        back = (pd.read_csv(path, float_precision="round_trip") if fmt == "csv"
                else pd.read_parquet(path))
        ref.attrs, back.attrs = {}, {}
        pd.testing.assert_frame_equal(back, ref, check_exact=True)  # lossless
    with pytest.raises(ValueError, match="allowed: csv, parquet"):
        traj.export(tmp_path / "traj.xlsx")


def test_resampling_at_the_integrators_own_instants_is_interpolation_free():
    traj = bp.simulate(SHORT).trajectory
    idx = np.arange(0, traj.t.size, 7)
    sub = traj.at(traj.t[idx])
    for name in ("state", "setpoint", "integral", "torque", "torque_ff", "desired", "sliding"):
        np.testing.assert_array_equal(getattr(sub, name), getattr(traj, name)[idx], err_msg=name)


def test_resampling_a_record_that_ends_in_non_finite_values_or_a_repeated_instant():
    """The dense output is the metrics' spline (hermite_resample); a diverged run's non-finite
    last sample spoils only its own interval, and a repeated last instant counts once."""
    from ballplate_cli.analysis.metrics import hermite_resample
    from ballplate_cli.loop.trajectory import Trajectory

    t = np.linspace(0.0, 1.0, 11)
    n = t.size
    state = np.zeros((n, 8))
    state[:, 0], state[:, 1] = np.sin(t), np.cos(t)
    state[:, 4], state[:, 5] = t**3, 3 * t**2

    def traj(t, state):
        z2 = np.zeros((t.size, 2))
        return Trajectory(t=t, state=state, integral=z2, torque=z2, torque_cmd=z2, torque_ff=z2,
                          torque_fb=z2, setpoint=np.zeros_like(state), desired=z2, sliding=z2)

    tq = np.linspace(0.0, 1.0, 41)
    smooth = traj(t, state).at(tq).state
    np.testing.assert_allclose(smooth[:, 4], tq**3, atol=1e-15)  # exact for a cubic
    np.testing.assert_array_equal(smooth[:, [0, 4]][tq < 1.0],
                                  hermite_resample(t, state[:, [0, 4]], state[:, [1, 5]], tq)[tq < 1.0])
    bad = state.copy()
    bad[-1, 0], bad[-1, 1] = np.inf, np.nan  # x diverged in the last step
    out = traj(t, bad).at(tq).state
    inside = tq < t[-2]
    np.testing.assert_array_equal(out[inside], smooth[inside])
    assert np.isnan(out[(tq > t[-2]) & (tq < 1.0), 0]).all()
    assert out[-1, 0] == np.inf  # the recorded value at the recorded instant
    np.testing.assert_array_equal(out[:, 4], smooth[:, 4])  # the other columns are untouched
    again = traj(np.append(t, 1.0), np.vstack([state, state[-1:]])).at(tq).state
    np.testing.assert_array_equal(again, smooth)


def test_resampled_dopri5_agrees_with_a_fine_rk4_run_at_the_same_instants():
    """Dense output at 50 Hz of the adaptive run vs RK4 at 1 ms, whose steps include the 50 Hz
    instants (so its resample is the integrator's own values there)."""
    adaptive = bp.simulate(dict(SHORT, output={"rate": 50}))
    fine = bp.simulate(dict(SHORT, integrator={"method": "rk4", "dt": 0.001},
                            output={"rate": 50}))
    a, f = adaptive.trajectory, fine.trajectory
    np.testing.assert_allclose(a.t, np.arange(a.t.size) / 50.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.t, f.t)
    assert a.t[-1] == pytest.approx(6.5)
    np.testing.assert_allclose(a.state[:, [0, 4]], f.state[:, [0, 4]], atol=2e-6)  # m
    np.testing.assert_allclose(a.state[:, [1, 5]], f.state[:, [1, 5]], atol=2e-5)  # m/s
    np.testing.assert_allclose(a.state[:, [2, 6]], f.state[:, [2, 6]], atol=2e-5)  # rad
    # plain linear interpolation of the same samples would be far worse on the velocities
    lin = np.interp(a.t, bp.simulate(SHORT).trajectory.t, bp.simulate(SHORT).trajectory.state[:, 3])
    assert np.abs(lin - f.state[:, 3]).max() > 10 * np.abs(a.state[:, 3] - f.state[:, 3]).max()


def test_sweep_in_memory_and_to_a_folder(tmp_path):
    df = bp.sweep(SHORT, periods=[5, 6], grid={"controller.kind": ["integral", "feedforward"]})
    assert len(df) == 4 and df["run_id"].is_unique
    assert list(df.columns[:3]) == ["run_id", "controller.kind", "setpoint.period"]
    ff = df[df["controller.kind"] == "feedforward"]["lsed_normalized"].max()
    assert ff * 10 < df[df["controller.kind"] == "integral"]["lsed_normalized"].min()
    # per-kind thesis tau follows the grid because the raw mapping is expanded
    df2 = bp.sweep(FF6, periods="5:5.5:0.5", grid=["controller.kind=integral,sliding_mode"],
                   out=tmp_path / "s", overrides=["duration=12", "setpoint.period=5"])
    assert (tmp_path / "s" / "runs.csv").exists() and len(df2) == 4
    assert set(df2["status"]) <= {"stable", "diverged", "off_plate", "solver_failed"}


def test_linear_model_and_state_space_poles_match_model_json():
    res = CliRunner().invoke(app, ["model", "--json"])
    obj = json.loads(res.stdout)
    lm = bp.linear_model()
    assert list(lm.A.columns) == obj["state_order"] and list(lm.B.columns) == ["T_beta", "T_gamma"]
    assert lm.A.loc["beta_dot", "beta"] == pytest.approx(obj["A"][3][2])
    assert lm.B.loc["gamma_dot", "T_gamma"] == pytest.approx(obj["B"][7][1])
    ss = bp.state_space()
    assert list(ss.state_labels) == obj["state_order"] and list(ss.input_labels) == ["T_beta", "T_gamma"]
    poles = np.sort_complex(np.asarray(ss.poles()))
    ev = np.sort_complex(np.array([complex(re, im) for re, im in obj["eigenvalues"]]))
    np.testing.assert_allclose(poles, ev, atol=1e-9)
    heavy = bp.linear_model({"plant": {"params": {"m_b": 0.5}}})
    assert heavy.A.loc["x_dot", "beta"] != lm.A.loc["x_dot", "beta"]


def test_controller_gains_are_labelled_and_their_poles_are_the_closed_loop_eigenvalues():
    g = bp.controller_gains({"controller": {"kind": "integral"}})
    assert list(g.K1.index) == ["int_e_x", "e_x", "e_x_dot", "beta", "beta_dot"]
    assert list(g.K2.index) == ["int_e_y", "e_y", "e_y_dot", "gamma", "gamma_dot"]
    assert g.source == "lqr" and list(g.table.index) == ["K1", "K2"]
    assert np.all(g.poles_axis1.real < 0) and np.all(g.poles_axis2.real < 0)
    ff = bp.controller_gains(FF6)
    assert list(ff.K1.index)[3:] == ["e_beta", "e_beta_dot"]
    # the poles (eigenvalues of A_a - B_a K, augmented model (3.7)) are the roots of the
    # Laplace-domain loop that closed_loop_response solves: det(s I - A - B g(s)^T) = 0 with
    # g = [K0/s + K1, K2, -K3, -K4] (module docstring of control.frequency)
    A1, B1, _, _ = axis_matrices()
    K = g.K1.to_numpy()

    def det(s):
        gs = np.array([K[0] / s + K[1], K[2], -K[3], -K[4]])
        return np.linalg.det(s * np.eye(4) - A1 - np.outer(B1, gs)) * s

    scale = abs(det(1.0 + 0j))
    for pole in g.poles_axis1:
        assert abs(det(pole)) < 1e-8 * scale * max(1.0, abs(pole)) ** 5
    assert abs(det(-3.0 + 0j)) > 1e-3 * scale  # not a pole
    with pytest.raises(ValueError, match="no gain rows"):
        bp.controller_gains({"controller": {"kind": "sliding_mode"}})


def test_closed_loop_responses_unit_dc_gain_and_exact_feedforward_tracking():
    A1, B1, A2, B2 = axis_matrices()
    w = np.logspace(-3, 2, 30)
    H_int = closed_loop_response("integral", A1, B1, design_gains("integral").K1, w)
    assert abs(H_int[0] - 1) < 1e-4  # integral action: no steady-state error
    H_ff = closed_loop_response("feedforward", A1, B1, design_gains("feedforward").K1, w)
    np.testing.assert_allclose(H_ff, 1.0, atol=1e-9)  # consistent setpoint: exact tracking
    H2 = closed_loop_response("integral", A2, B2, design_gains("integral").K2, w)
    np.testing.assert_allclose(H2, H_int, rtol=1e-9)  # the y axis mirrors the x axis
    G = ball_to_angle_response(AxisFilters.from_axis(A1, B1), np.array([1.0, 3.0]))
    f = AxisFilters.from_axis(A1, B1)
    np.testing.assert_allclose(G, [f.angle_tf(1j), f.angle_tf(3j)])


def test_closed_loop_response_predicts_the_simulated_linear_plant():
    """Integral controller on the linear plant, no smoothing, a circle (x = r/2 (1 + cos W t))
    at W = 2 pi / T_r: after the transient, x oscillates with the gain and phase of H(j W)."""
    T, r = 2.0, 0.01
    run = bp.simulate({"plant": {"model": "linear"},
                       "controller": {"kind": "integral", "smoothing": "none"},
                       "setpoint": {"curve": "circle", "r": r, "period": T},
                       "initial_state": {"x": r, "y": 0.0}, "duration": 30.0,
                       "output": {"rate": 100}})
    tr = run.trajectory
    keep = tr.t > 24.0
    t, x = tr.t[keep], tr.state[keep, 0] - r / 2
    W = 2 * np.pi / T
    coef, *_ = np.linalg.lstsq(np.column_stack([np.cos(W * t), -np.sin(W * t)]), x, rcond=None)
    measured = complex(coef[0], coef[1]) / (r / 2)
    A1, B1, _, _ = axis_matrices()
    H = closed_loop_response("integral", A1, B1, design_gains("integral").K1, np.array([W]))[0]
    assert abs(H) > 1.2  # a resonant frequency: the test can tell 1 from H
    assert abs(measured - H) < 2e-3 * abs(H)


def test_api_refuses_a_run_over_the_resource_limits(monkeypatch):
    """simulate and sweep go through the commands' validate-and-resolve step and its guard."""
    monkeypatch.setenv("BALLPLATE_MAX_STEPS", "10")
    with pytest.raises(ConfigError, match="BALLPLATE_MAX_STEPS"):
        bp.simulate(FF6)
    with pytest.raises(ConfigError, match="BALLPLATE_MAX_STEPS"):
        bp.sweep(FF6, periods=[6.0])
