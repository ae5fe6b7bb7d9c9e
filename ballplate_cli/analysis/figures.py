"""Figures for single runs and LSED studies (thesis Figs 3.5-3.8, 3.12-3.14, 3.26-3.31, 4.1-4.3, A.1-A.4).

Every ``*_figure`` function takes data and returns a :class:`matplotlib.figure.Figure` built on
the Agg backend (no display is ever needed); :func:`save_figure` writes it as a PNG at 120 dpi,
atomically (temporary file in the target directory, then :func:`os.replace`), and closes it.

Inputs
------
* A *trajectory* is any object with the attributes of :class:`ballplate_cli.loop.trajectory.Trajectory`:
  ``t`` (N,) [s]; ``state`` (N, 8) ``[x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot]``;
  ``torque`` (N, 2) applied (saturated) ``[T_beta, T_gamma]`` [N m]; ``torque_ff`` (N, 2) the
  feed-forward / nullifying torque T-hat; ``torque_fb`` (N, 2) the error-feedback / switching
  torque T-tilde; ``setpoint`` (N, 8) the smoothed setpoint vector in state order; ``desired``
  (N, 2) the un-smoothed desired ``[x_d, y_d]``; ``sliding`` (N, 2) ``[s1, s2]``; ``status``;
  ``failure_time``; ``meta`` (dict with ``controller``, ``plant``, ``setpoint``, ``torque_max``,
  ``half_width``, ...).
* An LSED study is a runs table (``runs.csv`` of a sweep) with the columns ``controller.kind``,
  ``setpoint.period``, ``status`` and ``lsed_normalized``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from ballplate_cli.atomic import atomic_write  # noqa: E402

__all__ = [
    "CONTROLLER_STYLES",
    "controller_label",
    "save_figure",
    "time_series_figure",
    "ball_path_figure",
    "sliding_figure",
    "lsed_study_figure",
    "setpoint_curve_figure",
    "rose_points",
]

#: Colour, marker and display name per controller kind (fixed, so every study looks the same).
CONTROLLER_STYLES: dict[str, dict[str, str]] = {
    "integral": {"color": "tab:blue", "marker": "o", "label": "FSFB with integral action"},
    "sliding_mode": {"color": "tab:green", "marker": "s", "label": "SISO sliding mode"},
    "feedforward": {"color": "tab:purple", "marker": "^", "label": "FSFB with feed forward"},
}
_EXTRA_STYLES = [("tab:orange", "D"), ("tab:brown", "v"), ("tab:pink", "P"), ("tab:olive", "*")]
_UNSTABLE_COLOR = "red"
_DPI = 120


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def controller_label(kind: str) -> str:
    """Human-readable name of a controller kind (the kind itself when unknown)."""
    return CONTROLLER_STYLES.get(str(kind), {}).get("label", str(kind))


def _style(kind: str, index: int) -> dict[str, str]:
    if kind in CONTROLLER_STYLES:
        return CONTROLLER_STYLES[kind]
    color, marker = _EXTRA_STYLES[index % len(_EXTRA_STYLES)]
    return {"color": color, "marker": marker, "label": str(kind)}


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG (dpi 120) to ``path`` atomically and close it; return the path."""
    try:
        path = atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=_DPI))
    finally:
        _close(fig)
    return path


def _close(fig: Figure) -> None:
    # Figures here are created with Figure() directly (not pyplot), so there is no global
    # registry to clean; dropping the canvas reference is enough. Kept as a hook.
    fig.clf()


def _new_figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    # Attach an Agg canvas so the figure can be drawn and saved without pyplot.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    return fig


def _meta(traj: Any) -> dict:
    meta = getattr(traj, "meta", None)
    return meta if isinstance(meta, dict) else {}


def _find_key(obj: Any, key: str) -> Any:
    """First value stored under ``key`` anywhere in a nested dict (depth-first), else None."""
    if isinstance(obj, dict):
        if key in obj and obj[key] is not None:
            return obj[key]
        for v in obj.values():
            found = _find_key(v, key)
            if found is not None:
                return found
    return None


def _fmt_num(v: Any) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isfinite(f) and f == int(f):
        return str(int(f))
    return f"{f:g}"


def _setpoint_text(sp: Any) -> str:
    if not isinstance(sp, dict):
        return str(sp) if sp is not None else "setpoint ?"
    kind = sp.get("kind", "?")
    parts = [str(kind)]
    if kind == "rose":
        if sp.get("n") is not None and sp.get("d") is not None:
            parts.append(f"n={_fmt_num(sp['n'])} d={_fmt_num(sp['d'])}")
        if sp.get("r") is not None:
            parts.append(f"r={_fmt_num(sp['r'])} m")
        if sp.get("period") is not None:
            parts.append(f"T_r={_fmt_num(sp['period'])} s")
    else:
        for k, v in sp.items():
            if k != "kind" and not isinstance(v, (dict, list)) and v is not None:
                parts.append(f"{k}={_fmt_num(v)}")
    return ", ".join(parts)


def _controller_text(meta: dict) -> str:
    c = meta.get("controller", "?")
    if isinstance(c, dict):
        c = c.get("kind", "?")
    return controller_label(str(c))


def _controller_kind(meta: dict) -> str:
    c = meta.get("controller", "")
    return str(c.get("kind", "") if isinstance(c, dict) else c)


def _robust_ylim(ax, values: np.ndarray) -> None:
    """Keep a short spike (e.g. at the failure instant) from flattening the rest of a panel."""
    v = np.abs(values[np.isfinite(values)])
    if v.size < 10:
        return
    q = float(np.percentile(v, 99.0))
    if q > 0 and v.max() > 4.0 * q:
        ax.set_ylim(-1.3 * q, 1.3 * q)
        ax.text(0.01, 0.03, f"clipped: peak |value| {v.max():.3g}", transform=ax.transAxes,
                fontsize=7, color="0.3", ha="left", va="bottom")


def _plant_text(meta: dict) -> str:
    p = meta.get("plant", "?")
    if isinstance(p, dict):
        p = p.get("model", "?")
    return f"{p} plant"


def _title(traj: Any, what: str) -> str:
    meta = _meta(traj)
    status = getattr(traj, "status", "?")
    line1 = f"{what}: {_controller_text(meta)}, {_plant_text(meta)}"
    line2 = f"{_setpoint_text(meta.get('setpoint'))} | status: {status}"
    if status != "stable" and getattr(traj, "failure_time", None) is not None:
        line2 += f" at t = {float(traj.failure_time):.3g} s"
    return line1 + "\n" + line2


def _mark_failure(ax, traj: Any, note: bool = False) -> None:
    status = getattr(traj, "status", "stable")
    ft = getattr(traj, "failure_time", None)
    if status == "stable" or ft is None or not np.isfinite(ft):
        return
    ax.axvline(float(ft), color=_UNSTABLE_COLOR, lw=1.2, ls=":", zorder=5)
    if note:
        ax.text(
            float(ft), 0.03, f" {status} at {float(ft):.3g} s", color=_UNSTABLE_COLOR,
            transform=blended_transform_factory(ax.transData, ax.transAxes),
            ha="left", va="bottom", fontsize=8,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1.0},
        )


# --------------------------------------------------------------------------------------------
# single-run figures
# --------------------------------------------------------------------------------------------


def time_series_figure(traj: Any) -> Figure:
    """Response panels in the style of Figs 3.5-3.7 / 3.26-3.29, x axis (left) and y axis (right).

    Rows: ball position with the smoothed setpoint (and the un-smoothed desired curve dashed);
    plate angle with its setpoint; applied torque with the saturation limits dashed; feed-forward
    (T-hat) and feedback (T-tilde) torques; tracking error e = x_s - x. A dotted red line marks
    ``failure_time`` when the run is not stable.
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

    if _controller_kind(meta) == "sliding_mode":
        ff_name, fb_name = "nullifying", "switching"
    else:
        ff_name, fb_name = "feed-forward", "feedback"

    fig = _new_figure((12.0, 11.0))
    axes = fig.subplots(5, 2, sharex=True, squeeze=False)
    axis_spec = [
        # (pos idx, angle idx, torque col, pos name, angle name, torque subscript)
        (0, 2, 0, "x", r"\beta", r"\beta"),
        (4, 6, 1, "y", r"\gamma", r"\gamma"),
    ]
    for col, (ip, ia, it, pn, an, ts) in enumerate(axis_spec):
        ax = axes[0, col]
        ax.plot(t, st[:, ip], color="tab:blue", lw=1.3, label=f"${pn}$")
        ax.plot(t, sp[:, ip], color="tab:red", lw=1.0, label=f"${pn}_s$ (smoothed)")
        if des.ndim == 2 and des.shape[1] > it:
            ax.plot(t, des[:, it], color="k", lw=0.9, ls="--", alpha=0.7, label=f"${pn}_d$ (desired)")
        ax.set_ylabel(f"${pn}$ [m]")
        ax.set_title(f"{'x' if col == 0 else 'y'} axis (system {col + 1})", fontsize=10)

        ax = axes[1, col]
        ax.plot(t, st[:, ia], color="tab:blue", lw=1.3, label=f"${an}$")
        ax.plot(t, sp[:, ia], color="tab:red", lw=1.0, ls="--", label=f"${an}_s$")
        ax.set_ylabel(f"${an}$ [rad]")

        ax = axes[2, col]
        ax.plot(t, tq[:, it], color="tab:blue", lw=1.2, label=f"$T_{{{ts}}}$ (applied)")
        if tmax is not None and np.isfinite(float(tmax)):
            for sgn in (1.0, -1.0):
                ax.axhline(sgn * float(tmax), color="k", lw=0.9, ls="--",
                           label="torque limit" if sgn > 0 else None)
        ax.set_ylabel(f"$T_{{{ts}}}$ [N m]")

        ax = axes[3, col]
        ax.plot(t, tff[:, it], color="tab:red", lw=1.0, ls="--", label=rf"$\hat T_{{{ts}}}$ ({ff_name})")
        ax.plot(t, tfb[:, it], color="tab:green", lw=1.1, label=rf"$\tilde T_{{{ts}}}$ ({fb_name})")
        ax.set_ylabel(r"$\hat T, \tilde T$ [N m]")
        _robust_ylim(ax, np.concatenate([tff[:, it], tfb[:, it]]))

        ax = axes[4, col]
        ax.plot(t, sp[:, ip] - st[:, ip], color="tab:blue", lw=1.2, label=f"$e_{pn} = {pn}_s - {pn}$")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"$e_{pn}$ [m]")
        ax.set_xlabel("t [s]")

        for row in range(5):
            a = axes[row, col]
            _mark_failure(a, traj, note=(row == 0))
            a.grid(True, alpha=0.3)
            a.legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.suptitle(_title(traj, "Response"), fontsize=11)
    return fig


def ball_path_figure(traj: Any) -> Figure:
    """Ball path on the plate (Figs 3.8, 3.13, 3.30): plate outline, desired curve, response, start."""
    st = np.asarray(traj.state, dtype=float)
    des = np.asarray(traj.desired, dtype=float)
    meta = _meta(traj)
    hw = float(meta.get("half_width", 0.25) or 0.25)

    fig = _new_figure((6.5, 6.8))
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
    pad = 0.05 * hw
    ax.set_xlim(-hw - pad, hw + pad)
    ax.set_ylim(-hw - pad, hw + pad)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    ax.set_title(_title(traj, "Ball path"), fontsize=10)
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
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(_title(traj, "Sliding variables"), fontsize=11)
    return fig


# --------------------------------------------------------------------------------------------
# study figures
# --------------------------------------------------------------------------------------------


def lsed_study_figure(df: pd.DataFrame, curve_label: str, *, figure_label: str | None = None,
                      n: int | None = None, d: int | None = None) -> Figure:
    """Figure 4.1-style LSED study: normalized LSED (log y) against T_r for each controller.

    ``df`` holds the runs of one curve (or pass ``n``/``d`` to select them). Stable runs are
    connected markers per controller (the line breaks across unstable periods). Runs whose
    status is not ``stable`` are red ``x`` markers, at their LSED when it is finite, otherwise in
    a band along the top of the axes (one row per controller, labelled); the legend has one
    ``unstable`` entry.
    """
    if n is not None and "setpoint.n" in df:
        df = df[df["setpoint.n"] == n]
    if d is not None and "setpoint.d" in df:
        df = df[df["setpoint.d"] == d]
    fig = _new_figure((8.0, 5.5))
    ax = fig.add_subplot(1, 1, 1)
    ax.set_yscale("log")
    top = blended_transform_factory(ax.transData, ax.transAxes)

    kinds = _ordered_kinds(df["controller.kind"]) if len(df) else []
    finite_vals: list[float] = []
    unstable_label_used = False
    for i, kind in enumerate(kinds):
        sub = df[df["controller.kind"] == kind].sort_values("setpoint.period")
        style = _style(kind, i)
        period = sub["setpoint.period"].to_numpy(dtype=float)
        lsed = pd.to_numeric(sub["lsed_normalized"], errors="coerce").to_numpy(dtype=float)
        stable = (sub["status"] == "stable").to_numpy()
        ok = stable & np.isfinite(lsed) & (lsed > 0)
        y = np.where(ok, lsed, np.nan)  # NaN breaks the connecting line at unstable periods
        ax.plot(period, y, color=style["color"], marker=style["marker"], ms=5, lw=1.3,
                label=style["label"])
        finite_vals.extend(lsed[ok].tolist())

        bad = ~stable
        fin_bad = bad & np.isfinite(lsed) & (lsed > 0)
        inf_bad = bad & ~fin_bad
        lab = "unstable" if not unstable_label_used else "_nolegend_"
        if fin_bad.any():
            ax.plot(period[fin_bad], lsed[fin_bad], ls="none", marker="x", ms=8, mew=2,
                    color=_UNSTABLE_COLOR, label=lab, zorder=6)
            unstable_label_used = True
            lab = "_nolegend_"
            finite_vals.extend(lsed[fin_bad].tolist())
        if inf_bad.any():
            yrow = 0.965 - 0.045 * i
            ax.plot(period[inf_bad], np.full(inf_bad.sum(), yrow), ls="none", marker="x", ms=8,
                    mew=2, color=_UNSTABLE_COLOR, label=lab, transform=top, clip_on=False,
                    zorder=6)
            unstable_label_used = True
            ax.text(1.005, yrow, _short(kind), transform=ax.transAxes, color=style["color"],
                    fontsize=7, va="center", ha="left")

    if finite_vals:
        lo, hi = min(finite_vals), max(finite_vals)
        ax.set_ylim(lo / 3.0, hi * 30.0)  # headroom for the top band of unstable markers
    else:
        ax.set_ylim(1e-6, 1.0)
    if len(df):
        p = df["setpoint.period"].to_numpy(dtype=float)
        span = max(p.max() - p.min(), 1.0)
        ax.set_xlim(p.min() - 0.03 * span, p.max() + 0.03 * span)
    ax.set_xlabel("$T_r$, time to trace the curve once [s]")
    ax.set_ylabel("normalized LSED [m]")
    title = f"LSED study, {curve_label}"
    if figure_label:
        title = f"{figure_label} (reproduction): {title}"
    ax.set_title(title, fontsize=11)
    ax.grid(True, which="major", alpha=0.4)
    ax.grid(True, which="minor", alpha=0.15)
    if kinds:
        handles, labels = ax.get_legend_handles_labels()
        order = sorted(range(len(labels)), key=lambda j: labels[j] == "unstable")
        ax.legend([handles[j] for j in order], [labels[j] for j in order], loc="lower left",
                  fontsize=8, framealpha=0.85)
    else:
        ax.text(0.5, 0.5, "no runs", transform=ax.transAxes, ha="center", va="center")
    return fig


def _short(kind: str) -> str:
    return {"integral": "integral", "sliding_mode": "sliding", "feedforward": "feed-fwd"}.get(kind, kind)


def _ordered_kinds(col: pd.Series) -> list[str]:
    present = list(dict.fromkeys(str(k) for k in col))
    known = [k for k in CONTROLLER_STYLES if k in present]
    return known + sorted(k for k in present if k not in CONTROLLER_STYLES)


def _rose_closing_angle(n: int, d: int) -> float:
    """Angle over which the rose r cos(k theta), k = n/d, closes (n/d reduced first).

    pi*d when n*d is odd, else 2*pi*d. Private: the setpoint module owns the public version.
    """
    n, d = int(n), int(d)
    if n <= 0 or d <= 0:
        raise ValueError(f"rose n and d must be positive integers, got n={n}, d={d}")
    g = math.gcd(n, d)
    n, d = n // g, d // g
    return math.pi * d if (n * d) % 2 == 1 else 2.0 * math.pi * d


def rose_points(n: int, d: int, r: float, num: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of the rose r cos(k theta), k = n/d, over one closed trace (ERRATA item 1)."""
    k = n / d
    theta = np.linspace(0.0, _rose_closing_angle(n, d), num)
    x = r / 2.0 * (np.cos((k + 1) * theta) + np.cos((k - 1) * theta))
    y = r / 2.0 * (np.sin((k + 1) * theta) - np.sin((k - 1) * theta))
    return x, y


def setpoint_curve_figure(n: int, d: int, r: float) -> Figure:
    """Rose-curve setpoint panel of Figs A.3a / A.4a (ERRATA item 1 rose, one closed trace)."""
    x, y = rose_points(n, d, r)
    fig = _new_figure((5.5, 5.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(x, y, color="tab:red", lw=1.4, label="desired path")
    ax.plot(x[0], y[0], "o", mfc="none", mec="k", ms=8, mew=1.5, label=r"start ($\theta = 0$)")
    ax.set_aspect("equal", adjustable="box")
    lim = 1.1 * r
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.axhline(0, color="0.6", lw=0.6)
    ax.axvline(0, color="0.6", lw=0.6)
    ax.set_xlabel("$x_d$ [m]")
    ax.set_ylabel("$y_d$ [m]")
    ang = _rose_closing_angle(n, d) / math.pi
    ax.set_title(f"Setpoint curve: rose n = {n}, d = {d}, r = {r:g} m\n"
                 rf"$\theta$ from 0 to {ang:g}$\pi$", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig
