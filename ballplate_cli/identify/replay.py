"""Open-loop replay of a log's torques through the plant, window by window (compiled).

Each window starts from its own state and is integrated with the classic fixed-step
Runge-Kutta method over the log's instants, the torque (or, for a voltage log, the motor
voltage) of row i held from t[i] to t[i + 1] (as a sampled controller applies it). The plant is the loop's friction plant slot,
:func:`ballplate_cli.model.plant.thesis_plant_friction` (with zero friction exactly the
thesis's models), so the replay uses the very right-hand side the simulations use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ballplate_cli.hardware.actuators import dc_motor_voltage_torque
from ballplate_cli.model.plant import thesis_plant_friction

#: A replayed state beyond this (any component) counts as diverged; the rest of its window is
#: filled with it, so the residuals stay finite and large.
DIVERGED = 1e3


@njit(cache=True)
def _inputs(x, inp, gain, offset, ap, motor, u):
    """Axle torques u [N m] at state x: gain * input + offset, the input a logged torque [N m]
    or, for a voltage log (``motor``), the quasi-static motor's torque at the logged voltage
    [V] and the state's axle rate (:func:`~ballplate_cli.hardware.actuators.dc_motor_voltage_torque`)."""
    for i in range(2):
        a = dc_motor_voltage_torque(inp[i], x[3 + 4 * i], ap) if motor else inp[i]
        u[i] = gain[i] * a + offset[i]


@njit(cache=True)
def _rk4(x, inp, gain, offset, ap, motor, pp, h, u, k1, k2, k3, k4, xt):
    _inputs(x, inp, gain, offset, ap, motor, u)
    thesis_plant_friction(x, u, pp, k1)
    for j in range(8):
        xt[j] = x[j] + 0.5 * h * k1[j]
    _inputs(xt, inp, gain, offset, ap, motor, u)
    thesis_plant_friction(xt, u, pp, k2)
    for j in range(8):
        xt[j] = x[j] + 0.5 * h * k2[j]
    _inputs(xt, inp, gain, offset, ap, motor, u)
    thesis_plant_friction(xt, u, pp, k3)
    for j in range(8):
        xt[j] = x[j] + h * k3[j]
    _inputs(xt, inp, gain, offset, ap, motor, u)
    thesis_plant_friction(xt, u, pp, k4)
    for j in range(8):
        x[j] += h * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]) / 6.0


@njit(cache=True)
def replay_windows(pp, x0s, t, inp, gain, offset, ap, motor, first, last, h_max, pred):
    """Integrate every window from its start state and write the states at the log's instants.

    Parameters
    ----------
    pp : ndarray
        Friction plant vector (:func:`~ballplate_cli.model.plant.friction_plant_vector`).
    x0s : ndarray (W, 8)
        Each window's state at its first row, state order (1.2).
    t : ndarray (N,)
        Log instants [s], strictly increasing.
    inp : ndarray (N, 2)
        The logged input acting from t[i] to t[i + 1]: axle torques [N m], or motor voltages [V]
        when ``motor``.
    gain, offset : ndarray (2,)
        The axle gets gain * torque + offset [-, N m].
    ap : ndarray
        Actuator vector of the ``dc_motor`` (:func:`~ballplate_cli.hardware.actuators.design_actuator`);
        not read unless ``motor``.
    motor : bool
        Whether ``inp`` holds voltages, turned into torques by the motor at every stage.
    first, last : ndarray (W,) of int64
        First and last row of each window (inclusive).
    h_max : float
        Largest integration step [s]; each interval t[i + 1] - t[i] is cut into equal steps.
    pred : ndarray (N, 8)
        Output: the state at each row of a window (rows outside every window are not touched).
    """
    x = np.empty(8)
    ui = np.empty(2)
    u = np.empty(2)
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    xt = np.empty(8)
    for w in range(first.shape[0]):
        for j in range(8):
            x[j] = x0s[w, j]
            pred[first[w], j] = x[j]
        diverged = False
        for i in range(first[w], last[w]):
            if not diverged:
                dt = t[i + 1] - t[i]
                n = max(1, int(math.ceil(dt / h_max - 1e-9)))
                h = dt / n
                ui[0] = inp[i, 0]
                ui[1] = inp[i, 1]
                for _ in range(n):
                    _rk4(x, ui, gain, offset, ap, motor, pp, h, u, k1, k2, k3, k4, xt)
                for j in range(8):
                    if not (abs(x[j]) < DIVERGED):
                        diverged = True
                if diverged:
                    for j in range(8):
                        x[j] = DIVERGED
            for j in range(8):
                pred[i + 1, j] = x[j]
