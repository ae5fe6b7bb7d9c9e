"""Input/output test vectors of a sampled controller, from the compiled loop's own components.

:func:`controller_vectors` simulates the scenario (the compiled closed loop, unchanged), then
replays its controller sample by sample with the same compiled slot functions - sensor,
estimator, control law, state rate, actuator - on the states the loop recorded at its sample
instants. The replay checks itself against the loop: its torques and integral states must equal
the recorded ones exactly, so the vectors are what the simulated controller computed.

A law that keeps state in a writable tail of its ``cp`` (orbit_mpc's warm start) runs from a
zeroed tail in both, as a fresh run does; the parts of that tail named by ``workspace`` are
recorded before each sample, as the C code's state.

With ``actuator.model: dc_motor`` the controller outputs the torque command (the motor's
limits act on the voltage, not on the command) and the two motor voltages: the vectors' torques
are then the commands and ``voltages`` the static inverse of the loop's motor
(:func:`~ballplate_cli.hardware.actuators.dc_motor_voltage`, limited to +-V_max as
:func:`~ballplate_cli.hardware.actuators.dc_motor_torque` limits it) at the controller's
estimate of the plate rates. The replay still checks the torques the loop's actuator applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballplate_cli.hardware import actuators as A
from ballplate_cli.hardware import estimators as E
from ballplate_cli.loop.assemble import assemble
from ballplate_cli.loop.scenario import Scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.loop.trajectory import Trajectory
from ballplate_cli.model.state import HOLD_SIZE, U_CMD_RATE
from ballplate_cli.setpoints.compiled import SCRATCH, setpoint_eval

_WS = SCRATCH + 16


@dataclass
class Vectors:
    """Per sample k: time t [s], measurement y (8; NaN where the sensor reads nothing) and the
    saturated torques the controller outputs (2) [N m] (dc_motor: the torque commands, and the
    motor voltages (2) [V] in ``voltages``)."""

    t: np.ndarray
    measurement: np.ndarray
    torques: np.ndarray
    trajectory: Trajectory
    rows: np.ndarray   #: the trajectory row of each sample
    #: the controller's state before each sample, by part: k, zi (2), u_prev (2), hold (2),
    #: queue (2 per delay slot), x (8), prev (8), age (the estimator's, hardware/estimators.py)
    state: dict = None
    #: dc_motor: the motor voltages per sample [V] (None for the other actuators)
    voltages: np.ndarray | None = None
    #: dc_motor: the controller's estimate of the plate rates (beta_dot, gamma_dot) per sample
    rates: np.ndarray | None = None

    def state_matrix(self, names) -> np.ndarray:
        """The state before each sample as rows of the parts ``names``, in that order."""
        return np.hstack([self.state[n].reshape(len(self), -1) for n in names])

    def __len__(self) -> int:
        return int(self.t.size)


def motor_voltages(commands, rates, ap) -> np.ndarray:
    """The loop's motor voltages [V] for torque commands (2) [N m] at axle rates (2) [rad/s]:
    :func:`~ballplate_cli.hardware.actuators.dc_motor_voltage` within +-V_max, the limit of
    :func:`~ballplate_cli.hardware.actuators.dc_motor_torque` (same comparisons, same order)."""
    v_max = ap[A.AP_VMAX]
    return np.array([min(v_max, max(-v_max, A.dc_motor_voltage(float(c), float(w), ap)))
                     for c, w in zip(commands, rates)])


def sample_rows(t: np.ndarray, ts: float, method: str, dt: float) -> np.ndarray:
    """The rows of a recorded trajectory (times ``t``) at which the loop took its samples, by
    the loop's own rule (at most one sample per recorded step, at the first step at or after
    each instant; the fixed-step loop's last row is not a sample)."""
    tol = 1e-12 * ts if method == "dopri5" else 1e-9 * dt
    n = t.size if method == "dopri5" else t.size - 1
    rows = []
    next_sample = 0.0
    for i in range(n):
        if t[i] >= next_sample - tol:
            rows.append(i)
            next_sample += ts
    return np.asarray(rows, dtype=np.int64)


def controller_vectors(scn: Scenario, n: int | None = None, traj: Trajectory | None = None,
                       workspace: tuple[int, dict] | None = None) -> Vectors:
    """Simulate ``scn`` (or take its trajectory ``traj``) and replay its first ``n`` controller
    samples (all when None); see the module docstring. ``workspace``: (offset of the writable
    tail of ``cp``, name -> (offset in it, count) of the parts to record). Raises RuntimeError
    if the replay does not reproduce the loop."""
    if scn.sample_rate is None:
        raise ValueError("controller vectors need a sampled controller (controller.sample_rate)")
    if workspace is not None and traj is None:
        scn.design.cp[workspace[0]:] = 0.0  # a fresh run
    traj = traj if traj is not None else simulate(scn)
    hw = scn.hardware_inputs()
    loop = assemble(scn.slots(hw))
    measure, estimate, actuate, control = (loop.slot(name) for name in ("sensor", "estimator", "actuator",
                                                                          "controller"))
    ts, nd = scn.sample_period, int(scn.delay)
    dt = scn.duration / max(1, int(round(scn.duration / scn.dt)))
    rows = sample_rows(traj.t, ts, scn.method, dt)
    if n is not None:
        rows = rows[:n]
    sp = np.ascontiguousarray(scn.setpoint_vector(), dtype=float)
    cp = np.array(scn.design.cp, dtype=float)  # a copy: a law may write its tail
    if workspace is not None:
        cp[workspace[0]:] = 0.0
    snp, sns, ep, xe = (np.ascontiguousarray(a, dtype=float).copy() for a in (hw.snp, hw.sns0, hw.ep, hw.xe0))
    ap = np.ascontiguousarray(hw.ap, dtype=float)
    z, zc, dzc = np.zeros(10), np.zeros(10), np.zeros(10)
    y, u, ucmd, aux, ref, ws = np.empty(8), np.empty(2), np.empty(2), np.empty(6), np.empty(12), np.empty(_WS)
    hold = np.zeros(HOLD_SIZE)
    queue = np.zeros((nd + 1, 8))
    zi = np.zeros(2)
    T = np.empty(rows.size)
    Y = np.empty((rows.size, 8))
    U = np.empty((rows.size, 2))
    motor = int(ap[A.AP_MODEL]) == A.ACTUATOR_MODELS.index("dc_motor")
    V = np.empty((rows.size, 2))
    W = np.empty((rows.size, 2))
    parts = {"k": (1,), "zi": (2,), "u_prev": (2,), "hold": (2,), "queue": (nd + 1, 2), "x": (8,),
             "prev": (8,), "age": (1,)}
    tail = {}
    if workspace is not None:
        o_ws, named = workspace
        for name, (off, count) in named.items():
            parts[name] = (count,)
            tail[name] = cp[o_ws + off:o_ws + off + count]  # views: read before each sample
    state = {name: np.empty((rows.size, *shape)) for name, shape in parts.items()}
    for k, row in enumerate(rows):
        t = float(traj.t[row])
        z[:8] = traj.state[row]
        z[8:] = zi
        measure(k, t, z, snp, sns, y)
        actuate(hold, z, ap, u)
        u_prev = hold[:2].copy() if motor else u  # dc_motor: the C code keeps the command
        est = xe if xe.size >= E.XE_SIZE else np.zeros(E.XE_SIZE)  # no estimator: no state
        for name, value in (("k", k), ("zi", zi), ("u_prev", u_prev), ("hold", hold[:2]), ("queue", queue[:, :2]),
                            ("x", est[E.XE_X:E.XE_X + 8]), ("prev", est[E.XE_PREV:E.XE_PREV + 8]),
                            ("age", est[E.XE_AGE]), *tail.items()):
            state[name][k] = value
        estimate(k, y, u, ep, xe, zc)
        zc[8:] = zi
        setpoint_eval(t, sp, ref, ws)
        control(t, zc, ref, cp, ucmd, aux, ws, dzc)
        zi[0] += ts * dzc[8]
        zi[1] += ts * dzc[9]
        slot = k % (nd + 1)
        queue[slot, :2] = ucmd
        queue[slot, 2:] = aux
        if k >= nd:
            hold[:8] = queue[(k - nd) % (nd + 1)]
        hold[U_CMD_RATE:U_CMD_RATE + 2] = zc[3], zc[7]  # as the loop's sample sets them
        actuate(hold, z, ap, u)
        T[k], Y[k], U[k] = t, y, u
        if motor:
            W[k] = zc[3], zc[7]
            U[k] = hold[:2]
            V[k] = motor_voltages(hold[:2], W[k], ap)
        if not (np.array_equal(u, traj.torque[row]) and np.array_equal(zi, traj.integral[row])):
            raise RuntimeError(f"the controller replay differs from the simulated loop at sample {k} "
                               f"(t = {t:.6g} s): torques {u} vs {traj.torque[row]}")
    return Vectors(t=T, measurement=Y, torques=U, trajectory=traj, rows=rows, state=state,
                   voltages=V if motor else None, rates=W if motor else None)
