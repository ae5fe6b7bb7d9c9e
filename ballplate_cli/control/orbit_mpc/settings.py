"""``controller.mpc``: the settings section of the ``orbit_mpc`` controller (light to import: the
controller registry reads it without loading the planner)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

from pydantic import Field, field_validator

from ballplate_cli.fieldtypes import Fraction, NonNegFloat, PosFloat, PosInt, Section, _choice

Transition = _choice(Literal["planned", "blend"])
DesignModel = _choice(Literal["coupled", "linear"])
Tuning = _choice(Literal["auto", "fixed", "noise_aware"])

#: Default MPC step when the controller is continuous-time [s] (also the target step of a
#: sampled one: the nearest whole number of samples).
DEFAULT_STEP = 0.01
#: Most samples of command delay the law can compensate (the loop allows 16).
MAX_DELAY = 16
#: Longest prediction horizon [steps]: a sample's QP costs about (2N)^3 and every phase of the
#: period stores a (2N)^2 matrix (100 steps: 1 s at 10 ms, 0.3 MB a phase).
MAX_HORIZON = 100
#: Most collocation intervals of the planned orbit (the optimal-control problem grows with them).
MAX_INTERVALS = 2000
#: Most plants the mismatch-aware design draws (200 take 0.2-0.8 s).
MAX_MISMATCH_DRAWS = 5000
#: Longest planned recovery [s] (the plan is stored point by point, one every MPC step).
MAX_REPLAN_HORIZON = 60.0


class MpcSettings(Section):
    """``controller.mpc``: design options of the ``orbit_mpc`` controller.

    Parameters
    ----------
    margin : float
        Planning margin: the orbit keeps |T| <= T_max (1 - margin) (the MPC then uses up to
        T_max online). Default 0.01.
    model : {'coupled', 'linear'} or None
        Design model of the orbit and the linearisation; None = ``linear`` on a linear plant,
        ``coupled`` otherwise.
    step : float or None
        MPC step h [s]; None = 0.01 s for a continuous-time controller, the nearest whole number
        of samples to 0.01 s for a sampled one. The period is split into M = round(T_r / h)
        phases.
    horizon : int
        Prediction horizon N [steps] (default 15: 0.15 s at h = 0.01 s; at most 100).
    q_position, q_velocity, q_angle, q_rate : float
        State weights per axis [1/m^2, s^2/m^2, 1/rad^2, s^2/rad^2 per second of cost]; the
        thesis's feed-forward LQR weights (3.53) without the integral state.
    r : float
        Torque weight [1/(N m)^2 per second] (the thesis's (3.54)).
    max_iter : int
        Active-set iteration cap per sample.
    n_intervals : int
        Collocation intervals of the planned orbit (at most 2000).
    transition : {'planned', 'blend'}
        The way onto the orbit from the initial state: the planned torque-feasible transition,
        or the orbit blended from the initial state like (3.3).
    transition_margin : float or None
        Planning margin of that transition; None = ``margin``. A larger one keeps more torque
        for the feedback during the start from rest, at the price of a longer way round (a
        transition of one period at T_r = 3 s with 10 % leaves the plate).
    tuning : {'auto', 'fixed', 'noise_aware'}
        ``fixed``: the weights and margins above as given. ``noise_aware``: the state estimate
        is noisy (the loop's Kalman filter on a noisy sensor), so the position and velocity
        weights are scaled down by the largest factor of the ladder 1, 10^-0.5, ..., 10^-5 for
        which ``noise_sigmas`` times the feedback torque's noise spread (its standard deviation
        from the estimator's steady-state error covariance through the periodic LQR gains, the
        largest over the orbit's phases and both axes) is at most ``noise_budget`` T_max; the
        planning and transition margins are then raised to at least that reserve (a torque
        tube on the orbit's saturated arcs). ``auto`` (default): ``noise_aware`` when the
        controller sees a Kalman estimate, ``fixed`` otherwise.
    noise_sigmas : float
        Standard deviations of torque noise the noise-aware design reserves (default 3).
    noise_budget : float
        Largest reserve of the noise-aware design, as a fraction of T_max (default 0.05).
    mismatch : dict or None
        How wrong the model's parameters may be: relative standard deviation per Table 1.1
        parameter (``{I_p: 0.1, m_b: 0.1, ...}``, the form of ``plant.randomize``). The design
        then draws ``mismatch_draws`` plants from it (seeded, the same every time) and raises
        the planning margin, over the ladder 0.05, 0.1, 0.15, ... 0.6, to the first orbit that
        every drawn plant can follow within ``T_max (1 - mismatch_reserve)``: the torque each
        needs along the planned orbit is its inverse dynamics at the orbit's states and
        accelerations. None (default): no such raise.
    mismatch_draws : int
        Plants drawn for ``mismatch`` (default 200, at most 5000).
    mismatch_reserve : float
        Torque every drawn plant must leave for the feedback, as a fraction of T_max (default
        0.15: the feedback needs torque for the camera noise and for correcting the path the
        wrong model drifts to; on the 200 Hz noisy rig with 10 % mismatch, 0.05 and 0.1 lost one
        draw of 20, 0.15 none).
    replan_q_position, replan_q_velocity : float
        Position and velocity weights [1/m^2, s^2/m^2 per second] of the periodic LQR that
        plans a recovery (``controller.recovery: replan``); the angle, rate and torque weights
        are the ones above. Gentler than the tracking weights (defaults 1e4 and 1e2), so that
        the planned way back does not ask for more torque than there is.
    replan_horizon : float
        Length of a planned recovery [s] (default 2): the plan is the design model driven from
        the state the controller sees by that LQR, its torque clipped to
        T_max (1 - ``replan_reserve``); the orbit takes over after it. At most 60 s.
    replan_reserve : float
        Torque the planned recovery leaves for the MPC's corrections, as a fraction of T_max,
        at most the orbit's own margin (default 0: the plan may use the whole torque; on the
        200 Hz rig with exact readings 0.02 lost 0.5 m/s pokes at T_r = 3 s that 0 recovers).
    """

    margin: Fraction = 0.01
    model: DesignModel | None = None
    step: PosFloat | None = None
    horizon: Annotated[int, Field(gt=0, le=MAX_HORIZON, strict=True)] = 15
    q_position: PosFloat = 1e8
    q_velocity: PosFloat = 1e6
    q_angle: PosFloat = 0.5836
    q_rate: PosFloat = 0.1111
    r: PosFloat = 93.8262
    max_iter: PosInt = 60
    n_intervals: Annotated[int, Field(gt=0, le=MAX_INTERVALS, strict=True)] = 100
    transition: Transition = "planned"
    transition_margin: Fraction | None = None
    tuning: Tuning = "auto"
    noise_sigmas: PosFloat = 3.0
    noise_budget: PosFloat = 0.05
    mismatch: dict[str, NonNegFloat] | None = None
    mismatch_draws: Annotated[int, Field(gt=0, le=MAX_MISMATCH_DRAWS, strict=True)] = 200
    mismatch_reserve: Fraction = 0.15
    omit_at_default = ("replan_q_position", "replan_q_velocity", "replan_horizon", "replan_reserve")

    replan_q_position: PosFloat = 1e4
    replan_q_velocity: PosFloat = 1e2
    replan_horizon: Annotated[float, Field(gt=0, le=MAX_REPLAN_HORIZON, strict=True,
                                           allow_inf_nan=False)] = 2.0
    replan_reserve: Fraction = 0.0

    @field_validator("mismatch")
    @classmethod
    def _known_parameters(cls, v):
        from ballplate_cli.model.params import RANDOMIZABLE

        for name in v or {}:
            if name not in RANDOMIZABLE:
                raise ValueError(f"unknown parameter {name!r}; allowed: {', '.join(RANDOMIZABLE)}")
        return v


def mpc_step(s: MpcSettings, sample_rate: float | None) -> float:
    """The MPC step h before rounding to whole phases [s] (:class:`MpcSettings` ``step``)."""
    if s.step is not None:
        return float(s.step)
    if sample_rate:
        ts = 1.0 / float(sample_rate)
        return ts * max(1, round(DEFAULT_STEP / ts))
    return DEFAULT_STEP


def mpc_phases(period: float, s: MpcSettings, sample_rate: float | None) -> int:
    """M, the sample phases of one period T_r [s]: round(T_r / h), at least 8."""
    return max(8, int(round(period / mpc_step(s, sample_rate))))


def table_bytes(resolved: Mapping) -> tuple[float, tuple[str, ...]]:
    """Memory of the design's per-phase tables for a resolved config [bytes], and the settings
    it follows from (the resource guard's estimate; the registry entry's ``table_bytes``): M
    phases of H ((2N)^2), G and Kv (2N x 8 each), twice with the re-planned recovery."""
    c = resolved.get("controller") or {}
    sp = resolved.get("setpoint") or {}
    try:
        s = MpcSettings.model_validate(c.get("mpc") or {})
        period = float(sp.get("period"))
    except (TypeError, ValueError):  # not a rose, or refused elsewhere with its own message
        return 0.0, ()
    M = mpc_phases(period, s, c.get("sample_rate"))
    n = 2 * s.horizon
    sets = 2 if c.get("recovery", "none") != "none" else 1
    fields = (f"controller.mpc.horizon={s.horizon}",
              f"controller.mpc.step={mpc_step(s, c.get('sample_rate')):.3g}")
    return 8.0 * M * (n * n + 16 * n) * sets, fields
