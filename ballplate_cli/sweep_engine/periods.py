"""The one parser of setpoint periods, for ``sweep --periods`` and the ``periods`` of study files.

Accepted forms (all periods in seconds, every value finite and > 0):

* ``"start:stop"`` -- inclusive range with the default step of 0.25 s;
* ``"start:stop:step"`` -- inclusive range with an explicit step;
* ``"p1,p2,..."`` -- an explicit list (a single number is a one-element list);
* a number (``6``) or a sequence of numbers (a YAML list ``[5, 6]``) -- from study files or Python.

Ranges are computed in decimal arithmetic, ``start + k * step``, so ``"3:4:0.1"`` gives
exactly ``3.0, 3.1, ..., 4.0`` (no accumulated float error) and ``stop`` is included when it
lies on the grid. When it does not (``"3:4:0.3"``) the last value is the largest grid point
below ``stop``. :func:`parse_periods` keeps the given order and duplicates; a study sorts them
and drops duplicates (:func:`ballplate_cli.study.spec.study_from_dict`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from decimal import Decimal, InvalidOperation
from typing import Any

from ballplate_cli.sweep_engine.dotted import set_dotted

__all__ = ["DEFAULT_PERIOD_STEP", "MAX_RANGE_VALUES", "parse_periods", "with_period"]

#: Default step of a ``start:stop`` period range [s].
DEFAULT_PERIOD_STEP = "0.25"
#: Upper bound on the number of values a period range may expand to (catches typos).
MAX_RANGE_VALUES = 100_000


def _decimal(text: str, what: str, spec: Any) -> Decimal:
    token = text.strip()
    try:
        value = Decimal(token)
    except InvalidOperation:
        raise ValueError(
            f"invalid period spec {spec!r}: {what} {token!r} is not a number"
        ) from None
    if not value.is_finite():
        raise ValueError(f"invalid period spec {spec!r}: {what} {token!r} is not finite")
    return value


def _number(value: Any, spec: Any) -> float:
    """One period given as a number (or numeric string) in a list; finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"invalid period spec {spec!r}: {value!r} is not a number")
    if isinstance(value, str):
        return float(_decimal(value, "period", spec))
    f = float(value)
    if not math.isfinite(f):
        raise ValueError(f"invalid period spec {spec!r}: period {value!r} is not finite")
    return f


def _range(text: str, spec: Any) -> list[Decimal]:
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise ValueError(f"invalid period spec {spec!r}: expected start:stop or start:stop:step")
    start = _decimal(parts[0], "start", spec)
    stop = _decimal(parts[1], "stop", spec)
    step = _decimal(parts[2] if len(parts) == 3 else DEFAULT_PERIOD_STEP, "step", spec)
    if step <= 0:
        raise ValueError(f"invalid period spec {spec!r}: step must be > 0, got {parts[2]}")
    if stop < start:
        raise ValueError(
            f"invalid period spec {spec!r}: stop ({parts[1].strip()}) is less than "
            f"start ({parts[0].strip()})"
        )
    try:
        ratio = (stop - start) / step  # sized before anything is built (and // cannot fail)
        if ratio >= MAX_RANGE_VALUES:
            count = int(ratio) + 1 if ratio < 10**15 else f"about {float(ratio):.3g}"
            raise ValueError(
                f"invalid period spec {spec!r}: {count} values exceed the limit of "
                f"{MAX_RANGE_VALUES}; check the step"
            )
        n_steps = int((stop - start) // step)
        return [start + k * step for k in range(n_steps + 1)]
    except ArithmeticError:  # decimal.Overflow etc. for extreme exponents
        raise ValueError(f"invalid period spec {spec!r}: numbers out of range; use seconds "
                         "such as 3:10:0.25") from None


def parse_periods(spec: str | float | Sequence[float | str]) -> list[float]:
    """Parse a period specification (see the module docstring) into a list of periods [s].

    Parameters
    ----------
    spec : str, number or sequence
        ``"start:stop[:step]"``, ``"p1,p2,..."``, one number, or a list of numbers.

    Returns
    -------
    list of float
        Periods in the given order [s]. All are finite and > 0.

    Raises
    ------
    ValueError
        On empty specs, non-numbers, ``stop < start``, ``step <= 0``, non-positive or
        non-finite periods, or ranges longer than ``MAX_RANGE_VALUES``.
    """
    if isinstance(spec, bool) or spec is None:
        raise ValueError(
            f"invalid period spec {spec!r}: use start:stop[:step], a list like 3,3.5,4 or a number"
        )
    if isinstance(spec, (int, float)):
        values = [_number(spec, spec)]
    elif isinstance(spec, (list, tuple)):
        if not spec:
            raise ValueError("empty period spec; use start:stop[:step] or a list like 3,3.5,4")
        values = [_number(v, spec) for v in spec]
    elif isinstance(spec, str):
        text = spec.strip()
        if not text:
            raise ValueError("empty period spec; use start:stop[:step] or a list like 3,3.5,4")
        if ":" in text and "," in text:
            raise ValueError(
                f"invalid period spec {spec!r}: use either start:stop[:step] or a "
                "comma-separated list, not both"
            )
        if ":" in text:
            values = [float(v) for v in _range(text, spec)]
        else:
            items = text.split(",")
            if any(not item.strip() for item in items):
                raise ValueError(f"invalid period spec {spec!r}: empty list item")
            values = [float(_decimal(item, "period", spec)) for item in items]
    else:
        raise ValueError(
            f"invalid period spec: expected a string, list or number, got {type(spec).__name__}"
        )
    bad = [v for v in values if v <= 0]
    if bad:
        raise ValueError(f"invalid period spec {spec!r}: periods must be > 0, got {bad[0]:g}")
    return values


def with_period(cfg: Mapping, period: float) -> dict:
    """A copy of ``cfg`` at setpoint period T_r = ``period`` [s], its ``duration`` following the
    period (the default, 4 periods), as in the sweeps; ``cfg`` is not modified."""
    out = set_dotted(cfg, "setpoint.period", float(period))
    out["duration"] = None
    return out
