"""The compiled closed loop, written once; the components come in as its slot functions.

The loop names no controller, plant model or sensor: every entry point takes one compiled
function per slot, in the order of :data:`ballplate_cli.loop.slots.SLOTS` and with that slot's
calling convention, as first-class function arguments. Numba compiles each entry point once per
machine (its argument types are the slots' function types, the same whatever fills them) and
calls the components through their addresses; :mod:`ballplate_cli.loop.assemble` compiles each
component once and hands the loop its functions.

Per evaluation (continuous time) the loop computes, in this order:
setpoint (exact exponential sum) -> controller law on the state and the controller states'
derivatives (one call) -> actuator -> disturbance torque (unless the slot holds nothing to
add: ``disturbed`` false) -> plant right-hand side. A sampled controller
(``ts`` > 0) runs sensor -> estimator -> controller at each sample instant (which the adaptive
integrator lands on exactly), holds its command (optionally ``n_delay`` samples late) and the
plant sees ``actuate(held command, state)`` in between. After every accepted step ``contact``
may change the state (a bounce off the edge barrier, an angle stop) or end the run (off the
plate); ``lim`` = [half-width [m], edge mode, restitution, angle limit [rad], ...].

Failure is classified, not raised: status 1 ``diverged`` (non-finite state, a plate angle beyond
90 degrees, rates beyond 1e3), 2 ``off_plate`` (|x| or |y| beyond the half-width when the edge
check is on), 3 ``solver_failed`` (step size underflow or too many steps).
"""

import math

import numpy as np
from numba import njit

from ballplate_cli.loop.slots import (
    REC_ACTIVE,
    REC_ARMED,
    REC_DELTA,
    REC_HORIZON,
    REC_MEAN,
    REC_MEAN_T,
    REC_MODE,
    REC_SIZE,
    REC_T,
    REC_TAU,
    REC_THRESHOLD,
    REC_WINDOW,
)
from ballplate_cli.model.state import HOLD_SIZE, N_EXT, U_CMD_RATE
from ballplate_cli.setpoints.compiled import SCRATCH, setpoint_eval

WS = SCRATCH + 16
MAX_DELAY = 16

# Dormand-Prince 5(4) tableau
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40


@njit(cache=True, inline="always")
def _setpoint(t, sp, rec, ref, ws):
    """The setpoint at t, plus the decaying offset of the last recovery re-smoothing (if any):
    ref_j(t) += delta_j exp(-(t - t_r) / tau) (``rec``: the ``REC_*`` layout of
    :mod:`ballplate_cli.loop.slots`)."""
    setpoint_eval(t, sp, ref, ws)
    if rec[REC_ACTIVE] > 0.0:
        e = math.exp(-(t - rec[REC_T]) / rec[REC_TAU])
        for j in range(12):
            ref[j] += rec[REC_DELTA + j] * e


@njit(cache=True)
def _recover(t, x, sp, rec, ref, ws):
    """Recovery law ``resmooth`` (thesis Section 5.5: re-apply the smoothing (3.3) from the
    disturbed state): when the tracking error e = |p_s - p + h (v_s - v)| (the position error
    extrapolated h = rec[REC_HORIZON] [s] ahead by the velocity error) exceeds its running mean
    e_m by rec[REC_THRESHOLD] [m], the position, velocity, angle and angle-rate setpoints of both
    axes restart from the state x (seen by the controller) and decay onto the desired ones with
    time constant rec[REC_TAU]; re-armed once e < e_m + threshold / 2. e_m (rec[REC_MEAN], at
    time rec[REC_MEAN_T]) follows e with time constant rec[REC_WINDOW] [s] while armed and is
    frozen during a recovery, so the controller's
    normal tracking error and its start-up transient do not trigger it. Returns True when it
    re-smoothed."""
    if rec[REC_MODE] == 0.0:
        return False
    _setpoint(t, sp, rec, ref, ws)
    h = rec[REC_HORIZON]
    err = math.sqrt((ref[0] - x[0] + h * (ref[1] - x[1])) ** 2
                    + (ref[6] - x[4] + h * (ref[7] - x[5])) ** 2)
    mean = rec[REC_MEAN]
    if rec[REC_ARMED] > 0.0:
        if t > rec[REC_MEAN_T]:
            rec[REC_MEAN] += (1.0 - math.exp(-(t - rec[REC_MEAN_T]) / rec[REC_WINDOW])) * (err - mean)
            rec[REC_MEAN_T] = t
        if err > mean + rec[REC_THRESHOLD]:
            setpoint_eval(t, sp, ref, ws)
            for i in range(2):
                for c in range(4):  # pos, vel (components 0, 1) and ang, ang_rate (3, 4)
                    j = 6 * i + (c if c < 2 else c + 1)
                    rec[REC_DELTA + j] = x[4 * i + c] - ref[j]
            rec[REC_ACTIVE] = 1.0
            rec[REC_T] = t
            rec[REC_ARMED] = 0.0
            rec[REC_MEAN] = mean
            return True
    elif err < mean + 0.5 * rec[REC_THRESHOLD]:
        rec[REC_ARMED] = 1.0
        rec[REC_MEAN_T] = t
    return False


@njit(cache=True, inline="always")
def _stage(fns, t, z, sp, pp, cp, ap, dp, ts, u_hold, ref, ucmd, u, aux, dz, ws, rec, ua, disturbed):
    """Closed-loop derivative dz/dt at (t, z); leaves the law's outputs at (t, z) in ``ucmd``
    and ``aux`` (continuous time) and the actuator's torques, before any disturbance, in ``ua``
    (what a recorded point stores, :func:`_record_outputs`).

    Inlined into the integrators: the loop compiles once per machine, so the longer compilation
    is paid once, and a run is ~25 % faster than with a call per stage (measured on this
    machine, min of 100 runs: 9.1-9.7 ms against 11.2-11.8 ms for the Fig 3.28 run)."""
    (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact) = fns
    _setpoint(t, sp, rec, ref, ws)
    if ts > 0.0:
        actuate(u_hold, z, ap, u)
        dz[8] = 0.0
        dz[9] = 0.0
    else:
        control(t, z, ref, cp, ucmd, aux, ws, dz)
        actuate(ucmd, z, ap, u)
    ua[0] = u[0]
    ua[1] = u[1]
    if disturbed:
        disturbance_torque(t, dp, u)
    plant_rhs(z, u, pp, dz)


@njit(cache=True)
def _sample(fns, k, t, z, sp, cp, ap, snp, sns, ep, xe, ts, n_delay, queue, hold, zc, y, ref, ucmd, u, aux,
            dzc, ws, rec):
    """One controller sample k at time t: sense, estimate (given the torque applied since the
    last sample), compute; advance the discrete controller states by forward Euler; push the
    command through the delay line into ``hold`` (hold[0:2] command, hold[2:8] aux) and set
    hold[8:10] to the axle rates estimated now (a sampled motor drive sets its voltages from
    them, :func:`ballplate_cli.hardware.actuators.actuate`)."""
    (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact) = fns
    measure(k, t, z, snp, sns, y)
    actuate(hold, z, ap, u)
    estimate(k, y, u, ep, xe, zc)
    zc[8] = z[8]
    zc[9] = z[9]
    _recover(t, zc, sp, rec, ref, ws)
    _setpoint(t, sp, rec, ref, ws)
    control(t, zc, ref, cp, ucmd, aux, ws, dzc)
    z[8] += ts * dzc[8]
    z[9] += ts * dzc[9]
    slot = k % (n_delay + 1)
    queue[slot, 0] = ucmd[0]
    queue[slot, 1] = ucmd[1]
    for j in range(6):
        queue[slot, 2 + j] = aux[j]
    if k >= n_delay:
        out = (k - n_delay) % (n_delay + 1)
        for j in range(8):
            hold[j] = queue[out, j]
    hold[U_CMD_RATE] = zc[3]
    hold[U_CMD_RATE + 1] = zc[7]


@njit(cache=True)
def _check(z):
    """1 (diverged) for a non-finite state, a plate angle beyond 90 degrees or huge rates."""
    for k in range(N_EXT):
        if not math.isfinite(z[k]):
            return 1
    if abs(z[2]) > 0.5 * math.pi or abs(z[6]) > 0.5 * math.pi:
        return 1
    if abs(z[3]) > 1e3 or abs(z[7]) > 1e3 or abs(z[1]) > 1e3 or abs(z[5]) > 1e3:
        return 1
    return 0


# The record arrays grow by copying element by element: a slice assignment (b[:n] = a) makes
# numba compile its shape-mismatch error message, string formatting included (~6 s of a fresh
# machine's first compile, measured), for a copy whose shapes always agree.
@njit(cache=True)
def _grow1(a, cap):
    b = np.empty(cap)
    for i in range(a.shape[0]):
        b[i] = a[i]
    return b


@njit(cache=True)
def _grow2(a, cap):
    b = np.empty((cap, a.shape[1]))
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            b[i, j] = a[i, j]
    return b


@njit(cache=True, inline="always")
def _record_outputs(ts, hold, ucmd, aux, ua, U, CMD, FF, FB, S, n):
    """Store row n of the torques: applied ``ua``, and the command with its parts (the held
    sample's for a sampled controller, else the law's ``ucmd`` and ``aux``)."""
    if ts > 0.0:
        CMD[n, 0] = hold[0]
        CMD[n, 1] = hold[1]
        for i in range(2):
            FF[n, i] = hold[2 + i]
            FB[n, i] = hold[4 + i]
            S[n, i] = hold[6 + i]
    else:
        CMD[n, 0] = ucmd[0]
        CMD[n, 1] = ucmd[1]
        for i in range(2):
            FF[n, i] = aux[i]
            FB[n, i] = aux[2 + i]
            S[n, i] = aux[4 + i]
    U[n, 0] = ua[0]
    U[n, 1] = ua[1]


@njit(cache=True)
def _record_control(fns, t, z, sp, cp, ap, ts, hold, ref, ucmd, u, aux, ws, U, CMD, FF, FB, S, n, rec, dzs):
    """Evaluate the law and actuator at (t, z) and record them at row n (a stored point whose
    stage outputs are not at hand, or a law that must not be trusted to give them again);
    ``dzs`` takes the controller states' rates, which nothing reads."""
    (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact) = fns
    if ts > 0.0:
        actuate(hold, z, ap, u)
    else:
        _setpoint(t, sp, rec, ref, ws)
        control(t, z, ref, cp, ucmd, aux, ws, dzs)
        actuate(ucmd, z, ap, u)
    _record_outputs(ts, hold, ucmd, aux, u, U, CMD, FF, FB, S, n)


@njit(cache=True)
def run_adaptive(plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact,
                 z0, sp, pp, cp, ap, dp, snp, sns0, ep, xe0, evt, evd, lim, rec0,
                 t_end, rtol, atol, h_max, max_steps, ts, n_delay, stateless, disturbed):
    """Integrate the closed loop with Dormand-Prince 5(4), error control on all 10 states.

    Records every accepted step. With ``stateless`` true (the law's outputs depend only on its
    arguments) a recorded point takes the law's and actuator's outputs from the evaluation that
    ended the step there (the 7th stage, at the new point) instead of evaluating them again.
    With ``disturbed`` false the disturbance slot holds nothing to add and is not called.
    Returns (T, Z, U, CMD, FF, FB, S, status, n_recorded, n_evaluations); status 3 when the step
    size underflows or ``max_steps`` is exceeded.
    """
    fns = (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact)
    cap = 1024
    T = np.empty(cap)
    Z = np.empty((cap, N_EXT))
    U = np.empty((cap, 2))
    CMD = np.empty((cap, 2))
    FF = np.empty((cap, 2))
    FB = np.empty((cap, 2))
    S = np.empty((cap, 2))
    ws = np.empty(WS)
    ref = np.empty(12)
    ucmd = np.empty(2)
    u = np.empty(2)
    ua = np.empty(2)
    aux = np.empty(6)
    k1 = np.empty(N_EXT)
    k2 = np.empty(N_EXT)
    k3 = np.empty(N_EXT)
    k4 = np.empty(N_EXT)
    k5 = np.empty(N_EXT)
    k6 = np.empty(N_EXT)
    k7 = np.empty(N_EXT)
    zt = np.empty(N_EXT)
    znew = np.empty(N_EXT)
    zc = np.empty(N_EXT)
    y = np.empty(8)
    dzc = np.empty(N_EXT)
    dzs = np.empty(N_EXT)
    hold = np.zeros(HOLD_SIZE)
    queue = np.zeros((MAX_DELAY + 1, 8))
    sns = sns0.copy()
    xe = xe0.copy()
    rec = rec0.copy()
    z = z0.copy()
    t = 0.0
    status = 0
    n = 0
    k_sample = 0
    next_sample = 0.0
    i_event = 0
    n_events = evt.shape[0]
    nfev = 0
    h = min(h_max, 1e-3)
    steps = 0
    need_k1 = True
    fresh = False  # ucmd, aux and ua hold the outputs at (t, z)
    while True:
        # events due now (pokes): applied before the point is recorded
        while i_event < n_events and t >= evt[i_event] - 1e-12:
            apply_event(i_event, evd, z)
            i_event += 1
            need_k1 = True
        if ts > 0.0 and t >= next_sample - 1e-12 * ts:
            _sample(fns, k_sample, t, z, sp, cp, ap, snp, sns, ep, xe, ts, n_delay, queue, hold, zc, y, ref, ucmd,
                    u, aux, dzc, ws, rec)
            k_sample += 1
            next_sample += ts
            need_k1 = True
        if need_k1:
            _stage(fns, t, z, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k1, ws, rec, ua, disturbed)
            nfev += 1
            need_k1 = False
            fresh = True
        if n >= cap:
            cap *= 2
            T = _grow1(T, cap)
            Z = _grow2(Z, cap)
            U = _grow2(U, cap)
            CMD = _grow2(CMD, cap)
            FF = _grow2(FF, cap)
            FB = _grow2(FB, cap)
            S = _grow2(S, cap)
        if fresh and stateless:
            _record_outputs(ts, hold, ucmd, aux, ua, U, CMD, FF, FB, S, n)
        else:
            _record_control(fns, t, z, sp, cp, ap, ts, hold, ref, ucmd, u, aux, ws, U, CMD, FF, FB, S, n, rec, dzs)
        T[n] = t
        for j in range(N_EXT):
            Z[n, j] = z[j]
        n += 1
        if status != 0 or t >= t_end * (1.0 - 1e-14):
            break
        fresh = False
        while True:  # one accepted step
            hs = h
            if t + hs > t_end:
                hs = t_end - t
            truncated = False
            if ts > 0.0 and t + hs > next_sample:
                hs = next_sample - t  # land exactly on the next controller sample
                truncated = True
            if i_event < n_events and t + hs > evt[i_event]:
                hs = evt[i_event] - t  # and on the next event
                truncated = True
            for j in range(N_EXT):
                zt[j] = z[j] + hs * _A21 * k1[j]
            _stage(fns, t + _C2 * hs, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k2, ws, rec, ua, disturbed)
            for j in range(N_EXT):
                zt[j] = z[j] + hs * (_A31 * k1[j] + _A32 * k2[j])
            _stage(fns, t + _C3 * hs, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k3, ws, rec, ua, disturbed)
            for j in range(N_EXT):
                zt[j] = z[j] + hs * (_A41 * k1[j] + _A42 * k2[j] + _A43 * k3[j])
            _stage(fns, t + _C4 * hs, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k4, ws, rec, ua, disturbed)
            for j in range(N_EXT):
                zt[j] = z[j] + hs * (_A51 * k1[j] + _A52 * k2[j] + _A53 * k3[j] + _A54 * k4[j])
            _stage(fns, t + _C5 * hs, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k5, ws, rec, ua, disturbed)
            for j in range(N_EXT):
                zt[j] = z[j] + hs * (_A61 * k1[j] + _A62 * k2[j] + _A63 * k3[j] + _A64 * k4[j] + _A65 * k5[j])
            _stage(fns, t + hs, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k6, ws, rec, ua, disturbed)
            for j in range(N_EXT):
                znew[j] = z[j] + hs * (_B1 * k1[j] + _B3 * k3[j] + _B4 * k4[j] + _B5 * k5[j] + _B6 * k6[j])
            _stage(fns, t + hs, znew, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k7, ws, rec, ua, disturbed)
            nfev += 6
            err = 0.0
            finite = True
            for j in range(N_EXT):
                if not math.isfinite(znew[j]):
                    finite = False
                e = hs * (_E1 * k1[j] + _E3 * k3[j] + _E4 * k4[j] + _E5 * k5[j] + _E6 * k6[j] + _E7 * k7[j])
                sc = atol + rtol * max(abs(z[j]), abs(znew[j]))
                err += (e / sc) ** 2
            err = math.sqrt(err / N_EXT) if finite else 1e10
            steps += 1
            if err <= 1.0:
                fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
                t = t + hs
                for j in range(N_EXT):
                    z[j] = znew[j]
                    k1[j] = k7[j]
                fresh = True  # the 7th stage was evaluated at the new point
                if not truncated:
                    h = min(h_max, hs * fac)
                break
            h = hs * max(0.2, 0.9 * err ** -0.2)
            if h < 1e-12 or steps > max_steps:
                status = 3
                break
        if status == 0:
            status = _check(z)
        if status == 0:
            c = contact(z, lim)
            if c == 2:
                status = 2
            elif c == 1:
                need_k1 = True
        if status == 0 and ts == 0.0 and _recover(t, z, sp, rec, ref, ws):
            need_k1 = True
        if steps > max_steps:
            status = 3
    return T[:n], Z[:n], U[:n], CMD[:n], FF[:n], FB[:n], S[:n], status, n, nfev


@njit(cache=True)
def _fixed_step(fns, method, t, h, z, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k1, k2, k3, k4, zt, ws,
                rec, ua, have_k1, disturbed):
    """Advance z (in place) from t by one step of h [s] (method 0 Euler, 1 midpoint RK2, 2 classic
    RK4), with k1 = dz/dt at (t, z) already in ``k1`` when ``have_k1``; returns the number of
    right-hand-side evaluations it made."""
    first = 0
    if not have_k1:
        _stage(fns, t, z, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k1, ws, rec, ua, disturbed)
        first = 1
    if method == 0:
        for j in range(N_EXT):
            z[j] += h * k1[j]
        return first
    if method == 1:
        for j in range(N_EXT):
            zt[j] = z[j] + 0.5 * h * k1[j]
        _stage(fns, t + 0.5 * h, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k2, ws, rec, ua, disturbed)
        for j in range(N_EXT):
            z[j] += h * k2[j]
        return first + 1
    for j in range(N_EXT):
        zt[j] = z[j] + 0.5 * h * k1[j]
    _stage(fns, t + 0.5 * h, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k2, ws, rec, ua, disturbed)
    for j in range(N_EXT):
        zt[j] = z[j] + 0.5 * h * k2[j]
    _stage(fns, t + 0.5 * h, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k3, ws, rec, ua, disturbed)
    for j in range(N_EXT):
        zt[j] = z[j] + h * k3[j]
    _stage(fns, t + h, zt, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k4, ws, rec, ua, disturbed)
    for j in range(N_EXT):
        z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return first + 3


@njit(cache=True)
def run_fixed(plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact,
              z0, sp, pp, cp, ap, dp, snp, sns0, ep, xe0, evt, evd, lim, rec0,
                 dt, nsteps, method, ts, n_delay, stateless, disturbed):
    """Integrate with a fixed step dt [s] (method 0 Euler, 1 midpoint RK2, 2 classic RK4).

    With ``stateless`` true (the law's outputs depend only on its arguments) a grid point is
    recorded from the step's first evaluation there instead of evaluating the law again.

    A sampled controller samples at the first step start at or after each sample instant.
    Disturbance stops ``evt`` [s] are landed on like the adaptive integrator does: a step with a
    stop inside is split there (integrate to the stop, apply the event, continue to the grid
    point), so the output grid stays ``n * dt``; a stop within 1e-9 dt of a grid point is applied
    at that point, before it is recorded.
    Returns (T, Z, U, CMD, FF, FB, S, status, n_recorded, n_evaluations).
    """
    fns = (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact)
    Z = np.empty((nsteps + 1, N_EXT))
    U = np.empty((nsteps + 1, 2))
    CMD = np.empty((nsteps + 1, 2))
    FF = np.empty((nsteps + 1, 2))
    FB = np.empty((nsteps + 1, 2))
    S = np.empty((nsteps + 1, 2))
    ws = np.empty(WS)
    ref = np.empty(12)
    ucmd = np.empty(2)
    u = np.empty(2)
    ua = np.empty(2)
    aux = np.empty(6)
    k1 = np.empty(N_EXT)
    k2 = np.empty(N_EXT)
    k3 = np.empty(N_EXT)
    k4 = np.empty(N_EXT)
    zt = np.empty(N_EXT)
    zc = np.empty(N_EXT)
    y = np.empty(8)
    dzc = np.empty(N_EXT)
    dzs = np.empty(N_EXT)
    hold = np.zeros(HOLD_SIZE)
    queue = np.zeros((MAX_DELAY + 1, 8))
    sns = sns0.copy()
    xe = xe0.copy()
    rec = rec0.copy()
    z = z0.copy()
    next_sample = 0.0
    k_sample = 0
    i_event = 0
    n_events = evt.shape[0]
    status = 0
    nfev = 0
    n = 0
    for n in range(nsteps):
        t = n * dt
        while i_event < n_events and t >= evt[i_event] - 1e-9 * dt:
            apply_event(i_event, evd, z)
            i_event += 1
        if ts > 0.0 and t >= next_sample - 1e-9 * dt:
            _sample(fns, k_sample, t, z, sp, cp, ap, snp, sns, ep, xe, ts, n_delay, queue, hold, zc, y, ref, ucmd,
                    u, aux, dzc, ws, rec)
            k_sample += 1
            next_sample += ts
        have_k1 = stateless
        if stateless:  # the step's first evaluation gives the point's outputs too
            _stage(fns, t, z, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k1, ws, rec, ua, disturbed)
            nfev += 1
            _record_outputs(ts, hold, ucmd, aux, ua, U, CMD, FF, FB, S, n)
        else:
            _record_control(fns, t, z, sp, cp, ap, ts, hold, ref, ucmd, u, aux, ws, U, CMD, FF, FB, S, n, rec, dzs)
        for j in range(N_EXT):
            Z[n, j] = z[j]
        # stops inside the step (pokes, pulse edges) split it: integrate to the stop, apply the
        # event there, go on; a stop at the next grid point is applied there, before recording
        t_next = (n + 1) * dt
        tc = t
        while i_event < n_events and evt[i_event] < t_next - 1e-9 * dt:
            if evt[i_event] > tc:
                nfev += _fixed_step(fns, method, tc, evt[i_event] - tc, z, sp, pp, cp, ap, dp, ts, hold, ref, ucmd,
                                    u, aux, k1, k2, k3, k4, zt, ws, rec, ua, have_k1, disturbed)
                tc = evt[i_event]
            apply_event(i_event, evd, z)
            have_k1 = False
            i_event += 1
        h = dt if tc == t else t_next - tc
        nfev += _fixed_step(fns, method, tc, h, z, sp, pp, cp, ap, dp, ts, hold, ref, ucmd, u, aux, k1, k2, k3,
                            k4, zt, ws, rec, ua, have_k1, disturbed)
        status = _check(z)
        if status == 0 and contact(z, lim) == 2:
            status = 2
        if status == 0 and ts == 0.0:
            _recover((n + 1) * dt, z, sp, rec, ref, ws)
        if status != 0:
            n += 1
            break
    else:
        n = nsteps
    for j in range(N_EXT):
        Z[n, j] = z[j]
    _record_control(fns, n * dt, z, sp, cp, ap, ts, hold, ref, ucmd, u, aux, ws, U, CMD, FF, FB, S, n, rec, dzs)
    m = n + 1
    T = np.arange(m) * dt
    return T, Z[:m], U[:m], CMD[:m], FF[:m], FB[:m], S[:m], status, m, nfev


@njit(cache=True)
def closed_loop_rhs(plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact,
                    t, z, sp, pp, cp, ap, dp, dz, disturbed):
    """Continuous-time closed-loop dz/dt (allocating; for the scipy reference integration)."""
    fns = (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact)
    _stage(fns, t, z, sp, pp, cp, ap, dp, 0.0, np.zeros(HOLD_SIZE), np.empty(12), np.empty(2), np.empty(2),
           np.empty(6), dz, np.empty(WS), np.zeros(REC_SIZE), np.empty(2), disturbed)


@njit(cache=True)
def control_record(plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact,
                   t, z, sp, cp, ap, U, CMD, FF, FB, S, n):
    """Torques and controller outputs of the continuous-time law at (t, z), into row n."""
    fns = (plant_rhs, control, actuate, measure, estimate, disturbance_torque, apply_event, contact)
    _record_control(fns, t, z, sp, cp, ap, 0.0, np.zeros(HOLD_SIZE), np.empty(12), np.empty(2), np.empty(2),
                    np.empty(6), np.empty(WS), U, CMD, FF, FB, S, n, np.zeros(REC_SIZE), np.empty(N_EXT))
