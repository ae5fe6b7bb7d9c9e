"""``controller.kind: optimal_tracking``: the stored optimal reference plus LQR feedback, online.

Offline (:func:`design`, once per run, cached on disk): the periodic reference that tracks the
rose as well as the torque limit allows on the coupled model (:mod:`.solver`), and a planned
transition from the initial state onto it (:mod:`.transition`; when that fails, the orbit
blended from the initial state like (3.3)). Online (:func:`law`, compiled, in the loop's
controller slot):

    T_i = u_ref,i(t) + K_i [int e_p, e_p, e_p_dot, e_th, e_th_dot],   e = x_ref(t) - x,

with the thesis's feed-forward LQR rows K_i ((3.39)-(3.40), (3.53)-(3.54)) and
d/dt int e_p = p_ref - p; the actuator saturates the command. A solver failure raises
:class:`DesignFailed`, which the runner records as the run status ``solver_failed`` with
IPOPT's message.

``cp`` layout: [offset of the orbit table, offset of the transition table, transition length,
tau, K1 (5), K2 (5), x0 (8), orbit table, transition table] (tables: :func:`.table.reference_table`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballplate_cli.control.base import Design, DesignFailed, DesignInputs
from ballplate_cli.control.lqr import design_gains
from ballplate_cli.control.optimal_tracking.design import TrackingDesign
from ballplate_cli.control.optimal_tracking.reference_loop import reference_signal
from ballplate_cli.control.optimal_tracking.solver import solve_reference
from ballplate_cli.control.optimal_tracking.table import reference_table
from ballplate_cli.control.optimal_tracking.transition import solve_transition

#: Design options (``controller.optimal``) and their defaults for the online controller.
#: 100 collocation intervals: the reference obeys the coupled dynamics to ~1e-7 m, 2.5x faster
#: to solve than 200.
DEFAULTS = {"model": None, "margin": 0.1, "n_intervals": 100, "torque_rate_weight": 1e-9, "tol": 1e-9,
            "max_iter": 1000, "transition": "planned"}
_HEAD = 22


def design(inputs: DesignInputs) -> Design:
    spec = inputs.setpoint_spec
    if spec.get("kind") != "rose":
        raise ValueError(f"controller.kind optimal_tracking needs a rose setpoint, got setpoint.kind "
                         f"{spec.get('kind')!r}")
    opts = {**DEFAULTS, **{k: v for k, v in (inputs.extra.get("optimal") or {}).items() if v is not None}}
    unknown = sorted(set(opts) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"controller.optimal: unknown option {unknown[0]!r}; allowed: {', '.join(DEFAULTS)}")
    model = opts["model"] or ("linear" if inputs.extra.get("plant_model") == "linear" else "coupled")
    td = TrackingDesign(n=int(spec["n"]), d=int(spec["d"]), r=float(spec["r"]), period=float(spec["period"]),
                        params=inputs.params, axle_order=inputs.axle_order, model=model,
                        margin=float(opts["margin"]), n_intervals=int(opts["n_intervals"]),
                        torque_rate_weight=float(opts["torque_rate_weight"]), tol=float(opts["tol"]),
                        max_iter=int(opts["max_iter"]))
    orbit = solve_reference(td)
    if not orbit.ok:
        raise DesignFailed(f"optimal reference: {orbit.message}")
    x0 = np.asarray(inputs.extra.get("x0", np.zeros(8)), dtype=float)
    table = reference_table(orbit)
    tr_table = np.zeros(0)
    transition = "blend"
    if opts["transition"] == "planned":
        tr = solve_transition(td, orbit, x0)
        if tr.ok:
            tr_table = reference_table(tr)
            transition = "planned"
    elif opts["transition"] != "blend":
        raise ValueError(f"controller.optimal.transition: unknown value {opts['transition']!r}; "
                         "allowed: planned, blend")
    g = inputs.gains
    gains = design_gains("feedforward", inputs.params, Q=g.get("Q"), R=g.get("R"), K1=g.get("K1"),
                         K2=g.get("K2"), axle_order=inputs.axle_order)
    tau = float(inputs.extra.get("tau", 1.0))
    head = np.concatenate([[_HEAD, _HEAD + table.size, tr_table.size, tau], gains.K1, gains.K2, x0])
    cp = np.concatenate([head, table, tr_table]).astype(np.float64)
    info = {"model": model, "transition": transition, "n_intervals": td.n_intervals, "margin": td.margin,
            "objective": float(getattr(orbit, "objective", np.nan)), "solve_time": float(getattr(orbit, "solve_time", 0.0))}
    return Design(cp=cp, K1=gains.K1, K2=gains.K2, source=gains.source, info=info)


@njit(cache=True)
def _reference(t, cp, ws):
    """Reference state into ws[0:8], torque into ws[8:10]."""
    o_orb = int(cp[0])
    o_tr = int(cp[1])
    n_tr = int(cp[2])
    reference_signal(t, cp[o_orb:o_tr], cp[o_tr:o_tr + n_tr], cp[3], cp[14:22], ws[0:8], ws[8:10])


#: The law keeps no state between calls (:func:`ballplate_cli.control.base.law_is_stateless`).
STATELESS_LAW = True


@njit(cache=True)
def law(t, z, ref, cp, u, aux, ws):
    """u = u_ref(t) + K e (module docstring); aux = [u_ref (2), K e (2), 0, 0]."""
    _reference(t, cp, ws)
    for i in range(2):
        k = 4 + 5 * i
        v = cp[k] * z[8 + i]
        for j in range(4):
            v += cp[k + 1 + j] * (ws[4 * i + j] - z[4 * i + j])
        u[i] = ws[8 + i] + v
        aux[i] = ws[8 + i]
        aux[2 + i] = v
        aux[4 + i] = 0.0


@njit(cache=True)
def state_rate(t, z, ref, cp, dz):
    """d/dt int e_p = p_ref(t) - p on both axes.

    Not :func:`ballplate_cli.control.base.position_error_integral`: that one integrates the
    error to the setpoint ``ref``, this one to the stored optimal reference p_ref (which leaves
    the setpoint where the torque limit is active).
    """
    ws = np.empty(10)
    _reference(t, cp, ws)
    dz[8] = ws[0] - z[0]
    dz[9] = ws[4] - z[4]
