"""What every controller module provides, the inputs its design step receives, and its entry.

A controller is one module (in this package or any other) holding

* ``design(inputs: DesignInputs) -> Design``: Python-side, run once per simulation; turns the
  configuration into a flat float64 parameter vector ``Design.cp`` for the compiled law;
* ``law(t, z, ref, cp, u, aux, ws)``: compiled (numba ``njit(cache=True)``), called by the loop
  at every evaluation (continuous time) or sample (discrete time). ``z`` is the controller's view
  of the extended state: the plant state (1.2) in ``z[0:8]`` (true or estimated) and the
  controller's own states in ``z[8:10]``; ``ref`` the 12 setpoint components (axis i, component j
  at 6 i + j: pos, vel, acc, ang, ang_rate, torque_ff); it writes the commanded torques
  ``u[0:2]`` [N m] (before the actuator's saturation) and ``aux[0:6]`` = feed-forward (2),
  feedback (2) and sliding variables (2) for the record; ``ws`` is scratch (>= 16 floats);
* ``state_rate(t, z, ref, cp, dz)``: compiled; writes the controller states' derivatives
  ``dz[8:10]`` (forward-Euler increments per second for a sampled controller);
* optionally ``STATELESS_LAW = True``: the law's outputs depend on its arguments only (it
  keeps nothing in ``cp`` or ``ws`` that a later call reads). The loop then records each point
  from the evaluation that reached it instead of calling the law there again
  (:func:`law_is_stateless`); a law that keeps state (a warm-started solver, C code with its
  own memory) leaves it out and is called again at every recorded point, as before;

and one :class:`ControllerType` entry, registered in :mod:`.registry` (or from an installed
package through the ``ballplate.controllers`` entry points). The loop's source names no controller:
it is assembled with the chosen module's ``law`` and ``state_rate`` in its controller slot
(:mod:`ballplate_cli.loop.assemble`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.state import N_EXT  # noqa: F401 (re-exported: the layout of ``z`` above)


class DesignFailed(RuntimeError):
    """A controller's offline design could not be completed (e.g. the optimal-control solver
    gave up); ``str()`` is the reason. The runner records the run as ``solver_failed``."""


@dataclass(frozen=True)
class DesignInputs:
    """Everything a controller's design step may use (plain data, resolved from the config).

    ``params`` is the model the controller is designed on (``controller.model_params``; the
    simulated plant's parameters unless configured otherwise); ``gains`` holds ``Q``, ``R``,
    ``K1``, ``K2`` (None = default) and ``sliding`` the sliding-mode settings; ``setpoint`` is the
    :class:`~ballplate_cli.setpoints.setpoint.Setpoint` and ``setpoint_spec`` its config values;
    ``settings`` is the controller's own config section (its entry's ``Settings``: an instance
    of the section's model, a dict, or None when the controller declares none).
    """

    params: PlantParameters
    axle_order: str = "beta_outer"
    gains: dict = field(default_factory=dict)
    sliding: dict = field(default_factory=dict)
    sample_rate: float | None = None
    setpoint: object | None = None
    setpoint_spec: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    settings: Any = None


@dataclass(frozen=True)
class Design:
    """A controller's compiled parameters ``cp`` plus what outputs report about the design.

    ``K1``, ``K2`` are the per-axis gain rows for linear-gain controllers (zeros otherwise) and
    ``source`` says where they came from (``lqr``, ``explicit``, ``none``).
    """

    cp: np.ndarray
    K1: np.ndarray = field(default_factory=lambda: np.zeros(5))
    K2: np.ndarray = field(default_factory=lambda: np.zeros(5))
    source: str = "none"
    info: dict = field(default_factory=dict)

    def matrix(self) -> np.ndarray:
        return np.vstack([self.K1, self.K2])


@dataclass(frozen=True)
class Settings:
    """A controller's own section of the ``controller`` config, ``controller.<key>``.

    Parameters
    ----------
    key : str
        The section's name under ``controller`` (``sliding``, ``optimal``, ...).
    model : pydantic model class or None
        Its fields, types and defaults (a :class:`ballplate_cli.fieldtypes.Section`, so its
        messages read like every other field's); ``None`` = a free mapping (or null) that the
        controller's design checks itself.
    always : bool
        Whether the resolved config holds the section for every kind (the sliding-mode section
        does, so existing run ids stay the same); otherwise only when it is given.
    effective : callable or None
        ``effective(section) -> dict``: the section's settings that take effect in a run of this
        controller, added to ``summary.json``'s ``settings`` (e.g. the sliding-mode measurement).
    reads_geometry : callable or None
        ``reads_geometry(section) -> bool``: whether the controller uses the coupled plate
        geometry (and so ``plant.axle_order``) even on a decoupled or linear plant.
    """

    key: str
    model: type | None = None
    always: bool = False
    effective: Callable[[Any], dict] | None = None
    reads_geometry: Callable[[Any], bool] | None = None


@dataclass(frozen=True)
class GainRows:
    """What ``ballplate model`` and its Bode plot show of a controller with one linear gain row
    per axis.

    Parameters
    ----------
    gains : callable
        ``gains(params, Q=, R=, K1=, K2=, axle_order=)`` ->
        :class:`~ballplate_cli.control.labelled.ControllerGains` (labelled rows K1, K2 and the
        closed-loop poles of each axis), from the ``controller.gains`` settings.
    law : str
        The law in words for the text form, e.g. ``"T = -K [components]"``.
    closed_loop : callable or None
        ``closed_loop(A, B, K, w) -> P/R`` of one axis (complex array), drawn in the Bode plot;
        ``None`` = not drawn there.
    """

    gains: Callable[..., Any]
    law: str = "T = K [components]"
    closed_loop: Callable[..., Any] | None = None


@dataclass(frozen=True)
class ControllerType:
    """A registry entry: the name users write in ``controller.kind`` and everything the rest of
    the package knows about that controller (no module outside ``control`` names a kind).

    Parameters
    ----------
    kind : str
        ``controller.kind`` value.
    module : str
        Importable module holding the compiled ``law`` and ``state_rate``.
    design : callable
        ``design(DesignInputs) -> Design``.
    default_tau : float
        Smoothing time constant (3.3) used when ``controller.tau`` is null [s].
    uses_angle_setpoint : bool
        Whether the law tracks the consistent angle setpoint (recorded as the angle setpoint).
    summary : str
        One line for ``--help`` texts and reports.
    label : str or None
        Display name in figures, legends and reports; ``None`` = the kind itself.
    color, marker : str or None
        Matplotlib colour and marker of its curves; ``None`` = the next of a shared palette,
        by the controller's place in the figure.
    short : str or None
        Name in tight spaces (the unstable band of a study figure); ``None`` = the kind.
    thesis : bool
        One of the thesis's controllers: its default gains and tau are the thesis's, and the
        thesis's claims (Chapter 4) are checked on its runs.
    settings : Settings or None
        Its own section of the ``controller`` config.
    uses_gains : bool
        Whether ``controller.gains`` (LQR weights Q, R or explicit rows K1, K2) apply to it;
        ``simulate`` warns about given gains otherwise, and explicit rows are an error.
    gain_rows : GainRows or None
        Its gain rows as ``ballplate model`` shows them (and its closed loop in the Bode plot);
        ``None`` = no gain rows, and ``model`` prints ``model_note``.
    model_note : str
        ``ballplate model``'s line for a controller without gain rows.
    torque_split : (str, str)
        Names of the two torque parts ``aux[0:2]`` and ``aux[2:4]`` in the time-series figure.
    sliding_variables : bool
        Whether ``aux[4:6]`` are sliding variables worth their own figure (``sliding.png``).
    warm_up : bool
        Whether ``warm_up`` may compile it with a tiny run (False when its design is itself
        expensive, e.g. an optimal-control solve; it then compiles on its first run).
    report_settings : tuple of (str, str, str)
        Rows of a study report's configuration table when it is among the study's controllers:
        (setting, dotted config field, default text).
    table_bytes : callable or None
        ``table_bytes(resolved_config) -> (bytes, settings)``: the memory its design's tables take
        for a run [bytes] and the ``field=value`` settings that size them, which the resource
        guard adds to the run's estimate (:mod:`ballplate_cli.sweep_engine.guard`); None = small.
    recovery_laws : tuple of (str, str)
        (``controller.recovery`` asked for, the law it runs) for each value it accepts
        (:data:`ballplate_cli.control.recovery.RECOVERY_LAWS`); default: ``none`` and the loop's ``resmooth``. A controller
        that tracks its own plan instead of the setpoint maps ``resmooth`` to its own law.
    """

    kind: str
    module: str
    design: Callable[[DesignInputs], Design]
    default_tau: float = 1.0
    uses_angle_setpoint: bool = False
    summary: str = ""
    label: str | None = None
    color: str | None = None
    marker: str | None = None
    short: str | None = None
    thesis: bool = False
    settings: Settings | None = None
    uses_gains: bool = True
    gain_rows: GainRows | None = None
    model_note: str = "no gain rows"
    torque_split: tuple[str, str] = ("feed-forward", "feedback")
    sliding_variables: bool = False
    warm_up: bool = True
    report_settings: tuple[tuple[str, str, str], ...] = ()
    recovery_laws: tuple[tuple[str, str], ...] = (("none", "none"), ("resmooth", "resmooth"))
    table_bytes: Callable[[Any], tuple[float, tuple[str, ...]]] | None = None

    def recovery_law(self, requested: str) -> str:
        """The recovery law this controller runs for ``controller.recovery: requested``;
        ValueError naming the values it accepts otherwise."""
        laws = dict(self.recovery_laws)
        if requested not in laws:
            raise ValueError(f"controller.recovery: {requested!r} is not available for "
                             f"controller.kind {self.kind}; allowed: {', '.join(laws)}")
        return laws[requested]

    @property
    def display_label(self) -> str:
        """``label``, or the kind itself."""
        return self.label or self.kind

    @property
    def has_style(self) -> bool:
        """Whether it has its own colour and marker (else it takes the shared palette's)."""
        return self.color is not None and self.marker is not None


def law_is_stateless(module: str) -> bool:
    """Whether controller module ``module`` declares its law stateless (``STATELESS_LAW``,
    see the module docstring); False when it does not say."""
    import importlib

    return getattr(importlib.import_module(module), "STATELESS_LAW", False) is True


@njit(cache=True, inline="always")
def position_error_integral(t, z, ref, cp, dz):
    """Controller states = integrals of the position errors, d/dt int e_p = p_s - p (3.4)."""
    dz[8] = ref[0] - z[0]
    dz[9] = ref[6] - z[4]
