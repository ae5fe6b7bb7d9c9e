"""The closed loop's slots: one calling convention each, written down once.

The compiled loop (:mod:`ballplate_cli.loop.kernel`) names no component. It receives one
compiled function per slot as a first-class function argument, typed by the slot's signature
below, so the loop compiles once per machine whatever fills its slots, and each component
compiles once however many combinations it appears in (:mod:`ballplate_cli.loop.assemble`).

All arrays are one-dimensional, C-contiguous float64; nothing allocates in the hot path.

========================  ============================================  ===========================
slot                      call                                          does
========================  ============================================  ===========================
``plant``                 ``plant(x, u, pp, dx)``                       dx[0:8] = ds/dt of the plant
                                                                        state x[0:8] under axle
                                                                        torques u
``controller``            ``control(t, z, ref, cp, u, aux, ws, dz)``    commanded torques u[0:2],
                                                                        record aux[0:6], then the
                                                                        controller states' rates
                                                                        dz[8:10] (the module's
                                                                        ``law`` and ``state_rate``,
                                                                        :mod:`ballplate_cli.control.base`)
``actuator``              ``actuate(u_cmd, x, ap, u)``                  applied torques u from the
                                                                        command u_cmd[0:2] (a
                                                                        sampled loop's u_cmd[8:10]:
                                                                        the rates estimated at the
                                                                        last sample)
``sensor``                ``measure(k, t, x, snp, sns, y)``             measurement y[0:8] of sample
                                                                        k; ``sns`` its state
``estimator``             ``estimate(k, y, u_prev, ep, xe, xhat)``      estimate xhat[0:8] after
                                                                        sample k (k = 0 initializes)
``disturbance``           ``disturbance_torque(t, dp, u)``              adds disturbance torques to u
                                                                        (not called while the slot
                                                                        holds :data:`NO_DISTURBANCE`)
``event``                 ``apply_event(i, evd, z)``                    applies event i to the state
``contact``               ``contact(z, lim) -> int``                    0 nothing, 1 state changed
                                                                        (bounce, angle stop), 2 off
                                                                        the plate
========================  ============================================  ===========================
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numba import types

_A = types.float64[::1]
_F = types.float64
_I = types.int64


@dataclass(frozen=True)
class SlotSpec:
    """One slot of the loop: its argument names and its numba signature."""

    name: str
    args: tuple[str, ...]
    signature: object


#: The slots in the order the loop receives them.
SLOTS: tuple[SlotSpec, ...] = (
    SlotSpec("plant", ("x", "u", "pp", "dx"), types.void(_A, _A, _A, _A)),
    SlotSpec("controller", ("t", "z", "ref", "cp", "u", "aux", "ws", "dz"),
             types.void(_F, _A, _A, _A, _A, _A, _A, _A)),
    SlotSpec("actuator", ("u_cmd", "x", "ap", "u"), types.void(_A, _A, _A, _A)),
    SlotSpec("sensor", ("k", "t", "x", "snp", "sns", "y"), types.void(_I, _F, _A, _A, _A, _A)),
    SlotSpec("estimator", ("k", "y", "u_prev", "ep", "xe", "xhat"), types.void(_I, _A, _A, _A, _A, _A)),
    SlotSpec("disturbance", ("t", "dp", "u"), types.void(_F, _A, _A)),
    SlotSpec("event", ("i", "evd", "z"), types.void(_I, _A, _A)),
    SlotSpec("contact", ("z", "lim"), _I(_A, _A)),
)
SLOT_BY_NAME = {s.name: s for s in SLOTS}
#: The controller module's two compiled functions, which its slot calls in turn.
CONTROLLER_FUNCTIONS = ("law", "state_rate")
#: The disturbance slot's default: nothing to add (the loop then skips the slot's call).
NO_DISTURBANCE = "ballplate_cli.loop.components:no_disturbance"


@dataclass(frozen=True)
class Slots:
    """The components of one closed loop, each ``"module:function"`` (controller: a module
    defining ``law`` and ``state_rate``, see :mod:`ballplate_cli.control.base`)."""

    plant: str = "ballplate_cli.model.plant:thesis_plant"
    controller: str = "ballplate_cli.control.feedforward"
    sensor: str = "ballplate_cli.loop.components:measure_ideal"
    estimator: str = "ballplate_cli.loop.components:estimate_none"
    actuator: str = "ballplate_cli.loop.components:saturate"
    disturbance: str = NO_DISTURBANCE
    event: str = "ballplate_cli.loop.components:apply_no_event"
    contact: str = "ballplate_cli.loop.components:edge_stop"

    def components(self) -> dict[str, tuple[str, str]]:
        """Slot name -> (module, function), in the order of :data:`SLOTS`; the controller's
        function is ``"law,state_rate"`` (:data:`CONTROLLER_FUNCTIONS`)."""
        chosen = {}
        for f in fields(self):
            spec = getattr(self, f.name)
            if f.name == "controller":
                chosen["controller"] = (spec, ",".join(CONTROLLER_FUNCTIONS))
                continue
            mod, sep, fn = spec.partition(":")
            if not sep or not fn:
                raise ValueError(f"slot {f.name}: expected 'module:function', got {spec!r}")
            chosen[f.name] = (mod, fn)
        return {s.name: chosen[s.name] for s in SLOTS}


# Layout of the recovery vector ``rec`` (:attr:`LoopInputs.rec`): the law's settings, then its
# state, which the loop updates in its own copy.
REC_MODE = 0          #: recovery law (0 none, 1 resmooth)
REC_THRESHOLD = 1     #: tracking error above its running mean that triggers it [m]
REC_TAU = 2           #: time constant of the re-smoothing [s]
REC_ACTIVE = 3        #: 1 while a re-smoothing offset decays
REC_T = 4             #: time of the last re-smoothing [s]
REC_ARMED = 5         #: 1 when a new recovery may trigger
REC_DELTA = 6         #: 12 offsets of the setpoint components at REC_T (6..17)
REC_WINDOW = 18       #: time constant of the error's running mean [s]
REC_MEAN = 19         #: the running mean of the tracking error [m]
REC_MEAN_T = 20       #: its time [s]
REC_HORIZON = 21      #: look-ahead of the velocity error in the tracking error [s]
REC_SIZE = 22


class LoopInputs(NamedTuple):
    """The loop's data besides its slot functions: every entry point of
    :mod:`ballplate_cli.loop.kernel` takes these, in this order, after the initial state.

    All are one-dimensional C-contiguous float64 arrays; each component reads its own vector.
    """

    #: the packed setpoint (:mod:`ballplate_cli.setpoints.compiled`)
    sp: np.ndarray
    #: the plant slot's parameters (:func:`ballplate_cli.model.plant.plant_vector`)
    pp: np.ndarray
    #: the controller's compiled parameters (``Design.cp``)
    cp: np.ndarray
    #: the actuator's parameters (ap[0] = torque_max for the ideal actuator)
    ap: np.ndarray
    #: the disturbance's parameters (the event data for torque pulses)
    dp: np.ndarray
    #: the sensor's parameters and its initial state
    snp: np.ndarray
    sns0: np.ndarray
    #: the estimator's parameters and its initial state
    ep: np.ndarray
    xe0: np.ndarray
    #: event times [s] (sorted) and their data, one flat row per event
    evt: np.ndarray
    evd: np.ndarray
    #: contact limits: [half-width [m], edge mode, restitution, angle limit [rad], angle restitution]
    lim: np.ndarray
    #: the recovery law's parameters and state (:meth:`ballplate_cli.loop.scenario.Scenario.recovery_vector`)
    rec: np.ndarray

    @classmethod
    def of(cls, **arrays) -> "LoopInputs":
        """From keyword arrays, made one-dimensional C-contiguous float64 (the slots' convention)."""
        return cls(**{k: np.ascontiguousarray(v, dtype=np.float64).reshape(-1) for k, v in arrays.items()})
