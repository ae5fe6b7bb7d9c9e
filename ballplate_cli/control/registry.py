"""``controller.kind`` -> everything about that controller (one :class:`ControllerType` each).

Adding a controller is one module (see :mod:`.base` for what it provides) plus one
:class:`ControllerType` entry: registered here for the package's own, by :func:`register` from
user code before the config is loaded, or from an installed package through the
``ballplate.controllers`` entry-point group (:func:`load_plugins`, run on the first look-up).
The entry is the one place that knows the controller's settings section, which generic
settings apply to it, its label, colour and short name, and what ``ballplate model`` shows;
the rest of the package reads it (``kinds()``, ``entries()``, ``get(kind)``) and names no kind.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

from ballplate_cli.control import feedforward, integral, sliding_mode
from ballplate_cli.control.base import ControllerType, GainRows, Settings
from ballplate_cli.control.frequency import closed_loop_response
from ballplate_cli.control.orbit_mpc import settings as orbit_mpc_settings
from ballplate_cli.control.orbit_mpc.settings import MpcSettings

#: Entry-point group of controller plugins: each entry point loads a :class:`ControllerType`
#: (or a callable returning one, or a list of them).
PLUGIN_GROUP = "ballplate.controllers"

_REGISTRY: dict[str, ControllerType] = {}
_PLUGINS_LOADED = False
#: Entry-point name -> one-line reason, for each plugin that could not be loaded.
_PLUGIN_ERRORS: dict[str, str] = {}


def register(entry: ControllerType, *, replace: bool = False) -> ControllerType:
    """Add a controller; ``replace`` allows redefining an existing kind (tests, notebooks)."""
    if not isinstance(entry, ControllerType):
        raise TypeError(f"expected a ControllerType, got {type(entry).__name__}")
    if entry.kind in _REGISTRY and not replace:
        raise ValueError(f"controller kind {entry.kind!r} is already registered")
    _REGISTRY[entry.kind] = entry
    return entry


def unregister(kind: str) -> None:
    _REGISTRY.pop(kind, None)


def get(kind: str) -> ControllerType:
    """The registry entry for ``kind``; ValueError naming the allowed kinds otherwise."""
    load_plugins()
    try:
        return _REGISTRY[kind]
    except KeyError:
        raise ValueError(f"unknown controller kind {kind!r}; allowed: {', '.join(_REGISTRY)}"
                         + plugin_errors_text()) from None


def kinds() -> tuple[str, ...]:
    """Registered kinds, in registration order (the thesis's first, then plugins)."""
    load_plugins()
    return tuple(_REGISTRY)


def entries() -> tuple[ControllerType, ...]:
    """Registered entries, in registration order."""
    load_plugins()
    return tuple(_REGISTRY.values())


def thesis_kinds() -> tuple[str, ...]:
    """The thesis's controllers (their gains, tau and Chapter 4 claims are the thesis's)."""
    return tuple(e.kind for e in entries() if e.thesis)


def linear_gain_kinds() -> tuple[str, ...]:
    """Kinds with one linear gain row per axis (shown by ``ballplate model``)."""
    return tuple(e.kind for e in entries() if e.gain_rows is not None)


def settings_sections() -> dict[str, tuple[Settings, str]]:
    """``controller.<key>`` -> (its :class:`Settings`, the kind owning it), registration order."""
    return {e.settings.key: (e.settings, e.kind) for e in entries() if e.settings is not None}


def find(kind: str) -> ControllerType | None:
    """The registry entry for ``kind``, or None (for outputs that also show unknown kinds)."""
    load_plugins()
    return _REGISTRY.get(str(kind))


def label(kind: str) -> str:
    """Display name of ``kind`` (the kind itself when it has none or is not registered)."""
    entry = find(kind)
    return entry.display_label if entry is not None else str(kind)


# --------------------------------------------------------------------------------------------
# plugins
# --------------------------------------------------------------------------------------------


def _entry_points():
    from importlib.metadata import entry_points

    return entry_points(group=PLUGIN_GROUP)


def _report(line: str) -> None:
    """Where a plugin's load failure is told (one line on stderr; replaceable in tests)."""
    print(line, file=sys.stderr)


def load_plugins(*, report: Callable[[str], None] | None = None) -> dict[str, str]:
    """Register the controllers of the ``ballplate.controllers`` entry points, once per process.

    Each entry point may load a :class:`ControllerType`, a callable returning one, or a list or
    tuple of them. A plugin that cannot be loaded (import error, wrong object, a kind that is
    already registered) is skipped: one line naming it goes to stderr, the other controllers
    and commands are unaffected, and a config naming one of its kinds fails with the usual
    unknown-kind error, which repeats the reason. Returns entry-point name -> reason for the
    plugins that failed.
    """
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED:
        return dict(_PLUGIN_ERRORS)
    _PLUGINS_LOADED = True  # first, so a plugin that looks kinds up while loading does not recurse
    tell = report or _report
    try:
        eps = list(_entry_points())
    except Exception as exc:  # a broken metadata directory on sys.path
        eps = []
        _PLUGIN_ERRORS["<entry points>"] = f"{type(exc).__name__}: {exc}"
        tell(f"ballplate: controller plugins not loaded: {_PLUGIN_ERRORS['<entry points>']}")
    for ep in sorted(eps, key=lambda e: e.name):
        try:
            found = ep.load()
            if callable(found) and not isinstance(found, ControllerType):
                found = found()
            items = list(found) if isinstance(found, (list, tuple)) else [found]
            for item in items:
                if not isinstance(item, ControllerType):
                    raise TypeError(f"{ep.value} gives {type(item).__name__}, not a ControllerType")
                if item.kind in _REGISTRY:
                    raise ValueError(f"controller kind {item.kind!r} is already registered")
            for item in items:
                register(item)
        except Exception as exc:
            reason = " ".join(f"{type(exc).__name__}: {exc}".split())
            _PLUGIN_ERRORS[ep.name] = reason
            tell(f"ballplate: controller plugin {ep.name!r} ({ep.value}) not loaded: {reason}")
    return dict(_PLUGIN_ERRORS)


def plugin_errors_text() -> str:
    """``"; controller plugin 'x' not loaded: ..."`` for each failed plugin (or ``""``)."""
    return "".join(f"; controller plugin {name!r} not loaded: {reason}"
                   for name, reason in _PLUGIN_ERRORS.items())


def reset_plugins() -> None:
    """Forget that plugins were loaded (tests); their kinds stay registered."""
    global _PLUGINS_LOADED
    _PLUGINS_LOADED = False
    _PLUGIN_ERRORS.clear()


# --------------------------------------------------------------------------------------------
# the package's controllers
# --------------------------------------------------------------------------------------------

_LINEAR_WORDS = "T = T_hat + K [components]"
_NONLINEAR = "no gain rows (the sliding-mode law is nonlinear, Section 3.2)"


def _controller_gains(kind: str, *args, **kwargs):
    # imported on first use: the labelled tables need pandas, which a run does not
    from ballplate_cli.control.labelled import controller_gains

    return controller_gains(kind, *args, **kwargs)


def _rows(kind: str, law: str, bode: bool = True) -> GainRows:
    return GainRows(functools.partial(_controller_gains, kind), law,
                    functools.partial(closed_loop_response, kind) if bode else None)


_SLIDING_REPORT = (("sliding-mode output measurement", "controller.sliding.measurement", "global"),
                   ("sliding-mode boundary layer BL_size [m/s]", "controller.sliding.bl_size",
                    "0.001"))

register(ControllerType(
    "integral", "ballplate_cli.control.integral", integral.design, default_tau=1.0,
    summary="FSFB with integral action (Section 3.1)", label="FSFB with integral action",
    color="tab:blue", marker="o", short="integral", thesis=True,
    gain_rows=_rows("integral", "T = -K [components]")))
register(ControllerType(
    "sliding_mode", "ballplate_cli.control.sliding_mode", sliding_mode.design, default_tau=2.0,
    summary="SISO sliding mode (Section 3.2)", label="SISO sliding mode", color="tab:green",
    marker="s", short="sliding", thesis=True, settings=sliding_mode.SETTINGS, uses_gains=False,
    model_note=_NONLINEAR, torque_split=("nullifying", "switching"), sliding_variables=True,
    report_settings=_SLIDING_REPORT))
register(ControllerType(
    "feedforward", "ballplate_cli.control.feedforward", feedforward.design, default_tau=1.0,
    uses_angle_setpoint=True, summary="FSFB with feed-forward (Section 3.3)",
    label="FSFB with feed forward", color="tab:purple", marker="^", short="feed-fwd", thesis=True,
    gain_rows=_rows("feedforward", _LINEAR_WORDS)))
register(ControllerType(
    "feedforward_off", "ballplate_cli.control.feedforward", feedforward.design_off, default_tau=1.0,
    uses_angle_setpoint=True, summary="FSFB with the feed-forward torque off (Section 3.3.3)",
    thesis=True, gain_rows=_rows("feedforward_off", _LINEAR_WORDS)))


def _optimal_design(inputs):
    # imported on first use: CasADi is a heavy import that only this controller needs
    from ballplate_cli.control.optimal_tracking import controller

    return controller.design(inputs)


register(ControllerType(
    "optimal_tracking", "ballplate_cli.control.optimal_tracking.controller", _optimal_design,
    default_tau=1.0, summary="torque-aware optimal periodic reference + LQR feedback (beyond the thesis)",
    # design options: a free mapping its design checks (controller.optimal_tracking.controller.DEFAULTS)
    settings=Settings("optimal"), model_note=_NONLINEAR, warm_up=False))


def _orbit_mpc_design(inputs):
    # imported on first use, like optimal_tracking (CasADi)
    from ballplate_cli.control.orbit_mpc import controller

    return controller.design(inputs)


register(ControllerType(
    "orbit_mpc", "ballplate_cli.control.orbit_mpc.controller", _orbit_mpc_design,
    default_tau=1.0,
    summary="periodic orbit near the torque limit + time-varying MPC with |T| <= T_max (beyond the thesis)",
    label="orbit MPC", color="tab:red", marker="D", short="MPC",
    settings=Settings("mpc", MpcSettings), uses_gains=False, model_note=_NONLINEAR,
    warm_up=False,
    # it tracks its own plan, so the setpoint's re-smoothing would do nothing: it re-plans instead
    recovery_laws=(("none", "none"), ("resmooth", "replan"), ("replan", "replan")),
    table_bytes=orbit_mpc_settings.table_bytes))
