"""Figures of a parameter fit to a rig's log (``ballplate identify``): the replayed windows over
the logged signals (:func:`fit_figure`) and the residuals (:func:`residual_figure`).

Both take plain arrays: the log's instants ``t`` (N,) [s], the logged and replayed
``measured``, ``predicted`` (N, 4) x, y [m], beta, gamma [rad] (NaN where missing or outside
every window) and the windows' first and last rows ``windows`` (W, 2).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ballplate_cli.analysis.figures.style import _new_figure

_CHANNELS = (("x", "m", 1.0), ("y", "m", 1.0), (r"$\beta$", "mrad", 1e3), (r"$\gamma$", "mrad", 1e3))


def fit_figure(t, measured, predicted, windows, title: str = "") -> Figure:
    """The replayed plant against the log: one panel per channel (x, y [m], beta, gamma
    [mrad]), the logged samples as grey dots, each window's replay as a line starting at a dot.

    Returns
    -------
    Figure
        Replay lines have ``gid`` ``"replay"``, the logged samples ``"logged"``.
    """
    t = np.asarray(t, float)
    fig = _new_figure((11.0, 7.0))
    axes = fig.subplots(4, 1, sharex=True)
    for c, (ax, (name, unit, k)) in enumerate(zip(axes, _CHANNELS)):
        ax.plot(t, k * np.asarray(measured, float)[:, c], ".", color="0.55", ms=2.0, label="logged",
                gid="logged")
        for w, (i0, i1) in enumerate(windows):
            seg = slice(int(i0), int(i1) + 1)
            ax.plot(t[seg], k * predicted[seg, c], color="tab:blue", lw=1.1, gid="replay",
                    label="replayed (one line per window)" if w == 0 else "_nolegend_")
            ax.plot(t[int(i0)], k * predicted[int(i0), c], "o", color="tab:blue", ms=2.5)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, frameon=False, ncols=2)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title or "replayed plant against the log", fontsize=11)
    return fig


def residual_figure(t, measured, predicted, title: str = "") -> Figure:
    """Replayed minus logged, per channel: against time (left) and as a histogram with the
    normal density of the same standard deviation (right); x, y in mm, beta, gamma in mrad.

    Returns
    -------
    Figure
        Residual traces have ``gid`` ``"residual"``.
    """
    t = np.asarray(t, float)
    res = np.asarray(predicted, float) - np.asarray(measured, float)
    fig = _new_figure((11.0, 7.0))
    grid = fig.add_gridspec(4, 2, width_ratios=(3.0, 1.0))
    for c, (name, unit, _) in enumerate(_CHANNELS):
        k = 1e3  # m -> mm, rad -> mrad
        unit = "mm" if unit == "m" else unit
        r = k * res[:, c]
        ok = np.isfinite(r)
        ax = fig.add_subplot(grid[c, 0])
        ax.plot(t[ok], r[ok], ".", ms=1.5, color="tab:red", gid="residual")
        ax.axhline(0.0, color="0.3", lw=0.8)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
        if c == 3:
            ax.set_xlabel("t [s]")
        hx = fig.add_subplot(grid[c, 1])
        if ok.any():
            sd = float(np.std(r[ok]))
            hx.hist(r[ok], bins=40, density=True, color="tab:red", alpha=0.6)
            if sd > 0:
                xs = np.linspace(r[ok].min(), r[ok].max(), 200)
                hx.plot(xs, np.exp(-0.5 * (xs / sd) ** 2) / (sd * np.sqrt(2 * np.pi)), color="0.2",
                        lw=1.0)
            hx.set_title(f"std {sd:.3g} {unit}", fontsize=8)
        hx.set_yticks([])
    fig.suptitle(title or "residuals: replayed minus logged", fontsize=11)
    return fig
