"""Single-run figures (thesis Figs 3.5-3.8, 3.12-3.14, 3.26-3.31).

Every ``*_figure`` function takes a *trajectory*: any object with the attributes of
:class:`ballplate_cli.loop.trajectory.Trajectory`: ``t`` (N,) [s]; ``state`` (N, 8)
``[x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot]``; ``torque`` (N, 2) applied (saturated)
``[T_beta, T_gamma]`` [N m]; ``torque_ff`` (N, 2) the feed-forward / nullifying torque T-hat;
``torque_fb`` (N, 2) the error-feedback / switching torque T-tilde; ``setpoint`` (N, 8) the
smoothed setpoint vector in state order; ``desired`` (N, 2) the un-smoothed desired
``[x_d, y_d]``; ``sliding`` (N, 2) ``[s1, s2]``; ``status``; ``failure_time``; ``meta`` (dict with
``controller``, ``plant``, ``setpoint``, ``torque_max``, ``half_width``, ...).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ballplate_cli.analysis.figures.style import (
    _UNSTABLE_COLOR,
    _controller_kind,
    _find_key,
    _mark_failure,
    _meta,
    _new_figure,
    _robust_ylim,
    _title,
    set_title,
    torque_split_names,
)

__all__ = ["time_series_figure", "ball_path_figure", "sliding_figure", "steady_state_window"]

# single-run figures
# --------------------------------------------------------------------------------------------


def steady_state_window(traj: Any) -> tuple[float, float] | None:
    """The LSED's steady-state window [s] of a run, from its metadata (None without a period).

    The last ``n_periods - discard_periods`` setpoint periods: ``[discard * T_r, t_end]`` with
    ``discard_periods`` from the run's metrics settings (2 when not recorded).
    """
    meta = _meta(traj)
    sp = meta.get("setpoint")
    period = sp.get("period") if isinstance(sp, dict) else None
    if period is None:
        return None
    disc = _find_key(meta, "discard_periods")
    disc = 2.0 if disc is None else float(disc)
    end = float(meta.get("duration") or np.asarray(traj.t, dtype=float)[-1])
    start = disc * float(period)
    return (start, end) if start < end else None


def _reference(meta: dict) -> str:
    ref = _find_key(meta, "reference")
    return "smoothed" if ref == "smoothed" else "desired"


#: Layout of the time-series figure [in]: left edge of the panels, panel width, gap between the
#: two columns (the left column's legends and the right one's labels), top band (title and
#: column titles), bottom band (the time axis) and gap between rows. Fixed, where the
#: constrained layout found them: computing that layout cost about half of drawing the figure.
_TS_LEFT, _TS_WIDTH, _TS_GAP, _TS_TOP, _TS_BOTTOM, _TS_ROW_GAP = 0.86, 4.1, 2.89, 0.69, 0.49, 0.13


def _time_series_grid(fig: Figure, rows: int) -> dict:
    """``gridspec_kw`` placing the ``rows`` x 2 time-series panels (:data:`_TS_LEFT` ...) on
    ``fig``."""
    w, h = fig.get_size_inches()
    panel = (h - _TS_TOP - _TS_BOTTOM - (rows - 1) * _TS_ROW_GAP) / rows
    return {"left": _TS_LEFT / w, "right": (_TS_LEFT + 2 * _TS_WIDTH + _TS_GAP) / w,
            "wspace": _TS_GAP / _TS_WIDTH, "top": 1.0 - _TS_TOP / h, "bottom": _TS_BOTTOM / h,
            "hspace": _TS_ROW_GAP / panel}


def time_series_figure(traj: Any, lsed: float | None = None) -> Figure:
    """Response panels in the style of Figs 3.5-3.7 / 3.26-3.29, x axis (left) and y axis (right).

    Rows: ball position with the smoothed setpoint (and the un-smoothed desired curve dashed);
    plate angle with its setpoint; applied torque with the saturation limits dashed; feed-forward
    (T-hat) and feedback (T-tilde) torques, a row shown only when T-hat is not identically zero
    (the integral controller has none); tracking error against the LSED's reference (the desired
    curve, e = x_d - x, unless the run's ``metrics.reference`` is ``smoothed``). The LSED's
    steady-state window is shaded, the normalized LSED ``lsed`` [m] (or ``meta['lsed_normalized']``)
    is in the title, a dotted red line marks ``failure_time`` when the run is not stable, and the
    legends sit outside the panels.
    """
    t = np.asarray(traj.t, dtype=float)
    st = np.asarray(traj.state, dtype=float)
    sp = np.asarray(traj.setpoint, dtype=float)
    des = np.asarray(traj.desired, dtype=float)
    tq = np.asarray(traj.torque, dtype=float)
    tff = np.asarray(traj.torque_ff, dtype=float)
    tfb = np.asarray(traj.torque_fb, dtype=float)
    meta = _meta(traj)
    tmax = meta.get("torque_max")
    has_des = des.ndim == 2 and des.shape[1] == 2 and len(des) == len(t)
    use_des = has_des and _reference(meta) == "desired"
    show_split = bool(np.any(np.abs(tff[np.isfinite(tff)]) > 0))

    ff_name, fb_name = torque_split_names(_controller_kind(meta))

    n_rows = 5 if show_split else 4
    fig = _new_figure((14.0, 2.2 * n_rows + 0.6), constrained=False)
    axes = fig.subplots(n_rows, 2, sharex=True, squeeze=False, gridspec_kw=_time_series_grid(fig, n_rows))
    window = steady_state_window(traj)
    axis_spec = [
        # (pos idx, angle idx, torque col, pos name, angle name, torque subscript)
        (0, 2, 0, "x", r"\beta", r"\beta"),
        (4, 6, 1, "y", r"\gamma", r"\gamma"),
    ]
    for col, (ip, ia, it, pn, an, ts) in enumerate(axis_spec):
        ax = axes[0, col]
        ax.plot(t, st[:, ip], color="tab:blue", lw=1.3, label=f"${pn}$")
        ax.plot(t, sp[:, ip], color="tab:red", lw=1.0, label=f"${pn}_s$ (smoothed)")
        if has_des:
            ax.plot(t, des[:, it], color="k", lw=0.9, ls="--", alpha=0.7, label=f"${pn}_d$ (desired)")
        ax.set_ylabel(f"${pn}$ [m]")
        set_title(ax, f"{'x' if col == 0 else 'y'} axis (system {col + 1})", fontsize=10)

        ax = axes[1, col]
        ax.plot(t, st[:, ia], color="tab:blue", lw=1.3, label=f"${an}$")
        if np.any(sp[:, ia] != 0.0):  # the integral controller has no angle setpoint
            ax.plot(t, sp[:, ia], color="tab:red", lw=1.0, ls="--", label=f"${an}_s$")
        ax.set_ylabel(f"${an}$ [rad]")

        ax = axes[2, col]
        ax.plot(t, tq[:, it], color="tab:blue", lw=1.2, label=f"$T_{{{ts}}}$ (applied)")
        if tmax is not None and np.isfinite(float(tmax)):
            for sgn in (1.0, -1.0):
                ax.axhline(sgn * float(tmax), color="k", lw=0.9, ls="--",
                           label="torque limit" if sgn > 0 else None)
        ax.set_ylabel(f"$T_{{{ts}}}$ [N m]")

        if show_split:
            ax = axes[3, col]
            ax.plot(t, tff[:, it], color="tab:red", lw=1.0, ls="--",
                    label=rf"$\hat T_{{{ts}}}$ ({ff_name})")
            ax.plot(t, tfb[:, it], color="tab:green", lw=1.1,
                    label=rf"$\tilde T_{{{ts}}}$ ({fb_name})")
            ax.set_ylabel(r"$\hat T, \tilde T$ [N m]")
            _robust_ylim(ax, np.concatenate([tff[:, it], tfb[:, it]]))

        ax = axes[n_rows - 1, col]
        if use_des:
            err, lab = des[:, it] - st[:, ip], f"$e_{pn} = {pn}_d - {pn}$ (desired, as the LSED)"
        else:
            err, lab = sp[:, ip] - st[:, ip], f"$e_{pn} = {pn}_s - {pn}$ (smoothed, as the LSED)"
        ax.plot(t, err, color="tab:blue", lw=1.2, label=lab)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"$e_{pn}$ [m]")
        ax.set_xlabel("t [s]")
        if window is not None:
            _robust_ylim(ax, err[t >= window[0]] if np.any(t >= window[0]) else err)

        for row in range(n_rows):
            a = axes[row, col]
            if window is not None:
                a.axvspan(*window, color="0.92", zorder=0,
                          label="LSED window" if row == 0 else None)
            _mark_failure(a, traj, note=(row == 0))
            a.grid(True, alpha=0.3)
            a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False,
                     borderaxespad=0.0)
    title = _title(traj, "Response")
    value = lsed if lsed is not None else meta.get("lsed_normalized")
    if value is not None and np.isfinite(float(value)):
        title += f" | normalized LSED {float(value):.3e} m"
    fig.suptitle(title, fontsize=11)
    return fig


def ball_path_figure(traj: Any) -> Figure:
    """Ball path on the plate (Figs 3.8, 3.13, 3.30): plate outline, desired curve, response, start."""
    st = np.asarray(traj.state, dtype=float)
    des = np.asarray(traj.desired, dtype=float)
    meta = _meta(traj)
    hw = float(meta.get("half_width", 0.25) or 0.25)

    fig = _new_figure((8.5, 6.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([-hw, hw, hw, -hw, -hw], [-hw, -hw, hw, hw, -hw], color="0.3", lw=1.5, label="plate edge")
    if des.ndim == 2 and des.shape[1] >= 2:
        ax.plot(des[:, 0], des[:, 1], color="tab:red", lw=1.0, ls="--", label="desired path", zorder=3)
    ax.plot(st[:, 0], st[:, 4], color="tab:blue", lw=1.1, label="ball path (response)")
    ax.plot(st[0, 0], st[0, 4], "o", ms=8, mfc="none", mec="k", mew=1.5, label="start")
    status = getattr(traj, "status", "stable")
    if status != "stable":
        ax.plot(st[-1, 0], st[-1, 4], "x", ms=10, color=_UNSTABLE_COLOR, mew=2, label=f"end ({status})")
    else:
        ax.plot(st[-1, 0], st[-1, 4], "s", ms=5, color="tab:blue", label="end")
    ax.set_aspect("equal", adjustable="box")
    # the whole plate, and the ball's last point when it left the plate (up to twice the plate)
    reach = np.abs(st[np.all(np.isfinite(st[:, [0, 4]]), axis=1)][:, [0, 4]])
    far = min(float(reach.max()) if reach.size else hw, 2.0 * hw)
    lim = max(hw, far) * 1.05
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    set_title(ax, _title(traj, "Ball path"), fontsize=10)
    return fig


def sliding_figure(traj: Any) -> Figure:
    """Sliding variables s1, s2 against time (Figs 3.14, 3.19) with the boundary layer +-BL_size."""
    t = np.asarray(traj.t, dtype=float)
    s = np.asarray(traj.sliding, dtype=float)
    meta = _meta(traj)
    bl = _find_key(meta, "bl_size")
    fig = _new_figure((10.0, 6.0))
    axes = fig.subplots(2, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        ax.plot(t, s[:, i], color="tab:blue", lw=1.1, label=f"$s_{i + 1}$")
        if bl is not None and np.isfinite(float(bl)):
            for sgn in (1.0, -1.0):
                ax.axhline(sgn * float(bl), color="k", ls="--", lw=0.9,
                           label=rf"$\pm BL_{{size}}$ = {float(bl):g}" if sgn > 0 else None)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel(f"$s_{i + 1}$ [m/s]")
        _mark_failure(ax, traj, note=(i == 0))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(_title(traj, "Sliding variables"), fontsize=11)
    return fig


# --------------------------------------------------------------------------------------------
