"""Shared field types, thesis constants and the base class of every configuration section."""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator

from ballplate_cli.config.errors import _fail, _num, _suggest
from ballplate_cli.fieldtypes import (  # noqa: F401 (re-exported: the config sections' vocabulary)
    FiniteFloat,
    NonNegFloat,
    PosFloat,
    PosInt,
    Section,
    _choice,
)
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.state import STATE_NAMES  # noqa: F401 (re-exported by ballplate_cli.config)

#: Default initial state (Chapter 3 intro): ball at rest at x0 = y0 = 0.075 m, plate level.
DEFAULT_INITIAL_STATE = {"x": 0.075, "y": 0.075}

#: Diagonal of the LQR state weight Q (3.14), shared by the integral (3.1.2) and feed-forward
#: (3.3.2) controllers. A tuning choice of the thesis, not a derived constant.
THESIS_Q_DIAG = (2.5e7, 1.0e8, 1.0e6, 0.5836, 0.1111)

#: LQR input weight R (3.15) [1/(N m)^2 relative to Q].
THESIS_R = 93.8262

#: Default duration of a rose-curve run, in setpoint periods T_r.
DEFAULT_ROSE_PERIODS = 4

#: Default duration of a step or regulation run [s].
DEFAULT_FIXED_DURATION = 20.0

#: Dotted config fields that only say what a run is called and where its files go, not what is
#: simulated. They are never a sweep axis or a grouping column of a table: two runs that differ
#: only here are the same experiment (every run of a study has its own ``name`` and so its own
#: default ``output.dir``).
LABEL_FIELDS = ("name", "output.dir")


def is_label_field(dotted: str) -> bool:
    """True for a dotted field of :data:`LABEL_FIELDS` (a run's name or folder, not an axis)."""
    return str(dotted) in LABEL_FIELDS


#: Names of the :class:`~ballplate_cli.model.params.PlantParameters` fields (the ``plant.params`` keys).
PLANT_PARAM_NAMES = tuple(f.name for f in dataclasses.fields(PlantParameters))


PlantModel = _choice(Literal["coupled", "decoupled", "linear"])
AxleOrder = _choice(Literal["beta_outer", "gamma_outer"])
def _controller_kind(v: Any) -> Any:
    """``controller.kind``: any kind in the controller registry (:mod:`ballplate_cli.control.registry`)."""
    from ballplate_cli.control import registry

    allowed = registry.kinds()  # loads the plugins first
    if not isinstance(v, str) or v not in allowed:
        raise _fail(f"unknown value {_num(v)}; allowed: {', '.join(allowed)}" + _suggest(v, allowed)
                    + registry.plugin_errors_text())
    return v


ControllerKind = Annotated[str, BeforeValidator(_controller_kind)]
Smoothing = _choice(Literal["componentwise", "consistent", "none"])
SetpointKind = _choice(Literal["rose", "step", "regulation", "path"])
Method = _choice(Literal["rk4", "rk2", "euler", "dopri5"])
Reference = _choice(Literal["desired", "smoothed"])

def _as_number(v: Any, what: str = "a finite number") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"must be {what}, got {_num(v)}")
    return float(v)


#: Base of every config model (unknown fields are errors, ``null`` means all defaults).
_Section = Section


def _number_list(v) -> list[float]:
    """Each entry of ``v`` as a float; a bad entry is reported at its index."""
    out = []
    for i, e in enumerate(v):
        try:
            out.append(_as_number(e))
        except ValueError as exc:
            raise _fail(str(exc), f"[{i}]") from None
    return out


def __getattr__(name: str) -> Any:
    """Views of the controller registry, read when asked for (importing the config does not
    load the controllers): ``THESIS_TAU``, the smoothing time constant tau of (3.3) of each of
    the thesis's controllers [s] (each entry's ``default_tau``: 1 s, 2 s for sliding mode), and
    ``LINEAR_GAIN_KINDS``, the kinds with one linear gain row per axis (K1, K2)."""
    if name in ("THESIS_TAU", "LINEAR_GAIN_KINDS"):
        from ballplate_cli.control import registry

        if name == "THESIS_TAU":
            return {e.kind: e.default_tau for e in registry.entries() if e.thesis}
        return registry.linear_gain_kinds()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
