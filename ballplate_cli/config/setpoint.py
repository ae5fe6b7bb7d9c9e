"""The ``setpoint`` section: the desired ball trajectory (rose curve, step or regulation)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import model_validator

from ballplate_cli.config.errors import _fail, _num
from ballplate_cli.config.fields import (
    FiniteFloat,
    PosFloat,
    PosInt,
    SetpointKind,
    _choice,
    _Section,
)

#: Named rose curves (Chapter 4, Appendix A) as (n, d) of r cos(n/d theta).
ROSE_CURVES = {
    "quadrifolium": (2, 1),
    "durer_folium": (1, 2),
    "trifolium": (3, 1),
    "circle": (1, 1),
    "limacon_trisectrix": (1, 3),
}

CurveName = _choice(Literal["quadrifolium", "durer_folium", "trifolium", "circle",
                            "limacon_trisectrix"])


class SetpointConfig(_Section):
    """Desired ball trajectory in the plate frame (Chapter 3 intro, ERRATA item 1).

    Parameters
    ----------
    kind : {'rose', 'step', 'regulation', 'path'}
        Rose curve r(theta) = r cos(n/d theta); constant target (x, y); the origin; or a drawn
        closed path from ``file`` traced once per ``period``.
    file : str or None
        ``path``: CSV with columns x, y [m] (and optionally t [s] within one period; else
        constant speed), relative to the working directory; fitted by a periodic spline and
        turned into a truncated Fourier series (:mod:`ballplate_cli.setpoints.path`).
    curve : {'quadrifolium', 'durer_folium', 'trifolium', 'circle', 'limacon_trisectrix'} or None
        A named rose, an alias for its (n, d) (:data:`ROSE_CURVES`); giving n or d that differ
        from the curve's is an error.
    n, d : int
        Rose-curve selectors (quadrifolium: n = 2, d = 1).
    r : float
        Rose-curve radius [m]: the largest distance of the desired path from the plate centre
        (the path starts at (r, 0), so r is also its largest |x|).
    period : float
        T_r, the time to trace the whole closed curve once [s].
    x, y : float
        Step target x_s, y_s [m] (used only when ``kind`` is ``'step'``).
    """

    kind: SetpointKind = "rose"
    curve: CurveName | None = None
    n: PosInt = 2
    d: PosInt = 1
    r: PosFloat = 0.15
    period: PosFloat = 6.0
    x: FiniteFloat = 0.0
    y: FiniteFloat = 0.0
    file: str | None = None

    @model_validator(mode="before")
    @classmethod
    def _curve_alias(cls, data: Any) -> Any:
        """Replace a known ``curve`` name by its n and d (an unknown name fails on ``curve``)."""
        if not isinstance(data, Mapping) or data.get("curve") not in ROSE_CURVES:
            return data
        name = data["curve"]
        values = dict(zip(("n", "d"), ROSE_CURVES[name]))
        for key, value in values.items():
            given = data.get(key)
            if given is not None and given != value:
                raise _fail(f"{_num(given)} conflicts with curve: {name} (n = {values['n']}, "
                            f"d = {values['d']}); give either curve or n and d", key)
        return {**data, **values}
