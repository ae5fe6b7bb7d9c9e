"""Disturbances: pokes of the ball and torque pulses on the axles (``disturbances:``).

Events, as a user writes them:

* ``{kind: poke, time: 7.0, velocity: [vx, vy]}`` - an instant change of the ball's plate-frame
  velocity by exactly (vx, vy) [m/s]; the plate's rates are unchanged. The ball's momentum
  changes by m_b (vx, vy) (its base-frame velocity is linear in the rates, so the change has
  the same magnitude for any plate tilt).
* ``{kind: torque_pulse, time: 3.0, duration: 0.1, torque: [Tb, Tg]}`` - constant torques [N m]
  added to the axle torques (after the actuator) for time <= t < time + duration.
* ``{kind: random_pokes, rate: 0.2, speed: 0.2, start: 0.0, end: null}`` - pokes at the times of
  a Poisson process of ``rate`` [1/s] in [start, end) (end: the run's duration), each of
  magnitude ``speed`` [m/s] in a uniformly random direction, drawn from the run's seeded stream.

:func:`design_disturbances` returns the sorted stop times and one data row per stop. The loop
stops its integrator exactly at every stop time and calls :func:`apply_event` there (a poke
changes the state; the start and end of a torque pulse are stops only, so the integrator never
steps across the torque's jump); :func:`disturbance_torque` adds the active pulses' torques.
"""

from __future__ import annotations

import numpy as np
from numba import njit

POKE, PULSE_START, PULSE_END = 1, 2, 3
#: Row of the event data: [kind, time, duration, a, b, source event index].
EVENT_WIDTH = 6
EVENT_KINDS = ("poke", "torque_pulse", "random_pokes")


def _vec2(ev: dict, key: str, where: str) -> tuple[float, float]:
    v = ev.get(key)
    if v is None or np.isscalar(v) or len(v) != 2 or not np.all(np.isfinite(np.asarray(v, float))):
        raise ValueError(f"{where}.{key} must be a list of two finite numbers, got {v!r}")
    return float(v[0]), float(v[1])


def _num(ev: dict, key: str, where: str, default=None, positive=False) -> float:
    v = ev.get(key, default)
    ok = v is not None and not isinstance(v, bool) and np.isfinite(float(v)) and float(v) >= 0
    if not ok or (positive and float(v) == 0):
        rel = "> 0" if positive else ">= 0"
        raise ValueError(f"{where}.{key} must be a finite number {rel}, got {v!r}")
    return float(v)


def _check(ev: dict, allowed: set[str], where: str) -> None:
    unknown = set(ev) - allowed - {"kind"}
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; "
                         f"allowed: {', '.join(sorted(allowed))}")


def design_disturbances(events: list[dict] | None, duration: float,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Turn the ``disturbances`` list into stop times and event data for the loop.

    Parameters
    ----------
    events : list of dict or None
        The events (see the module docstring); None or [] means no disturbance.
    duration : float
        Simulated time [s]; stops at or after it are dropped.
    rng : numpy.random.Generator
        The run's disturbance stream (``run_rng(seed, run_id, "disturbances")``), used only by
        ``random_pokes``.

    Returns
    -------
    event_times : ndarray (n,)
        Sorted stop times [s] (stable: equal times keep the list's order).
    event_data : ndarray (n * EVENT_WIDTH,)
        Row i = [kind, time, duration, a, b, source]: a poke has (a, b) = (vx, vy) [m/s], a pulse
        start (a, b) = (Tb, Tg) [N m] and its duration [s]; source is the index in ``events``.
    """
    rows = []
    for n, ev in enumerate(events or []):
        where = f"disturbances[{n}]"
        if not isinstance(ev, dict) or ev.get("kind") not in EVENT_KINDS:
            kind = ev.get("kind") if isinstance(ev, dict) else ev
            raise ValueError(f"{where}.kind must be one of {', '.join(EVENT_KINDS)}, got {kind!r}")
        kind = ev["kind"]
        if kind == "poke":
            _check(ev, {"time", "velocity"}, where)
            t = _num(ev, "time", where)
            vx, vy = _vec2(ev, "velocity", where)
            rows.append([POKE, t, 0.0, vx, vy, n])
        elif kind == "torque_pulse":
            _check(ev, {"time", "duration", "torque"}, where)
            t = _num(ev, "time", where)
            d = _num(ev, "duration", where, positive=True)
            tb, tg = _vec2(ev, "torque", where)
            rows.append([PULSE_START, t, d, tb, tg, n])
            rows.append([PULSE_END, t + d, 0.0, tb, tg, n])
        else:
            _check(ev, {"rate", "speed", "start", "end"}, where)
            rate = _num(ev, "rate", where, positive=True)
            speed = _num(ev, "speed", where)
            start = _num(ev, "start", where, default=0.0)
            end = float(duration) if ev.get("end") is None else _num(ev, "end", where)
            t = start
            while True:
                t += rng.exponential(1.0 / rate)
                if t >= end:
                    break
                phi = rng.uniform(0.0, 2.0 * np.pi)
                rows.append([POKE, t, 0.0, speed * np.cos(phi), speed * np.sin(phi), n])
    rows = [r for r in rows if r[1] < duration]
    rows.sort(key=lambda r: r[1])
    data = np.array(rows, dtype=np.float64).reshape(-1, EVENT_WIDTH)
    return data[:, 1].copy(), data.ravel().copy()


def report_events(event_data: np.ndarray) -> np.ndarray:
    """Indices of the rows that start a disturbance (pokes and pulse starts), for the recovery
    report (:func:`ballplate_cli.analysis.recovery.recovery_per_event`)."""
    rows = np.asarray(event_data).reshape(-1, EVENT_WIDTH)
    return np.flatnonzero((rows[:, 0] == POKE) | (rows[:, 0] == PULSE_START))


def disturbance_start_times(event_data: np.ndarray) -> np.ndarray:
    """Start times [s] of the disturbances (pokes and pulse starts) of ``event_data`` (the
    event rows the loop applies), sorted."""
    rows = np.asarray(event_data, dtype=float).reshape(-1, EVENT_WIDTH)
    return np.sort(rows[report_events(rows), 1])


@njit(cache=True)
def apply_event(i, data, x):
    """Apply stop i to the plant state x (8) in place: a poke adds (vx, vy) to (x_dot, y_dot);
    pulse starts and ends change nothing (the torque comes from :func:`disturbance_torque`)."""
    o = EVENT_WIDTH * i
    if data[o] == POKE:
        x[1] += data[o + 3]
        x[5] += data[o + 4]


@njit(cache=True)
def disturbance_torque(t, dp, tq):
    """Add the torques [N m] of every pulse active at time t (start <= t < start + duration)
    to tq (2) in place. ``dp`` is the event data of :func:`design_disturbances`. The loop should
    evaluate it on the side of a stop that its step covers (a step from a pulse's start on)."""
    n = dp.shape[0] // EVENT_WIDTH
    for i in range(n):
        o = EVENT_WIDTH * i
        if dp[o] == PULSE_START and dp[o + 1] <= t < dp[o + 1] + dp[o + 2]:
            tq[0] += dp[o + 3]
            tq[1] += dp[o + 4]
