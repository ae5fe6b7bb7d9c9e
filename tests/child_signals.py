"""``preexec_fn`` for the child processes the tests interrupt with SIGINT.

A shell that starts a job in the background (``pytest &``, a CI runner without a terminal)
starts it with SIGINT ignored, and every child inherits an ignored signal through ``exec``;
Python then installs no ``KeyboardInterrupt`` handler, and the SIGINT a test sends does
nothing. Resetting the disposition in the child gives it what a terminal gives a foreground
command.
"""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """Reset SIGINT to its default disposition (run in the child before ``exec``)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
