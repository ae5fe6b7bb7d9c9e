"""Figures that compare runs: any column of a sweep's ``runs.csv`` against another
(:func:`runs_plot_figure`, ``ballplate plot``) and the trajectories of several ``simulate``
folders overlaid (:func:`compare_figure`, ``ballplate compare``).

Bad input raises :class:`ComparisonInputError` (a :class:`ValueError`) whose message is one
line; ``option`` names what caused it (``x``, ``y``, ``hue`` or a folder) so the CLI can blame
the option.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ballplate_cli.analysis.figures.style import _UNSTABLE_COLOR, _new_figure, _style
from ballplate_cli.config.fields import is_label_field
from ballplate_cli.errors import plural

__all__ = ["ComparisonInputError", "RunFolder", "LoggedRun", "runs_plot_figure", "load_run_folders",
           "load_compared", "differing_fields", "compare_figure"]

_LINESTYLES = ("-", "--", ":", "-.")
_COMPARE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                   "tab:pink", "tab:gray", "tab:olive", "tab:cyan")
#: Config fields that differ between folders without describing the run.
_IGNORED_FIELDS = ("output.",)


class ComparisonInputError(ValueError):
    """Bad input for a comparison figure; ``option`` is what caused it, the message one line."""

    def __init__(self, option: str, message: str):
        super().__init__(message)
        self.option = option


# --------------------------------------------------------------------------------------------
# ballplate plot: one runs.csv
# --------------------------------------------------------------------------------------------


def _check_column(df: pd.DataFrame, option: str, name: str) -> None:
    if name in df.columns:
        return
    close = difflib.get_close_matches(name, [str(c) for c in df.columns], n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise ComparisonInputError(option, f"unknown column {name!r}{hint}; columns: "
                               + ", ".join(str(c) for c in df.columns))


def _varying_config_fields(df: pd.DataFrame, exclude: Sequence[str]) -> list[str]:
    """Dotted config columns (``controller.kind``, ...) that take more than one value; a run's
    folder (``output.dir``) is not one of them."""
    return [c for c in df.columns if "." in str(c) and c not in exclude and not is_label_field(c)
            and df[c].astype(str).nunique(dropna=False) > 1]


def _sorted_values(col: pd.Series) -> list:
    vals = list(pd.unique(col))
    try:
        return sorted(vals)
    except TypeError:
        return sorted(vals, key=str)


def runs_plot_figure(runs: pd.DataFrame | str | os.PathLike, x: str, y: str,
                     hue: str | None = None, log: bool = False) -> Figure:
    """Column ``y`` of a sweep's runs table against column ``x``, one series per ``hue`` value.

    Parameters
    ----------
    runs : DataFrame or path
        A ``runs.csv`` of ``ballplate sweep`` / ``study`` (or the DataFrame of
        ``ballplate_cli.sweep``): one row per run, a ``status`` column and the swept config
        fields as dotted columns.
    x, y : str
        Column names, e.g. ``setpoint.period`` [s] and ``lsed_normalized`` [m].
    hue : str, optional
        Column whose values get one colour each (the controller styles for
        ``controller.kind``).
    log : bool
        Logarithmic y axis.

    Returns
    -------
    Figure
        Stable runs (status ``stable`` and a finite ``y``) are one connected line per series.
        Every other dotted config column that varies (e.g. ``setpoint.n`` in a study over several
        curves) splits a hue's runs further, drawn with another line style, so a line never
        joins runs of different configs. Runs that are not stable are ``x`` marks in their
        series' colour: at their ``y`` when it is finite, otherwise (an unstable run has no LSED)
        in a strip below the axes, one row per series, at their ``x``; one legend entry explains
        the marks. Lines have ``gid`` ``"series"``, the marks ``"unstable"``.
        The legend sits to the right of the axes.

    Raises
    ------
    ComparisonInputError
        ``option`` ``x`` / ``y`` / ``hue`` for a column that is not in the table (message with
        "did you mean" and the columns), ``y`` for a column without a number in it.
    """
    df = pd.read_csv(runs) if isinstance(runs, (str, os.PathLike)) else runs.copy()
    for option, name in (("x", x), ("y", y), ("hue", hue)):
        if name is not None:
            _check_column(df, option, name)
    yv = pd.to_numeric(df[y], errors="coerce")
    if df[y].notna().any() and not yv.notna().any():
        raise ComparisonInputError("y", f"column {y!r} is not numeric")
    stable = df["status"].astype(str).eq("stable") if "status" in df else pd.Series(True, df.index)
    df = df.assign(_y=yv, _stable=stable)
    split = _varying_config_fields(df, [x, y] + ([hue] if hue else []))

    fig = _new_figure((8.5, 5.6))
    grid = fig.add_gridspec(2, 1, height_ratios=(7.0, 1.0))
    ax = fig.add_subplot(grid[0])
    strip = fig.add_subplot(grid[1], sharex=ax)  # runs without a value, one row per series
    if log:
        ax.set_yscale("log")
    hue_values = _sorted_values(df[hue]) if hue else [None]
    split_values = (sorted({tuple(map(str, r)) for r in df[split].itertuples(index=False)})
                    if split else [()])
    row = 0
    for i, hv in enumerate(hue_values):
        in_hue = df[hue].eq(hv) if hue else pd.Series(True, df.index)
        style = _style(str(hv), i) if hue == "controller.kind" else {
            "color": _COMPARE_COLORS[i % len(_COMPARE_COLORS)], "marker": "o"}
        for j, sv in enumerate(split_values):
            sel = in_hue.copy()
            for col, v in zip(split, sv):
                sel &= df[col].astype(str).eq(v)
            sub = df[sel].sort_values(x)
            if sub.empty:
                continue
            head = (str(hv) if not split else f"{hue}={hv}") if hue else None
            parts = ([head] if hue else []) + [f"{c}={v}" for c, v in zip(split, sv)]
            good = sub[sub["_stable"] & np.isfinite(sub["_y"])]
            if log:
                good = good[good["_y"] > 0]
            kw = {"color": style["color"], "ls": _LINESTYLES[j % len(_LINESTYLES)]}
            ax.plot(good[x], good["_y"], marker=style["marker"], ms=4, lw=1.3,
                    label=", ".join(parts) or y, gid="series", **kw)
            bad = sub.drop(index=good.index)
            finite = bad[np.isfinite(bad["_y"]) & ((bad["_y"] > 0) if log else True)]
            missing = bad.drop(index=finite.index)
            if not finite.empty:
                ax.plot(finite[x], finite["_y"], ls="none", marker="x", ms=7, mew=1.5,
                        color=style["color"], gid="unstable")
            if not missing.empty:
                strip.plot(missing[x], np.full(len(missing), row), ls="none", marker="x", ms=6,
                           mew=1.5, color=style["color"], gid="unstable")
                row += 1
    n_bad = int((~df["_stable"]).sum())
    if n_bad:  # one legend entry explaining the x markers
        ax.plot([], [], ls="none", marker="x", color="0.3", mew=1.5,
                label=f"not stable ({plural(n_bad, 'run')}): x; without a value: in the strip")
    grid.set_height_ratios((7.0, min(3.5, 0.5 + 0.3 * row)))
    strip.set_ylim(-0.7, max(row, 1) - 0.3)
    strip.set_yticks([])
    strip.set_ylabel("not\nstable", rotation=0, ha="right", va="center", fontsize=8,
                     color=_UNSTABLE_COLOR)
    strip.grid(True, axis="x", alpha=0.3)
    strip.set_xlabel(x)
    ax.tick_params(labelbottom=False)
    ax.set_ylabel(y + (" (log)" if log else ""))
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"{y} against {x}: {len(df)} runs, {len(df) - n_bad} stable"
                 + (f"\nlines split by {', '.join(split)}" if split else ""), fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False,
                  title=hue, title_fontsize=8)
    return fig


# --------------------------------------------------------------------------------------------
# ballplate compare: several simulate folders
# --------------------------------------------------------------------------------------------


@dataclass
class RunFolder:
    """One ``simulate`` output folder: its path, trajectory and resolved config (a dict)."""

    path: Path
    trajectory: Any
    config: dict


def load_run_folders(folders: Sequence[str | os.PathLike]) -> list[RunFolder]:
    """Load ``trajectory.npz`` and ``config.resolved.yaml`` of each ``simulate`` folder.

    The config falls back to the metadata in the trajectory when the YAML file is missing.

    Raises
    ------
    ComparisonInputError
        ``option`` = the folder, for a folder that does not exist or has no
        ``trajectory.npz``, or whose files cannot be read.
    """
    import yaml

    from ballplate_cli.loop.trajectory import Trajectory

    if not folders:
        raise ComparisonInputError("DIRS", "give at least one simulate output folder")
    loaded = []
    for folder in folders:
        path = Path(folder)
        npz = path / "trajectory.npz"
        if not path.is_dir():
            raise ComparisonInputError(str(path), "no such folder")
        if not npz.is_file():
            raise ComparisonInputError(
                str(path), "no trajectory.npz (not a `ballplate simulate` output folder)")
        try:
            traj = Trajectory.load(npz)
        except (OSError, ValueError, KeyError) as exc:
            raise ComparisonInputError(str(npz), f"cannot be read: {exc}") from None
        cfg_file = path / "config.resolved.yaml"
        try:
            config = (yaml.safe_load(cfg_file.read_text(encoding="utf-8"))
                      if cfg_file.is_file() else None)
        except (OSError, yaml.YAMLError) as exc:
            raise ComparisonInputError(str(cfg_file), f"cannot be read: {exc}") from None
        if not isinstance(config, dict):
            config = traj.meta if isinstance(traj.meta, dict) else {}
        loaded.append(RunFolder(path=path, trajectory=traj, config=config))
    return loaded


@dataclass
class LoggedRun:
    """A rig log (:mod:`ballplate_cli.analysis.rig_log`) drawn beside simulated runs."""

    path: Path
    log: Any


def load_compared(paths: Sequence[str | os.PathLike]) -> list[RunFolder | LoggedRun]:
    """Load each path as a ``simulate`` folder (:func:`load_run_folders`) or, for a ``.csv``
    file, as a rig log (:func:`~ballplate_cli.analysis.rig_log.read_log`), in the order given.

    Raises
    ------
    ComparisonInputError
        ``option`` = the path, for a folder as in :func:`load_run_folders` or a log that cannot
        be used (the message names the column).
    """
    from ballplate_cli.analysis.rig_log import LogError, read_log

    if not paths:
        raise ComparisonInputError("DIRS", "give at least one simulate output folder or log CSV")
    out: list[RunFolder | LoggedRun] = []
    for p in paths:
        path = Path(p)
        if path.suffix.lower() == ".csv" and not path.is_dir():
            try:
                out.append(LoggedRun(path=path, log=read_log(path)))
            except LogError as exc:
                where = "" if exc.field in ("file", "rows") else f"{exc.field}: "
                raise ComparisonInputError(str(path), f"{where}{exc}") from None
        else:
            out.extend(load_run_folders([path]))
    return out


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: obj}


def differing_fields(configs: Sequence[dict]) -> list[str]:
    """Dotted config fields whose values are not the same in every config (``output.*``
    ignored), in the order they first appear."""
    flats = [_flatten(c) for c in configs]
    keys = list(dict.fromkeys(k for f in flats for k in f))
    missing = object()
    return [k for k in keys if not k.startswith(_IGNORED_FIELDS)
            and len({repr(f.get(k, missing)) for f in flats}) > 1]


def _labels(runs: Sequence[RunFolder]) -> tuple[list[str], list[str]]:
    fields = differing_fields([r.config for r in runs])
    labels = []
    for r in runs:
        flat = _flatten(r.config)
        label = ", ".join(f"{k}={flat.get(k, '-')}" for k in fields) or r.path.name
        if r.trajectory.status != "stable":
            ft = r.trajectory.failure_time
            label += f" [{r.trajectory.status}" + (f" at {ft:.3g} s]" if ft is not None else "]")
        labels.append(label)
    if len(set(labels)) < len(labels):  # identical configs: the folder tells them apart
        labels = [f"{r.path.name}: {lab}" for r, lab in zip(runs, labels)]
    return labels, fields


def _plate_half_width(runs: Sequence[RunFolder]) -> float | None:
    from ballplate_cli.analysis.figures.style import _find_key

    for r in runs:
        hw = _find_key(r.trajectory.meta, "half_width")
        if hw is not None:
            return float(hw)
    return None


def _torque_limit(runs: Sequence[RunFolder]) -> float | None:
    """The torque limit [N m] when every run has the same finite one, else None."""
    limits = {r.trajectory.meta.get("torque_max") for r in runs}
    if len(limits) != 1:
        return None
    (tmax,) = limits
    return float(tmax) if tmax is not None and np.isfinite(float(tmax)) else None


def compare_figure(folders: Sequence[str | os.PathLike] | Sequence[RunFolder | LoggedRun]) -> Figure:
    """Trajectories of several ``simulate`` folders, and rig logs, overlaid on one figure.

    Panels: the ball path y [m] against x [m] on the plate (the plate's edge as a grey square,
    every distinct desired curve dashed black, each run's start as a dot), x(t) and y(t) [m]
    with the desired x_d, y_d dashed, and the applied torques T_beta(t), T_gamma(t) [N m] (the
    torque limit dashed when all runs share it). One
    colour per folder; the legend (below the panels) names each folder by the config fields
    that differ between the folders (e.g. ``controller.kind=integral``; ``output.*`` left out),
    by its folder name when the configs are equal, and gives the status of a run that is not
    stable, whose failure instant is a dotted line in its colour. A rig log (a ``.csv`` path,
    :func:`load_compared`) is drawn on the same axes in its own colour, its measured position as
    points (lines with ``gid`` ``"log"``), labelled by its file name.

    Raises
    ------
    ComparisonInputError
        From :func:`load_compared`.
    """
    items = (list(folders) if folders and all(isinstance(f, (RunFolder, LoggedRun)) for f in folders)
             else load_compared(folders))  # type: ignore[arg-type]
    runs = [r for r in items if isinstance(r, RunFolder)]
    logs = [r for r in items if isinstance(r, LoggedRun)]
    labels, fields = _labels(runs) if runs else ([], [])
    fig = _new_figure((13.0, 7.6))
    grid = fig.add_gridspec(2, 3, width_ratios=(1.25, 1.0, 1.0))
    ax_path = fig.add_subplot(grid[:, 0])
    ax_x, ax_y = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[0, 2])
    ax_tb = fig.add_subplot(grid[1, 1], sharex=ax_x)
    ax_tg = fig.add_subplot(grid[1, 2], sharex=ax_y)
    hw = _plate_half_width(runs)
    drawn_desired: list[np.ndarray] = []
    extent = 0.0
    for i, (r, label) in enumerate(zip(runs, labels)):
        tr, color = r.trajectory, _COMPARE_COLORS[i % len(_COMPARE_COLORS)]
        t, st = np.asarray(tr.t, float), np.asarray(tr.state, float)
        des, tq = np.asarray(tr.desired, float), np.asarray(tr.torque, float)
        if not any(d.shape == des.shape and np.allclose(d, des) for d in drawn_desired):
            lab = "desired curve" if not drawn_desired else "_nolegend_"
            ax_path.plot(des[:, 0], des[:, 1], color="k", ls="--", lw=0.9, alpha=0.7, label=lab,
                         zorder=3)
            ax_x.plot(t, des[:, 0], color="k", ls="--", lw=0.8, alpha=0.6, zorder=3)
            ax_y.plot(t, des[:, 1], color="k", ls="--", lw=0.8, alpha=0.6, zorder=3)
            drawn_desired.append(des)
            extent = max(extent, float(np.nanmax(np.abs(des))) if des.size else 0.0)
        ax_path.plot(st[:, 0], st[:, 4], color=color, lw=1.2, label=label)
        ax_path.plot(st[:1, 0], st[:1, 4], "o", color=color, ms=4)
        ax_x.plot(t, st[:, 0], color=color, lw=1.2)
        ax_y.plot(t, st[:, 4], color=color, lw=1.2)
        ax_tb.plot(t, tq[:, 0], color=color, lw=1.0)
        ax_tg.plot(t, tq[:, 1], color=color, lw=1.0)
        extent = max(extent, float(np.nanmax(np.abs(st[:1, [0, 4]]))))
        if tr.status != "stable" and tr.failure_time is not None:
            for ax in (ax_x, ax_y, ax_tb, ax_tg):
                ax.axvline(float(tr.failure_time), color=color, ls=":", lw=1.2)
    for j, lg in enumerate(logs):
        color = _COMPARE_COLORS[(len(runs) + j) % len(_COMPARE_COLORS)]
        t, m, tq = lg.log.t, lg.log.measured, lg.log.torque
        kw = {"ls": "none", "marker": ".", "ms": 2.0, "color": color, "gid": "log", "zorder": 1}
        ax_path.plot(m[:, 0], m[:, 1], label=f"{lg.path.name} (log)", **kw)
        ax_x.plot(t, m[:, 0], **kw)
        ax_y.plot(t, m[:, 1], **kw)
        ax_tb.step(t, tq[:, 0], where="post", color=color, lw=1.0, gid="log", zorder=1)
        ax_tg.step(t, tq[:, 1], where="post", color=color, lw=1.0, gid="log", zorder=1)
        finite = m[:, :2][np.isfinite(m[:, :2])]
        if finite.size and not runs:
            extent = max(extent, float(np.max(np.abs(finite))))
    tmax = _torque_limit(runs) if runs else None
    if tmax is not None:
        for ax in (ax_tb, ax_tg):
            for sgn in (1.0, -1.0):
                ax.axhline(sgn * tmax, color="0.4", ls="--", lw=0.8)
    if hw is not None:
        ax_path.plot([-hw, hw, hw, -hw, -hw], [-hw, -hw, hw, hw, -hw], color="0.6", lw=1.0,
                     label="plate edge")
        extent = max(extent, hw)
    lim = 1.1 * extent if extent > 0 else None
    if lim is not None:  # a diverging run must not shrink the curves to a dot
        ax_path.set_xlim(-lim, lim)
        ax_path.set_ylim(-lim, lim)
        for ax in (ax_x, ax_y):
            lo, hi = ax.get_ylim()
            ax.set_ylim(max(lo, -lim), min(hi, lim))
    ax_path.set_aspect("equal", adjustable="box")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    ax_path.set_title("ball path on the plate", fontsize=10)
    for ax, name in ((ax_x, "x [m]"), (ax_y, "y [m]"), (ax_tb, r"$T_\beta$ [N m]"),
                     (ax_tg, r"$T_\gamma$ [N m]")):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    ax_x.set_title("x(t), desired dashed", fontsize=10)
    ax_y.set_title("y(t), desired dashed", fontsize=10)
    limit = "" if tmax is None else f", limits ±{tmax:g} N m dashed"
    ax_tb.set_title(f"applied torque (x axis){limit}", fontsize=10)
    ax_tg.set_title(f"applied torque (y axis){limit}", fontsize=10)
    ax_tb.set_xlabel("t [s]")
    ax_tg.set_xlabel("t [s]")
    ax_path.grid(True, alpha=0.3)
    title = f"{plural(len(runs), 'run')} compared" + (f"; differing: {', '.join(fields)}" if fields else
                                             "; configs are identical" if len(runs) > 1 else "")
    if logs:
        title = (f"{title} with {plural(len(logs), 'log')}" if runs else
                 f"{plural(len(logs), 'log')} compared")
    fig.suptitle(title, fontsize=11)
    handles, labs = ax_path.get_legend_handles_labels()
    order = sorted(range(len(labs)), key=lambda k: labs[k] in ("desired curve", "plate edge"))
    fig.legend([handles[k] for k in order], [labs[k] for k in order], loc="outside lower center",
               ncols=min(2 if max(map(len, labs)) < 70 else 1, len(labs)), fontsize=8,
               frameon=False)
    return fig
