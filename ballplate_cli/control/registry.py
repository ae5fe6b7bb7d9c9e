"""``controller.kind`` -> the module holding that controller (one entry per controller).

Adding a controller is one new module in this package (see :mod:`.base` for what it provides)
plus one :func:`register` call here, or from user code before the config is loaded.
"""

from __future__ import annotations

from ballplate_cli.control import feedforward, integral, sliding_mode
from ballplate_cli.control.base import ControllerType

_REGISTRY: dict[str, ControllerType] = {}


def register(entry: ControllerType, *, replace: bool = False) -> ControllerType:
    """Add a controller; ``replace`` allows redefining an existing kind (tests, notebooks)."""
    if entry.kind in _REGISTRY and not replace:
        raise ValueError(f"controller kind {entry.kind!r} is already registered")
    _REGISTRY[entry.kind] = entry
    return entry


def unregister(kind: str) -> None:
    _REGISTRY.pop(kind, None)


def get(kind: str) -> ControllerType:
    """The registry entry for ``kind``; ValueError naming the allowed kinds otherwise."""
    try:
        return _REGISTRY[kind]
    except KeyError:
        raise ValueError(f"unknown controller kind {kind!r}; allowed: {', '.join(_REGISTRY)}") from None


def kinds() -> tuple[str, ...]:
    """Registered kinds, in registration order (the thesis's first)."""
    return tuple(_REGISTRY)


register(ControllerType(
    "integral", "ballplate_cli.control.integral", integral.design, default_tau=1.0,
    summary="FSFB with integral action (Section 3.1)"))
register(ControllerType(
    "sliding_mode", "ballplate_cli.control.sliding_mode", sliding_mode.design, default_tau=2.0,
    summary="SISO sliding mode (Section 3.2)"))
register(ControllerType(
    "feedforward", "ballplate_cli.control.feedforward", feedforward.design, default_tau=1.0,
    uses_angle_setpoint=True, summary="FSFB with feed-forward (Section 3.3)"))
register(ControllerType(
    "feedforward_off", "ballplate_cli.control.feedforward", feedforward.design_off, default_tau=1.0,
    uses_angle_setpoint=True, summary="FSFB with the feed-forward torque off (Section 3.3.3)"))
