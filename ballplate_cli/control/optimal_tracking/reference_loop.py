"""From a config to the design, and a plain-Python closed loop around the optimal reference.

:func:`design_from_config` is the single place that maps a simulation config to the design
inputs of :class:`TrackingDesign`, so the compiled loop and any check agree on the cache key.

:func:`simulate_reference_loop` integrates the coupled plant (the numba right-hand side) with
SciPy under the law the compiled loop is meant to run,

    T_i = sat( u_ref,i(t) + K_i [int e_p, e_p, e_p_dot, e_th, e_th_dot] ),   e = ref - state,

with the thesis's feed-forward LQR rows K_i ((3.39)-(3.40), (3.53)-(3.54)) and d/dt int e_p =
x_ref - x. It is slow (Python right-hand side) and exists to validate the compiled
implementation and to measure what the controller can reach. The transition from the initial
state onto the periodic orbit is either planned offline (:mod:`.transition`, the better one) or
the orbit blended from the initial state with the thesis's componentwise smoothing (3.3)
(:func:`blended_reference`), the feedback doing the rest; with neither, the saturated LQR loses
the ball from the default initial state (0.075, 0.075) m even at T_r = 6 s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from ballplate_cli.control.lqr import design_gains
from ballplate_cli.control.optimal_tracking.design import OptimalReference, TrackingDesign
from ballplate_cli.control.optimal_tracking.table import reference_at, reference_table
from ballplate_cli.control.optimal_tracking.transition import transition_at
from ballplate_cli.model.plant import AXLE_CODES, WS_SIZE, coupled_rhs_ws

#: Design options a config may give (e.g. under a future ``controller.optimal`` section).
DESIGN_OPTIONS = ("model", "margin", "n_intervals", "torque_rate_weight", "tol", "max_iter")


def design_from_config(cfg, options: Mapping | None = None) -> TrackingDesign:
    """The :class:`TrackingDesign` of a validated ``SimulationConfig``.

    Curve and period from ``setpoint`` (must be a rose), plant parameters and axle order from
    ``plant``; ``options`` may set any of :data:`DESIGN_OPTIONS`. The design model defaults to
    ``linear`` for a linear plant and ``coupled`` otherwise (also for the decoupled plant).
    """
    sp = cfg.setpoint
    if sp.kind != "rose":
        raise ValueError(f"optimal_tracking needs a rose setpoint, got setpoint.kind {sp.kind!r}")
    opts = dict(options or {})
    bad = sorted(set(opts) - set(DESIGN_OPTIONS))
    if bad:
        raise ValueError(f"unknown optimal_tracking option {bad[0]!r}; allowed: {', '.join(DESIGN_OPTIONS)}")
    opts.setdefault("model", "linear" if cfg.plant.model == "linear" else "coupled")
    return TrackingDesign(n=int(sp.n), d=int(sp.d), r=float(sp.r), period=float(sp.period),
                          params=cfg.plant_parameters(), axle_order=cfg.plant.axle_order, **opts)


@njit(cache=True)
def blended_reference(t, cp, tau, x0, xr, ur):
    """The reference smoothed onto the orbit from the initial state ``x0`` like (3.3).

    Componentwise, as the thesis's feed-forward setpoint: r(t) (1 - e^{-t/tau}) + r0 e^{-t/tau}
    with r0 = x0 for the states and 0 for the torques; ``tau <= 0`` means no blending.
    """
    reference_at(t, cp, xr, ur)
    if tau > 0.0:
        w = math.exp(-t / tau)
        for j in range(8):
            xr[j] = xr[j] * (1.0 - w) + x0[j] * w
        for j in range(2):
            ur[j] = ur[j] * (1.0 - w)


@njit(cache=True)
def reference_signal(t, cp, cp_tr, tau, x0, xr, ur):
    """The transition table ``cp_tr`` then the orbit ``cp`` (when ``cp_tr`` is non-empty),
    else the orbit blended from ``x0`` (:func:`blended_reference`)."""
    if cp_tr.size > 0:
        transition_at(t, cp, cp_tr, xr, ur)
    else:
        blended_reference(t, cp, tau, x0, xr, ur)


@njit(cache=True)
def tracking_law(t, z, cp, cp_tr, K, tmax, tau, x0, u):
    """u = sat(u_ref(t) + K_i e_i) per axis (module docstring); z = [s(8), int e_x, int e_y]."""
    xr = np.empty(8)
    ur = np.empty(2)
    reference_signal(t, cp, cp_tr, tau, x0, xr, ur)
    for i in range(2):
        v = ur[i] + K[i, 0] * z[8 + i]
        for j in range(4):
            v += K[i, 1 + j] * (xr[4 * i + j] - z[4 * i + j])
        u[i] = min(max(v, -tmax), tmax)


@njit(cache=True)
def _closed_loop_rhs(t, z, cp, cp_tr, K, tmax, tau, x0, p, axle, out):
    u = np.empty(2)
    tracking_law(t, z, cp, cp_tr, K, tmax, tau, x0, u)
    ds = np.empty(8)
    coupled_rhs_ws(z[:8].copy(), u, p, axle, ds, np.empty(WS_SIZE))
    out[:8] = ds
    xr = np.empty(8)
    ur = np.empty(2)
    reference_signal(t, cp, cp_tr, tau, x0, xr, ur)
    out[8] = xr[0] - z[0]
    out[9] = xr[4] - z[4]


def simulate_reference_loop(ref: OptimalReference, design: TrackingDesign, x0, duration: float,
                            tau: float = 1.0, Q=None, R=None, rtol: float = 1e-8,
                            atol: float = 1e-10, transition: OptimalReference | None = None
                            ) -> dict:
    """Closed loop of the module docstring on the coupled plant (adaptive RK45).

    ``tau`` [s] blends the reference onto the orbit from ``x0`` (:func:`blended_reference`),
    unless a ``transition`` (:func:`.transition.solve_transition`) is given: then the reference
    is the transition for t < T_r and the orbit after.

    Returns ``t`` [s], ``state`` (n, 8), ``torque`` (n, 2) [N m], ``success`` and ``dense``
    (the solver's continuous output of the extended state).
    """
    cp = reference_table(ref)
    cp_tr = reference_table(transition) if transition is not None else np.zeros(0)
    K = np.ascontiguousarray(
        design_gains("feedforward", design.params, Q=Q, R=R, axle_order=design.axle_order).matrix())
    tmax = design.params.torque_max
    p = design.params.vector()
    axle = AXLE_CODES[design.axle_order]
    out = np.empty(10)

    def f(t, z):
        _closed_loop_rhs(t, z, cp, cp_tr, K, tmax, tau, x0v, p, axle, out)
        return out.copy()

    x0v = np.asarray(x0, dtype=np.float64)
    z0 = np.concatenate([x0v, [0.0, 0.0]])
    sol = solve_ivp(f, (0.0, duration), z0, method="RK45", rtol=rtol, atol=atol, dense_output=True)
    torque = np.empty((sol.t.size, 2))
    for k, (t, z) in enumerate(zip(sol.t, sol.y.T)):
        tracking_law(t, z, cp, cp_tr, K, tmax, tau, x0v, torque[k])
    return {"t": sol.t, "state": sol.y.T[:, :8], "torque": torque, "success": sol.success,
            "dense": sol.sol}
