"""LSED study figures and setpoint panels (thesis Figs 4.1-4.3, A.1-A.4).

An LSED study is a runs table (``runs.csv`` of a sweep) with the columns ``controller.kind``,
``setpoint.period``, ``status`` and ``lsed_normalized``.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from ballplate_cli.analysis.figures.style import (
    _UNSTABLE_COLOR,
    _new_figure,
    _style,
    controller_short,
    controller_styles,
    set_title,
)

__all__ = ["lsed_study_figure", "setpoint_curve_figure", "rose_points", "MEASURE_LABELS"]

#: y-axis label of each runs.csv distance column a study figure can show (log scale, metres).
MEASURE_LABELS = {"lsed_normalized": "normalized LSED [m]", "dtw_normalized": "normalized DTW [m]",
                  "frechet": "discrete Fréchet distance [m]", "max_error": "max error [m]"}

#: Size of the LSED study figure [in].
_LSED_SIZE = (8.0, 5.5)

#: Margins of the LSED study figure [in] around its axes: left (the decade labels and the
#: measure's label), bottom (the period labels and label), right and top (the one-line title).
#: Fixed, where matplotlib's constrained layout puts them at the PNG resolution for decade
#: labels of one digit (``tests/test_figures.py`` checks that both draw the same pixels):
#: computing that layout took a third of drawing the figure. Other labels (two-digit decades,
#: a long or mathtext title) are laid out by the constrained layout as before.
_LSED_LEFT, _LSED_BOTTOM, _LSED_RIGHT, _LSED_TOP = 0.6694803298611112, 0.47503588541666664, 0.04167, 0.24167


def _fixed_lsed_layout(ax, title: str) -> bool:
    """Whether the LSED figure's labels are those the fixed margins were measured for: on the
    log axis at least two whole decades are shown, all with exponents of one digit and one of
    them negative (so the widest label is a ``10^{-d}``), and the title and y label are one
    line of plain text that fits above the axes."""
    lo, hi = ax.get_ylim()
    if not (0 < lo < hi and math.isfinite(hi)):
        return False
    first, last = math.ceil(math.log10(lo) - 1e-12), math.floor(math.log10(hi) + 1e-12)
    plain = all("$" not in text and "\n" not in text for text in (title, ax.get_ylabel()))
    return last - first >= 1 and -9 <= first < 0 and last <= 9 and plain and len(title) <= 80


# study figures
# --------------------------------------------------------------------------------------------


def lsed_study_figure(df: pd.DataFrame, curve_label: str, *, figure_label: str | None = None,
                      n: int | None = None, d: int | None = None,
                      measure: str = "lsed_normalized") -> Figure:
    """Figure 4.1-style LSED study: normalized LSED (log y) against T_r for each controller.

    ``df`` holds the runs of one curve (or pass ``n``/``d`` to select them). Stable runs are
    connected markers per controller (the line breaks across unstable periods). Runs whose
    status is not ``stable`` are red ``x`` markers, at their LSED when it is finite, otherwise in
    a band along the top of the axes (one row per controller, labelled); the legend has one
    ``unstable`` entry. ``measure`` picks another distance column of ``runs.csv`` for the y axis
    (``dtw_normalized``, ``frechet``, ``max_error``; see :mod:`ballplate_cli.analysis.similarity`).
    """
    if n is not None and "setpoint.n" in df:
        df = df[df["setpoint.n"] == n]
    if d is not None and "setpoint.d" in df:
        df = df[df["setpoint.d"] == d]
    fig = _new_figure(_LSED_SIZE, constrained=False)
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
        lsed = (pd.to_numeric(sub[measure], errors="coerce").to_numpy(dtype=float)
                if measure in sub else np.full(len(sub), np.nan))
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
            # inside the axes (right end of the band), so no margin can clip it
            ax.text(0.995, yrow, controller_short(kind), transform=ax.transAxes, color=style["color"],
                    fontsize=7, va="center", ha="right",
                    bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 0.5})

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
    ax.set_ylabel(MEASURE_LABELS.get(measure, measure))
    title = f"LSED study, {curve_label}"
    if measure != "lsed_normalized":
        title = f"{MEASURE_LABELS.get(measure, measure).split(' [')[0]} study, {curve_label}"
    if figure_label:
        title = f"{figure_label} (reproduction): {title}"
    set_title(ax, title, fontsize=11)
    ax.grid(True, which="major", alpha=0.4)
    ax.grid(True, which="minor", alpha=0.15)
    if kinds:
        handles, labels = ax.get_legend_handles_labels()
        order = sorted(range(len(labels)), key=lambda j: labels[j] == "unstable")
        ax.legend([handles[j] for j in order], [labels[j] for j in order], loc="lower left",
                  fontsize=8, framealpha=0.85)
    else:
        ax.text(0.5, 0.5, "no runs", transform=ax.transAxes, ha="center", va="center")
    if _fixed_lsed_layout(ax, title):
        w, h = _LSED_SIZE
        ax.set_position([_LSED_LEFT / w, _LSED_BOTTOM / h, 1.0 - (_LSED_LEFT + _LSED_RIGHT) / w,
                         1.0 - (_LSED_BOTTOM + _LSED_TOP) / h])
    else:
        fig.set_layout_engine("constrained")
    return fig


def _ordered_kinds(col: pd.Series) -> list[str]:
    """The controllers with their own style first (registration order), then the rest by name."""
    present = list(dict.fromkeys(str(k) for k in col))
    styled = controller_styles()
    known = [k for k in styled if k in present]
    return known + sorted(k for k in present if k not in styled)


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
    set_title(ax, f"Setpoint curve: rose n = {n}, d = {d}, r = {r:g} m\n"
              rf"$\theta$ from 0 to {ang:g}$\pi$", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig
