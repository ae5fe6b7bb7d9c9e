"""Reference computation-delay line for the tests (``controller.delay``): the torques computed at
sample k are applied from sample k + d on (d whole samples, 0 by default), held in between.

Written independently of the compiled loop, which keeps its own delay queue
(``_sample`` in ``ballplate_cli/loop/kernel.py``); tests/test_hardware_timing.py and
tests/test_hardware_closed_loop.py check the loop against this line.

A ring buffer of d + 1 torque pairs in a delay-line vector ``dl``: at sample k, :func:`delay_step`
stores the new command and returns the one computed at sample k - d. Before the first d
commands have come through, the initial torques of :func:`delay_init` (normally 0: motors off)
are applied.
"""

from __future__ import annotations

import numpy as np


def design_delay(delay: int) -> np.ndarray:
    """Delay line ``dl`` for ``delay`` samples (an integer >= 0): [d, ring of 2 (d + 1)]."""
    if isinstance(delay, bool) or int(delay) != delay or delay < 0:
        raise ValueError(f"controller.delay must be a whole number of samples >= 0, got {delay!r}")
    dl = np.zeros(1 + 2 * (int(delay) + 1))
    dl[0] = int(delay)
    return dl


def delay_init(dl, u0):
    """Fill the delay line with the torques u0 (2) [N m] applied before the first command."""
    for j in range(int(dl[0]) + 1):
        dl[1 + 2 * j] = u0[0]
        dl[2 + 2 * j] = u0[1]


def delay_step(k, u_cmd, dl, u_out):
    """Push the command u_cmd (2) of sample k; write the command of sample k - d into u_out."""
    ring = int(dl[0]) + 1
    s = 1 + 2 * (k % ring)
    dl[s] = u_cmd[0]
    dl[s + 1] = u_cmd[1]
    o = 1 + 2 * ((k + 1) % ring)
    u_out[0] = dl[o]
    u_out[1] = dl[o + 1]
