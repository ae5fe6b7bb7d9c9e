"""A controller defined here, outside the package, runs through simulate, sweep and a study.

It is the README's "Adding a controller" example: a plain LQR state regulator on each axis,
T_i = -K_i [p - p_s, p_dot - p_s_dot, theta, theta_dot], with no integral action and no
feed-forward. Nothing in the loop's source is touched: the controller module (this file) is
registered and the loop is assembled with its ``law`` in the controller slot. Its registry
entry also says everything the outputs need (its own settings section, its gain rows for
``ballplate model``, label and colour, a report row), and no file outside this one changes for
them to appear there.
"""

import json

import numpy as np
import pytest
import yaml
from numba import njit
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.control import registry
from ballplate_cli.control.base import ControllerType, Design, DesignInputs, GainRows, Settings
from ballplate_cli.control.labelled import ControllerGains
from ballplate_cli.control.lqr import lqr
from ballplate_cli.fieldtypes import PosFloat, Section
from ballplate_cli.loop import kernel
from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.model.plant import axis_matrices

KIND = "plain_lqr_test"
LABEL = "Plain LQR (test)"
COLOR = "tab:cyan"


class PlainSettings(Section):
    """``controller.plain_test``: the LQR input weight."""

    r: PosFloat = 10.0


def design(inputs: DesignInputs) -> Design:
    """cp = [K1 (4), K2 (4)] from LQR on each axis's linear model (1.21)-(1.24)."""
    A1, B1, A2, B2 = axis_matrices(inputs.params, inputs.axle_order)
    Q = np.diag([1e4, 1e2, 1.0, 0.1])
    r = inputs.settings.r if inputs.settings is not None else PlainSettings().r
    K1, K2 = lqr(A1, B1, Q, r), lqr(A2, B2, Q, r)
    return Design(cp=np.concatenate([K1, K2]), K1=np.r_[0.0, K1], K2=np.r_[0.0, K2], source="lqr")


def gain_view(params, Q=None, R=None, K1=None, K2=None, axle_order="beta_outer"):
    """What ``ballplate model`` shows: the 4-entry rows and the poles of A - B K per axis."""
    import pandas as pd

    cp = design(DesignInputs(params=params, axle_order=axle_order)).cp
    A1, B1, A2, B2 = axis_matrices(params, axle_order)
    rows, poles = [], []
    for (A, B), K, (p, th) in (((A1, B1), cp[:4], ("x", "beta")), ((A2, B2), cp[4:], ("y", "gamma"))):
        rows.append(pd.Series(K, index=[f"e_{p}", f"e_{p}_dot", th, f"{th}_dot"]))
        ev = np.linalg.eigvals(A - np.outer(B, K))
        poles.append(ev[np.lexsort((ev.imag, ev.real))])
    return ControllerGains(KIND, rows[0], rows[1], "lqr", poles[0], poles[1])


LAW = "T = -K [p - p_s, p_dot - p_s_dot, theta, theta_dot]"
ENTRY = ControllerType(
    KIND, __name__, design, default_tau=1.0, summary="test LQR regulator", label=LABEL,
    color=COLOR, marker="X", short="plain", settings=Settings("plain_test", PlainSettings),
    uses_gains=False, gain_rows=GainRows(gain_view, LAW),
    report_settings=(("test regulator input weight R", "controller.plain_test.r", "10"),))


@njit(cache=True)
def law(t, z, ref, cp, u, aux, ws):
    for i in range(2):
        o, k, r = 4 * i, 4 * i, 6 * i
        tq = -(cp[k] * (z[o] - ref[r]) + cp[k + 1] * (z[o + 1] - ref[r + 1]) + cp[k + 2] * z[o + 2]
               + cp[k + 3] * z[o + 3])
        u[i] = tq
        aux[i] = 0.0
        aux[2 + i] = tq
        aux[4 + i] = 0.0


@njit(cache=True)
def state_rate(t, z, ref, cp, dz):
    dz[8] = 0.0
    dz[9] = 0.0


@pytest.fixture(autouse=True)
def registered():
    registry.register(ENTRY, replace=True)
    yield
    registry.unregister(KIND)


def test_the_loop_source_names_no_controller():
    body = open(kernel.__file__).read().split('"""', 2)[2]
    for kind in ("feedforward", "integral", "sliding", "kind ==", "ballplate_cli.control"):
        assert kind not in body, kind
    loop = assemble(make_scenario(kind=KIND).slots())
    assert loop.controller.component == f"{__name__}:law,state_rate"


def test_registered_controller_regulates_through_simulate():
    traj = simulate(make_scenario(kind=KIND, setpoint="regulation", duration=8.0))
    assert traj.status == "stable"
    # the law really ran: the commanded torque is -K (x - x_s) with the smoothed setpoint x_s
    K1 = design(DesignInputs(params=make_scenario().params)).cp[:4]
    n = len(traj.t) // 10
    e = traj.state[n, [0, 1, 2, 3]] - np.r_[traj.setpoint[n, [0, 1]], 0.0, 0.0]
    assert abs(traj.torque_cmd[n, 0]) > 1e-3
    assert traj.torque_cmd[n, 0] == pytest.approx(-(K1 @ e), rel=1e-9)
    assert np.abs(traj.state[-1, [0, 4]]).max() < 1e-3  # the ball is brought to the centre
    assert np.all(traj.integral == 0.0)  # its state_rate keeps the controller states at zero


def _config(tmp_path, **setpoint):
    cfg = {"name": "ext", "controller": {"kind": KIND}, "setpoint": {"kind": "rose", "period": 8.0, **setpoint}}
    p = tmp_path / "ext.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def test_registered_controller_through_the_cli(tmp_path):
    runner = CliRunner()
    cfg = _config(tmp_path)
    res = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path / "sim"), "--json", "--no-figures"])
    assert res.exit_code == 0, res.output
    metrics = json.loads(res.output[res.output.index("{"):])
    assert metrics["status"] == "stable" and metrics["lsed_normalized"] > 0
    res = runner.invoke(app, ["sweep", str(cfg), "--periods", "7,8", "--backend", "serial",
                              "--out", str(tmp_path / "sweep")])
    assert res.exit_code == 0, res.output
    runs = (tmp_path / "sweep" / "runs.csv").read_text()
    assert runs.count("stable") == 2
    study = {"name": "ext", "base": {"setpoint": {"kind": "rose", "r": 0.15}}, "periods": "7,8",
             "controllers": [KIND, "feedforward"], "curves": [{"n": 2, "d": 1}], "claims": False}
    sp = tmp_path / "study.yaml"
    sp.write_text(yaml.safe_dump(study))
    res = runner.invoke(app, ["study", str(sp), "--backend", "serial", "--out", str(tmp_path / "study")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "study" / "lsed_quadrifolium.png").exists()
    # the report names it by its label and shows the row its entry asks for
    report = (tmp_path / "study" / "report.md").read_text()
    assert f"{KIND} ({LABEL}), feedforward (FSFB with feed forward)" in report
    assert "| test regulator input weight R | 10 | default |" in report
    assert "sliding-mode" not in report  # another controller's rows stay out


def test_model_shows_a_registered_controllers_own_gain_rows():
    res = CliRunner().invoke(app, ["model", "--json", "--set", f"controller.kind={KIND}"])
    assert res.exit_code == 0, res.output
    c = json.loads(res.output)["controller"]
    own = gain_view(make_scenario().params)
    assert c["kind"] == KIND and c["gains_source"] == "lqr"
    assert c["K1"] == own.K1.tolist() and c["K2"] == own.K2.tolist()
    assert c["gain_components"] == {"K1": ["e_x", "e_x_dot", "beta", "beta_dot"],
                                    "K2": ["e_y", "e_y_dot", "gamma", "gamma_dot"]}
    assert all(re < 0 for re, _ in c["closed_loop_poles"]["axis1"])
    res = CliRunner().invoke(app, ["model", "--set", f"controller.kind={KIND}"])
    assert res.exit_code == 0, res.output
    assert f"Controller {KIND}\n  gains (lqr), {LAW}" in res.output


def test_a_study_figure_draws_it_with_its_label_and_colour():
    import pandas as pd
    from matplotlib.colors import to_hex

    from ballplate_cli.analysis.figures import lsed_study_figure

    df = pd.DataFrame({"controller.kind": [KIND, KIND, "integral", "integral"],
                       "setpoint.period": [5.0, 6.0, 5.0, 6.0], "setpoint.n": 2, "setpoint.d": 1,
                       "status": ["stable", "diverged", "stable", "stable"],
                       "lsed_normalized": [1e-3, np.nan, 4e-2, 3e-2]})
    fig = lsed_study_figure(df, "quadrifolium")
    ax = fig.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["FSFB with integral action", LABEL, "unstable"]  # styled kinds in registry order
    line = next(ln for ln in ax.get_lines() if ln.get_label() == LABEL)
    assert to_hex(line.get_color()) == to_hex(COLOR) and line.get_marker() == "X"
    assert "plain" in [t.get_text() for t in ax.texts]  # its short name marks the unstable run


def test_its_own_settings_section_is_checked_resolved_and_warned_about():
    from ballplate_cli.config import ConfigError, config_from_dict, ineffective_settings

    cfg = config_from_dict({"controller": {"kind": KIND, "plain_test": {"r": 20}}})
    assert cfg.controller.own_settings() == PlainSettings(r=20.0)
    assert cfg.resolved()["controller"]["plain_test"] == {"r": 20.0}
    assert "plain_test" not in config_from_dict({"controller": {"kind": KIND}}).resolved()["controller"]
    assert ineffective_settings(cfg) == []
    other = config_from_dict({"controller": {"kind": "feedforward", "plain_test": {"r": 3}}})
    assert ineffective_settings(other) == [
        ("controller.plain_test.r", f"is used only by the {KIND} controller, not by feedforward")]
    with pytest.raises(ConfigError) as e:
        config_from_dict({"controller": {"kind": KIND, "plain_test": {"rr": 3}}})
    assert (e.value.field, e.value.message) == (
        "controller.plain_test.rr", "unknown field 'rr'; allowed: r (did you mean 'r'?)")
    with pytest.raises(ConfigError) as e:
        config_from_dict({"controller": {"kind": KIND, "gains": {"K1": [1] * 5, "K2": [1] * 5}}})
    assert e.value.field == "controller.gains.K1" and e.value.message.endswith(f"not by {KIND}")


def test_report_labels_a_registered_controllers_gains_as_its_own():
    from ballplate_cli.study.report import config_facts
    from ballplate_cli.study.spec import study_from_dict

    study = study_from_dict({"name": "own", "periods": [6], "controllers": [KIND, "integral"],
                             "curves": [{"n": 2, "d": 1}]})
    facts = {setting: value for setting, value, _ in config_facts(study)}
    gains = facts["controller gains"]
    assert f"{KIND}: its own design, not from the thesis (test LQR regulator)" in gains
    assert "integral: thesis gains" in gains and f"{KIND}: thesis" not in gains
    assert facts["smoothing time constant tau [s]"].endswith(
        "(per-kind default; the thesis's for its controllers)")
