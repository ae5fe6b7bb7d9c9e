"""Closed-loop simulation: run a scenario through the assembled compiled loop (scenario -> trajectory).

The loop itself (integrators, sampling, events, failure classification) is
:mod:`ballplate_cli.loop.kernel`, called with the scenario's components in its slots
(:mod:`ballplate_cli.loop.assemble`); this module turns a :class:`Scenario` into the loop's plain
arrays and its output into a :class:`Trajectory`.

:func:`simulate_reference` integrates the same closed loop with ``scipy.integrate.solve_ivp``
at tight tolerances; the tests use it as the reference the compiled loop must agree with.
"""

from __future__ import annotations

import time

import numpy as np

from ballplate_cli.config.run_settings import ADAPTIVE_MAX_STEPS
from ballplate_cli.hardware.disturbances import disturbance_start_times
from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.scenario import Scenario
from ballplate_cli.loop.slots import LoopInputs, Slots
from ballplate_cli.loop.trajectory import STATUSES, Trajectory
from ballplate_cli.model.state import N_EXT

METHODS = {"euler": 0, "rk2": 1, "rk4": 2, "dopri5": 3}


def _setpoint_state(tab: np.ndarray, uses_angles: bool) -> np.ndarray:
    """(M, 2, 6) setpoint components -> (M, 8) state-order setpoint vector the controller uses.

    The angle setpoints are the consistent ones for controllers that track them (feed-forward)
    and zero otherwise (the integral controller's implied angular setpoint, Section 3.1.1; the
    sliding-mode controller has none).
    """
    out = np.zeros((tab.shape[0], 8))
    for i in range(2):
        out[:, 4 * i + 0] = tab[:, i, 0]
        out[:, 4 * i + 1] = tab[:, i, 1]
        if uses_angles:
            out[:, 4 * i + 2] = tab[:, i, 3]
            out[:, 4 * i + 3] = tab[:, i, 4]
    return out


def loop_inputs(scn: Scenario) -> tuple[Slots, LoopInputs]:
    """The loop's components and data for ``scn`` (parameter vectors, events, limits)."""
    hw = scn.hardware_inputs()
    return scn.slots(hw), LoopInputs.of(
        sp=scn.setpoint_vector(), pp=scn.plant_vector(), cp=scn.design.cp, ap=hw.ap, dp=hw.dp,
        snp=hw.snp, sns0=hw.sns0, ep=hw.ep, xe0=hw.xe0, evt=hw.evt, evd=hw.evd, lim=hw.lim,
        rec=scn.recovery_vector())


def _trajectory(scn: Scenario, out, t0: float) -> Trajectory:
    T, Z, U, CMD, FF, FB, S, status, m, nfev = out
    uses_angles = scn.controller.uses_angle_setpoint
    traj = Trajectory(  # the setpoint at every sample only when something reads it
        t=T, state=Z[:, :8].copy(), integral=Z[:, 8:].copy(), torque=U, torque_cmd=CMD,
        torque_ff=FF, torque_fb=FB, setpoint=lambda: _setpoint_state(scn.setpoint.table(T), uses_angles),
        desired=lambda: scn.setpoint.desired_xy(T), sliding=S, status=STATUSES[status],
        failure_time=float(T[-1]) if status else None, meta=dict(scn.meta),
    )
    traj.meta["wall_time"] = time.perf_counter() - t0
    traj.meta["steps"] = int(m - 1)
    traj.meta["nfev"] = int(nfev)
    return traj


def simulate(scn: Scenario) -> Trajectory:
    """Run one closed-loop simulation (adaptive ``dopri5`` or a fixed-step method)."""
    t0 = time.perf_counter()
    slots, inputs = loop_inputs(scn)
    loop = assemble(slots)
    z0 = np.zeros(N_EXT)
    z0[:8] = scn.x0
    ts = scn.sample_period
    if scn.method == "dopri5":
        out = loop.run_adaptive(z0, inputs, scn.duration, scn.rtol, scn.atol, scn.max_step, ADAPTIVE_MAX_STEPS, ts,
                                scn.delay)
    else:
        nsteps = int(round(scn.duration / scn.dt))
        out = loop.run_fixed(z0, inputs, scn.duration / nsteps, nsteps, METHODS[scn.method], ts, scn.delay)
    traj = _trajectory(scn, out, t0)
    if inputs.evt.size:  # the disturbances the loop applied, for the recovery measures
        traj.meta["event_times"] = disturbance_start_times(inputs.evd).tolist()
    return traj


def simulate_reference(scn: Scenario, rtol: float = 1e-10, atol: float = 1e-12, method: str = "DOP853",
                       t_eval: np.ndarray | None = None) -> Trajectory:
    """The same closed loop through ``scipy.integrate.solve_ivp`` (slow; for verification).

    The control law and plant are the same compiled functions; the setpoint is evaluated exactly
    at every time the integrator asks for. Torque saturation and the sliding-mode boundary layer
    make the right-hand side only piecewise smooth, so tight tolerances cost many steps.
    """
    from scipy.integrate import solve_ivp

    if scn.sample_rate is not None:
        raise ValueError("simulate_reference supports continuous-time controllers only")
    slots, inputs = loop_inputs(scn)
    loop = assemble(slots)

    def fun(t, z):
        dz = np.empty(N_EXT)
        loop.closed_loop_rhs(t, np.ascontiguousarray(z, dtype=np.float64), inputs, dz)
        return dz

    if t_eval is None:
        t_eval = np.arange(int(round(scn.duration / scn.dt)) + 1) * scn.dt
        t_eval = t_eval[t_eval <= scn.duration]
    z0 = np.zeros(N_EXT)
    z0[:8] = scn.x0
    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, float(t_eval[-1])), z0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
    Z = sol.y.T
    t = sol.t
    tab = scn.setpoint.table(t)
    n = len(t)
    U, CMD, FF, FB, S = (np.empty((n, 2)) for _ in range(5))
    for j in range(n):
        loop.control_record(t[j], np.ascontiguousarray(Z[j]), inputs, U, CMD, FF, FB, S, j)
    status = "stable" if sol.success else "solver_failed"
    traj = Trajectory(t=t, state=Z[:, :8].copy(), integral=Z[:, 8:].copy(), torque=U, torque_cmd=CMD,
                      torque_ff=FF, torque_fb=FB, setpoint=_setpoint_state(tab, scn.controller.uses_angle_setpoint),
                      desired=scn.setpoint.desired_xy(t), sliding=S, status=status,
                      failure_time=None if sol.success else float(t[-1]), meta=dict(scn.meta))
    traj.meta["wall_time"] = time.perf_counter() - t0
    traj.meta["nfev"] = int(sol.nfev)
    return traj


