"""Plate edges, u-joint angle stops and the motors-off resting start (``plant.plate_edge``).

* :func:`edge_bounce` - the barrier mode: the ball stays on the plate; where its centre crosses
  |x| = half_width (or |y|) moving outward, the normal velocity is reversed and scaled by the
  coefficient of restitution e, the tangential velocity is kept, and the overshoot is reflected
  the same way (x -> h - e (x - h)). The loop calls it after every accepted step.
* :func:`angle_stop` - the u-joint's mechanical angle limit: the angle is clamped to the limit and
  an outward angular rate is reversed and scaled by the stop's restitution (0 by default: the
  rate is zeroed, an inelastic stop).
* :func:`resting_state` - where the ball really starts with the motors off: against the barrier,
  the plate resting on its angle stop, everything at rest (thesis Section 5.5).

Which side is "down": with beta_dd = 0 (plate held by the stop), row one of (1.15) gives
(7/5) x_dd = beta_dot^2 x + g sin(beta), so a plate at +beta sends the ball to +x; row one of
(1.16) gives (7/5) y_dd = gamma_dot^2 y - g sin(gamma), so +gamma sends it to -y.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballplate_cli.model.params import PlantParameters

EDGE_MODES = ("off", "stop", "barrier")  # plate_edge: false | true (stop the run) | barrier


@njit(cache=True)
def edge_bounce(x, half_width, restitution):
    """Reflect the ball at the barrier |x| = half_width, |y| = half_width [m], in place.

    Parameters
    ----------
    x : ndarray (8,)
        Plant state (state order); slots 0, 1 and 4, 5 may change.
    half_width : float
        Position of the ball centre at contact [m] (the plate half-width, less the ball radius
        if the barrier is taken to touch the ball's surface).
    restitution : float
        Coefficient of restitution e in [0, 1]: outward normal velocity v -> -e v.

    Returns
    -------
    bool
        True if the ball was beyond a barrier (and reflected).
    """
    bounced = False
    for i in (0, 4):
        over = abs(x[i]) - half_width
        if over > 0.0:
            s = 1.0 if x[i] > 0.0 else -1.0
            x[i] = s * (half_width - restitution * over)
            if x[i + 1] * s > 0.0:
                x[i + 1] = -restitution * x[i + 1]
            bounced = True
    return bounced


@njit(cache=True)
def angle_stop(x, limit, restitution):
    """Clamp the plate angles to |beta|, |gamma| <= limit [rad], in place; an outward rate is
    reversed and scaled by ``restitution`` (0: zeroed). Returns True if a stop was hit."""
    hit = False
    for i in (2, 6):
        if abs(x[i]) > limit:
            s = 1.0 if x[i] > 0.0 else -1.0
            x[i] = s * limit
            if x[i + 1] * s > 0.0:
                x[i + 1] = -restitution * x[i + 1]
            hit = True
    return hit


def resting_state(params: PlantParameters, angle_limit: float,
                  direction: tuple[int, int] = (1, 0),
                  half_width: float | None = None) -> np.ndarray:
    """Initial state of the ball resting against the barrier with the motors off.

    Parameters
    ----------
    params : PlantParameters
        Plant parameters (``half_width`` is the default contact position).
    angle_limit : float
        The u-joint's angle limit [rad] (> 0); the plate rests on it.
    direction : (int, int)
        Which barrier(s) the ball rests against, each -1, 0 or +1 along plate x and y; (1, 1)
        is a corner. An axis with 0 stays level with the ball at 0 on it, which is an unstable
        equilibrium (the real plate with motors off ends in a corner).
    half_width : float, optional
        Contact position of the ball centre [m] (default ``params.half_width``; pass the same
        value as to :func:`edge_bounce`).

    Returns
    -------
    ndarray (8,)
        [x, 0, beta, 0, y, 0, gamma, 0] with x = sx h, beta = sx limit, y = sy h,
        gamma = -sy limit (signs from (1.15)-(1.16), module docstring).
    """
    if not (np.isfinite(angle_limit) and 0 < angle_limit < np.pi / 2):
        raise ValueError(f"angle limit must be in (0, pi/2) rad, got {angle_limit!r}")
    sx, sy = (int(d) for d in direction)
    if sx not in (-1, 0, 1) or sy not in (-1, 0, 1) or (sx, sy) == (0, 0):
        raise ValueError(f"direction must be two of -1, 0, 1, not both 0, got {direction!r}")
    h = params.half_width if half_width is None else float(half_width)
    x0 = np.zeros(8)
    x0[0], x0[2] = sx * h, sx * angle_limit
    x0[4], x0[6] = sy * h, -sy * angle_limit
    return x0
