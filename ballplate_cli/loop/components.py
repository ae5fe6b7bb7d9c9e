"""Default components for the loop's slots: what the thesis's ideal setting does.

Each is compiled with the slot's calling convention (:mod:`ballplate_cli.loop.slots`)
and costs next to nothing: the ideal sensor copies the state, the ``none`` estimator passes the
measurement through, the actuator saturates at ``torque_max``, there is no disturbance.
Hardware components (noisy sensors, estimators, the linkage, pokes) fill the same slots.
"""

from __future__ import annotations

from numba import njit

from ballplate_cli.hardware.edges import angle_stop, edge_bounce


@njit(cache=True, inline="always")
def measure_ideal(k, t, x, snp, sns, y):
    """Ideal sensor: y = x (the true plant state)."""
    for j in range(8):
        y[j] = x[j]


@njit(cache=True, inline="always")
def estimate_none(k, y, u_prev, ep, xe, xhat):
    """No estimator: the controller sees the measurement."""
    for j in range(8):
        xhat[j] = y[j]


@njit(cache=True, inline="always")
def saturate(u_cmd, x, ap, u):
    """Torque limit ap[0] = torque_max [N m] on each axle (Section 2.4: 0.6 N m x 2.21)."""
    tmax = ap[0]
    for i in range(2):
        v = u_cmd[i]
        if v > tmax:
            v = tmax
        elif v < -tmax:
            v = -tmax
        u[i] = v


@njit(cache=True, inline="always")
def no_disturbance(t, dp, u):
    """No disturbance torque."""
    return


@njit(cache=True, inline="always")
def apply_no_event(i, evd, z):
    """No events (never called: the event list is empty)."""
    return


@njit(cache=True, inline="always")
def edge_stop(z, lim):
    """The thesis's plate edge: with lim[1] = 1 the run stops (``off_plate``) once |x| or |y|
    exceeds the half-width lim[0]; lim[1] = 0 ignores the edge."""
    if lim[1] == 1.0 and (abs(z[0]) > lim[0] or abs(z[4]) > lim[0]):
        return 2
    return 0


@njit(cache=True)
def edge_contact(z, lim):
    """Edge barrier and u-joint angle stops (lim = [half-width, mode, restitution, angle limit,
    angle restitution]): mode 2 bounces the ball off the barrier, mode 1 stops the run; an angle
    limit > 0 clamps the plate angles (:mod:`ballplate_cli.hardware.edges`)."""
    changed = 0
    if lim[3] > 0.0 and angle_stop(z, lim[3], lim[4]):
        changed = 1
    if lim[1] == 2.0:
        if edge_bounce(z, lim[0], lim[2]):
            changed = 1
    elif lim[1] == 1.0 and (abs(z[0]) > lim[0] or abs(z[4]) > lim[0]):
        return 2
    return changed
