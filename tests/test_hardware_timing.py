"""Computation delay (``controller.delay``): the reference delay line (tests/reference_delay.py)
on its own, then the compiled loop's delay against it in a closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from reference_delay import delay_init, delay_step, design_delay
from test_hardware_closed_loop import SUB, _scenario, run_loop

from ballplate_cli.loop.simulation import simulate


@pytest.mark.parametrize("d", [0, 1, 3])
def test_commands_come_out_d_samples_later(d):
    dl = design_delay(d)
    delay_init(dl, np.array([0.01, -0.02]))
    cmds = np.random.default_rng(0).normal(size=(30, 2))
    out = np.empty((30, 2))
    u = np.empty(2)
    for k in range(30):
        delay_step(k, cmds[k], dl, u)
        out[k] = u
    np.testing.assert_array_equal(out[d:], cmds[:30 - d])
    np.testing.assert_array_equal(out[:d], np.tile([0.01, -0.02], (d, 1)))


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_bad_delay_is_refused(bad):
    with pytest.raises(ValueError, match="controller.delay"):
        design_delay(bad)


@pytest.mark.parametrize("d", [2, 3])
def test_compiled_loop_delays_like_the_reference_line(d):
    """The compiled loop with ``delay: d`` (its own queue) gives the run of the Python loop of
    tests/test_hardware_closed_loop.py, whose commands pass through the reference line: zero
    torque for the first d samples, then each command d samples late."""
    scn = _scenario(duration=3.0, delay=d)
    t, xs, status = run_loop(scn, delay=d)
    traj = simulate(scn)
    assert status == traj.status == "stable"
    np.testing.assert_allclose(traj.state[::SUB][:len(xs)], xs, rtol=0, atol=1e-10)
