"""A controller defined here, outside the package, runs through simulate, sweep and a study.

It is the README's "Adding a controller" example: a plain LQR state regulator on each axis,
T_i = -K_i [p - p_s, p_dot - p_s_dot, theta, theta_dot], with no integral action and no
feed-forward. Nothing in the loop's source is touched: the controller module (this file) is
registered and the loop is assembled with its ``law`` in the controller slot.
"""

import json

import numpy as np
import pytest
import yaml
from numba import njit
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.control import registry
from ballplate_cli.control.base import ControllerType, Design, DesignInputs
from ballplate_cli.control.lqr import lqr
from ballplate_cli.loop import kernel
from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.model.plant import axis_matrices

KIND = "plain_lqr_test"


def design(inputs: DesignInputs) -> Design:
    """cp = [K1 (4), K2 (4)] from LQR on each axis's linear model (1.21)-(1.24)."""
    A1, B1, A2, B2 = axis_matrices(inputs.params, inputs.axle_order)
    Q = np.diag([1e4, 1e2, 1.0, 0.1])
    K1, K2 = lqr(A1, B1, Q, 10.0), lqr(A2, B2, Q, 10.0)
    return Design(cp=np.concatenate([K1, K2]), K1=np.r_[0.0, K1], K2=np.r_[0.0, K2], source="lqr")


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
    registry.register(ControllerType(KIND, __name__, design, default_tau=1.0, summary="test LQR regulator"),
                      replace=True)
    yield
    registry.unregister(KIND)


def test_the_loop_source_names_no_controller():
    body = open(kernel.__file__).read().split('"""', 2)[2]
    for kind in ("feedforward", "integral", "sliding", "kind ==", "ballplate_cli.control"):
        assert kind not in body, kind
    loop = assemble(make_scenario(kind=KIND).slots())
    assert loop.control_law.component == f"{__name__}:law"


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
