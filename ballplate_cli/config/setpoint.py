"""The ``setpoint`` section: the desired ball trajectory (rose curve, step or regulation)."""

from __future__ import annotations

from ballplate_cli.config.fields import FiniteFloat, PosFloat, PosInt, SetpointKind, _Section


class SetpointConfig(_Section):
    """Desired ball trajectory in the plate frame (Chapter 3 intro, ERRATA item 1).

    Parameters
    ----------
    kind : {'rose', 'step', 'regulation'}
        Rose curve r(theta) = r cos(n/d theta); constant target (x, y); or the origin.
    n, d : int
        Rose-curve selectors (quadrifolium: n = 2, d = 1).
    r : float
        Rose-curve radius [m].
    period : float
        T_r, the time to trace the whole closed curve once [s].
    x, y : float
        Step target x_s, y_s [m] (used only when ``kind`` is ``'step'``).
    """

    kind: SetpointKind = "rose"
    n: PosInt = 2
    d: PosInt = 1
    r: PosFloat = 0.15
    period: PosFloat = 6.0
    x: FiniteFloat = 0.0
    y: FiniteFloat = 0.0
