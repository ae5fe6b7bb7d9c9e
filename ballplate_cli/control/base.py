"""What every controller module provides, and the inputs its design step receives.

A controller is one module in this package holding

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

and one :class:`ControllerType` entry in :mod:`.registry`. The loop's source names no controller:
it is assembled with the chosen module's ``law`` and ``state_rate`` in its controller slot
(:mod:`ballplate_cli.loop.assemble`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ballplate_cli.model.params import PlantParameters

#: Length of the loop's extended state: plant (8) + controller states (2).
N_EXT = 10


@dataclass(frozen=True)
class DesignInputs:
    """Everything a controller's design step may use (plain data, resolved from the config).

    ``params`` is the model the controller is designed on (``controller.model_params``; the
    simulated plant's parameters unless configured otherwise); ``gains`` holds ``Q``, ``R``,
    ``K1``, ``K2`` (None = default) and ``sliding`` the sliding-mode settings; ``setpoint`` is the
    :class:`~ballplate_cli.setpoints.setpoint.Setpoint` and ``setpoint_spec`` its config values.
    """

    params: PlantParameters
    axle_order: str = "beta_outer"
    gains: dict = field(default_factory=dict)
    sliding: dict = field(default_factory=dict)
    sample_rate: float | None = None
    setpoint: object | None = None
    setpoint_spec: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)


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
class ControllerType:
    """A registry entry: the name users write in ``controller.kind`` and where its parts live.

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
    """

    kind: str
    module: str
    design: Callable[[DesignInputs], Design]
    default_tau: float = 1.0
    uses_angle_setpoint: bool = False
    summary: str = ""


@njit(cache=True, inline="always")
def position_error_integral(t, z, ref, cp, dz):
    """Controller states = integrals of the position errors, d/dt int e_p = p_s - p (3.4)."""
    dz[8] = ref[0] - z[0]
    dz[9] = ref[6] - z[4]
