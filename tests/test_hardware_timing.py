"""Computation delay line (issue 9, controller.delay)."""

from __future__ import annotations

import numpy as np
import pytest

from ballplate_cli.hardware.timing import delay_init, delay_step, design_delay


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
