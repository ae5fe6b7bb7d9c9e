"""Smoothness of the plate's motion: "qualitatively pleasing behavior" (thesis Section 2.3) as numbers.

Two measures per run, over a steady-state window ``[start, end]`` (by default the last two of
four setpoint periods, the window of the LSED):

* **RMS angular jerk** of beta and gamma [rad/s^3]: the root mean square of the third time
  derivative of each plate angle. The recorded angle rates are interpolated by a C2 cubic spline
  through the solver's samples and differentiated twice, then sampled on a uniform grid.
* **Off-band energy share** of beta and gamma [-]: the plate angle is sampled uniformly over the
  window (a whole number of periods, so the setpoint's own harmonics fall on exact FFT bins), its
  mean removed, and the share of its spectral energy that lies farther than ``bins`` FFT bins from
  every frequency of the setpoint (:func:`setpoint_frequencies`). A controller whose angles move
  "in sync" with the setpoint puts almost all energy on those frequencies (share near 0); one
  whose internal states oscillate faster (the thesis on sliding mode, Section 4) does not.

:func:`smoothness_claim` states the thesis's sentence about sliding mode versus feed-forward and
integral as a claim row (claim, thesis, ours, verdict) from measured values; the values come
from runs (:func:`ballplate_cli.runner.smoothness_of_controllers` simulates the three controllers).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ballplate_cli.config.measures import SMOOTHNESS_KEYS

__all__ = ["setpoint_frequencies", "rms_angular_jerk", "offband_energy_share", "smoothness",
           "smoothness_claim", "smoothness_claim_from_runs", "smoothness_claim_runs", "SMOOTHNESS_KEYS"]

_ANGLES = {"beta": 2, "gamma": 6}


def setpoint_frequencies(setpoint: Any, rtol: float = 1e-9) -> np.ndarray:
    """The distinct positive angular frequencies of a setpoint's persistent components [rad/s].

    ``setpoint`` is a :class:`ballplate_cli.setpoints.setpoint.Setpoint` (its
    :meth:`~ballplate_cli.setpoints.setpoint.Setpoint.coefficients` form f = Re sum c_k e^{s_k t})
    or an array of complex frequencies ``s_k``. Decaying terms (the smoothing (3.3), Re s_k < 0)
    and constants (s_k = 0) are left out; ``|Im s_k|`` of the rest, sorted.
    """
    if hasattr(setpoint, "coefficients"):
        s, coef = setpoint.coefficients()
        s = s[np.any(np.abs(coef) > 0, axis=1)] if coef.size else s
    else:
        s = np.asarray(setpoint, dtype=complex)
    w = np.abs(s.imag[(np.abs(s.real) <= rtol * np.maximum(1.0, np.abs(s))) & (np.abs(s) > 0)])
    return np.unique(np.round(w, 12))


def _window_grid(t: np.ndarray, start: float, end: float, fs: float) -> np.ndarray:
    if not (math.isfinite(start) and math.isfinite(end) and end > start):
        raise ValueError(f"the window needs start < end, got [{start!r}, {end!r}]")
    if not fs > 0:
        raise ValueError(f"the sample rate fs must be > 0 Hz, got {fs!r}")
    if start < t[0] - 1e-9 or end > t[-1] + 1e-9:
        raise ValueError(f"the window [{start:g}, {end:g}] s is outside the run "
                         f"[{t[0]:g}, {t[-1]:g}] s (did the run fail early?)")
    n = int(round((end - start) * fs))
    return start + np.arange(n) * ((end - start) / n)  # end excluded: whole periods, no repeat


def load_splines() -> None:
    """Import SciPy's splines, which :func:`smoothness` fits (about 0.3 s of imports), ahead of
    the runs that measure smoothness: a sweep worker does it while it waits for its first runs
    (:func:`ballplate_cli.warmup.prepare_runs`)."""
    import scipy.interpolate  # noqa: F401


def _angle_splines(traj: Any) -> tuple[np.ndarray, Any]:
    """One cubic spline through the angles and angle rates (columns beta, beta_dot, gamma,
    gamma_dot; a single banded solve for all four, the same values as four separate splines)."""
    from scipy.interpolate import CubicSpline  # here: reading a runs table needs no scipy

    t = np.asarray(traj.t, dtype=float)
    cols = [c + k for c in _ANGLES.values() for k in (0, 1)]
    return t, CubicSpline(t, np.asarray(traj.state, dtype=float)[:, cols])


def _jerk_rms(spline: Any, tu: np.ndarray) -> dict:
    jerk = spline(tu, 2)  # second derivative of the rate splines (columns 1, 3)
    return {f"rms_jerk_{name}": float(np.sqrt(np.mean(jerk[:, 2 * i + 1] ** 2)))
            for i, name in enumerate(_ANGLES)}


def rms_angular_jerk(traj: Any, start: float, end: float, fs: float = 1000.0) -> dict:
    """RMS third derivative of beta and gamma over ``[start, end]`` [rad/s^3] (the second
    derivative of the cubic spline through the recorded angle rates, sampled at ``fs``).

    Returns ``{"rms_jerk_beta": ..., "rms_jerk_gamma": ...}``.
    """
    t, spline = _angle_splines(traj)
    return _jerk_rms(spline, _window_grid(t, start, end, fs))


def offband_energy_share(signal: np.ndarray, fs: float, frequencies: np.ndarray,
                         bins: int = 1) -> float:
    """Share of a uniformly sampled signal's energy farther than ``bins`` bins from ``frequencies``.

    Parameters
    ----------
    signal : array_like, shape (N,)
        Samples at ``fs`` over a whole number of setpoint periods (any unit).
    fs : float
        Sample rate [Hz].
    frequencies : array_like
        The setpoint's angular frequencies [rad/s].
    bins : int, optional
        Half-width of the band kept around each frequency, in FFT bins (1/(N/fs) Hz each).

    Returns
    -------
    float
        Off-band energy / total energy, the mean removed, in [0, 1] (dimensionless); 0.0 for a
        constant.
    """
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    power = np.abs(np.fft.rfft(x)) ** 2
    power[0] = 0.0
    total = float(power.sum())
    if total <= 0.0:
        return 0.0
    f_bins = np.fft.rfftfreq(x.size, d=1.0 / fs)
    df = f_bins[1] - f_bins[0] if f_bins.size > 1 else math.inf
    in_band = np.zeros(f_bins.size, dtype=bool)
    for w in np.asarray(frequencies, dtype=float):
        in_band |= np.abs(f_bins - w / (2 * math.pi)) <= (bins + 0.5) * df
    return float(power[~in_band].sum() / total)


def smoothness(traj: Any, frequencies, start: float, end: float, fs: float = 1000.0,
               bins: int = 1) -> dict:
    """Both smoothness measures of one run over ``[start, end]`` (see the module docstring).

    Parameters
    ----------
    traj : Trajectory
        A :class:`ballplate_cli.loop.trajectory.Trajectory` (``t`` [s], ``state`` (N, 8)).
    frequencies : array_like or Setpoint
        The setpoint's angular frequencies [rad/s], or the setpoint itself.
    start, end : float
        The window [s]; a whole number of setpoint periods for a clean spectrum.
    fs : float, optional
        Uniform resampling rate [Hz].
    bins : int, optional
        Band half-width around each setpoint frequency [FFT bins].

    Returns
    -------
    dict
        ``SMOOTHNESS_KEYS``: ``rms_jerk_beta``, ``rms_jerk_gamma`` [rad/s^3],
        ``offband_energy_beta``, ``offband_energy_gamma`` and ``offband_energy`` (both angles'
        energies pooled) [-].
    """
    if hasattr(frequencies, "coefficients"):
        frequencies = setpoint_frequencies(frequencies)
    t, spline = _angle_splines(traj)
    tu = _window_grid(t, start, end, fs)
    out = _jerk_rms(spline, tu)
    angles = spline(tu)
    pooled_off = pooled_total = 0.0
    for i, name in enumerate(_ANGLES):
        ang = angles[:, 2 * i]
        share = offband_energy_share(ang, fs, frequencies, bins)
        out[f"offband_energy_{name}"] = share
        energy = float(np.sum((ang - ang.mean()) ** 2))
        pooled_off += share * energy
        pooled_total += energy
    out["offband_energy"] = pooled_off / pooled_total if pooled_total > 0 else 0.0
    return {k: out[k] for k in SMOOTHNESS_KEYS}


#: The thesis's statement (Chapter 4, comparing the controllers' plate motion).
THESIS_SENTENCE = ("sliding-mode internal states oscillate at higher frequencies than the "
                   "setpoint (qualitatively unpleasant); feed-forward and integral are in sync")


def smoothness_claim(values: dict[str, dict], factor: float = 2.0, in_sync: float = 0.05) -> dict:
    """The thesis's smoothness statement as a claim row from measured values.

    Parameters
    ----------
    values : dict
        Controller kind -> :func:`smoothness` result, with ``sliding_mode``, ``feedforward`` and
        ``integral`` (stable runs of the same setpoint).
    factor : float, optional
        How many times more off-band energy share sliding mode must have than each of the others.
    in_sync : float, optional
        Largest off-band energy share that counts as "in sync" [-].

    Returns
    -------
    dict
        ``claim``, ``thesis``, ``ours``, ``verdict`` (``agree``: sliding mode has at least
        ``factor`` x the others' share and the others are in sync; ``partly``: only one of the
        two holds; ``disagree``: neither; ``n/a``: a controller is missing).
    """
    need = ("sliding_mode", "feedforward", "integral")
    row = {"claim": "sliding mode moves the plate at frequencies outside the setpoint's; "
                    "feed-forward and integral move in sync (off-band energy share of beta, gamma)",
           "thesis": THESIS_SENTENCE}
    if any(k not in values or values[k] is None for k in need):
        missing = [k for k in need if k not in values or values[k] is None]
        return {**row, "ours": "no stable run of " + ", ".join(missing), "verdict": "n/a"}
    share = {k: float(values[k]["offband_energy"]) for k in need}
    jerk = {k: math.hypot(values[k]["rms_jerk_beta"], values[k]["rms_jerk_gamma"]) for k in need}
    higher = all(share["sliding_mode"] >= factor * share[k] for k in need[1:])
    sync = all(share[k] <= in_sync for k in need[1:])
    verdict = "agree" if higher and sync else ("partly" if higher or sync else "disagree")
    ours = ("off-band energy share " + ", ".join(f"{k} {100 * share[k]:.2g} %" for k in need)
            + "; RMS angular jerk " + ", ".join(f"{k} {jerk[k]:.3g} rad/s^3" for k in need))
    return {**row, "ours": ours, "verdict": verdict}


#: The controllers the smoothness claim compares.
CLAIM_KINDS = ("sliding_mode", "feedforward", "integral")
#: The rose curve (n, d) whose runs the smoothness claim compares: the quadrifolium.
CLAIM_CURVE = (2, 1)


def smoothness_claim_runs(df, period: float = 6.0, n: int = CLAIM_CURVE[0], d: int = CLAIM_CURVE[1],
                          tol: float = 1e-6) -> dict:
    """The run of a runs table that :func:`smoothness_claim_from_runs` uses per controller.

    Controller kind -> the first stable run (a row of ``df``) of rose (n, d) at ``period`` [s],
    or ``None``; it needs the columns ``controller.kind``, ``status``, ``setpoint.n``,
    ``setpoint.d``, ``setpoint.period``, not the smoothness columns (these are what the runs
    are picked for: :func:`ballplate_cli.study.claims.measures_needed`).
    """
    import pandas as pd

    out: dict = {}
    for kind in CLAIM_KINDS:
        if not len(df):
            out[kind] = None
            continue
        sel = df[(df["controller.kind"] == kind) & (df["status"] == "stable")
                 & (pd.to_numeric(df["setpoint.n"]) == n) & (pd.to_numeric(df["setpoint.d"]) == d)
                 & ((pd.to_numeric(df["setpoint.period"]) - period).abs() <= tol)]
        out[kind] = sel.iloc[0] if len(sel) else None
    return out


def smoothness_claim_from_runs(df, period: float = 6.0, n: int = 2, d: int = 1,
                               tol: float = 1e-6, **kwargs) -> dict:
    """:func:`smoothness_claim` from a runs table that has the ``SMOOTHNESS_KEYS`` columns.

    Picks each controller's stable run of rose (n, d) at ``period`` [s] (the thesis compares the
    quadrifolium at T_r = 6 s; :func:`smoothness_claim_runs`); ``n/a`` when a controller has
    none, or its smoothness was not measured (the columns are missing or blank).
    """
    values: dict[str, dict | None] = {}
    have = all(k in df.columns for k in SMOOTHNESS_KEYS) and len(df)
    runs = smoothness_claim_runs(df, period, n, d, tol) if have else dict.fromkeys(CLAIM_KINDS)
    for kind in CLAIM_KINDS:
        row = runs[kind]
        values[kind] = None if row is None or row[list(SMOOTHNESS_KEYS)].isna().any() else \
            {k: float(row[k]) for k in SMOOTHNESS_KEYS}
    out = smoothness_claim(values, **kwargs)
    out["claim"] = f"{out['claim']} at T_r = {period:g} s"
    return out
