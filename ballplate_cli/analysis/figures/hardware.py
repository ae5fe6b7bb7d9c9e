"""Figures of studies with a ``grid`` (the hardware studies): metrics against a grid field.

:func:`grid_study_figure` takes a study's runs table and its grid summary
(:func:`ballplate_cli.study.grid_summary.grid_summary`) and picks the layout from the grid:

* a draw field (``seed``) and no numeric setting next to other fields: the spread of the normalized LSED over the draws per
  controller (every stable draw a dot, its median a bar) and the share of stable draws;
* a numeric grid field with several values (``controller.sample_rate``,
  ``sensors.position.noise``): each metric against it, one line per controller and value of the
  other grid fields; panels for the fastest stable T_r (when several periods are swept), the LSED
  at the reference period and, when present, peak deviation and recovery time. Settings without
  a value (unstable, not recovered) are red ``x`` marks along the top of the panel;
* a numeric grid field and further setting fields (``sensors.position.noise`` x
  ``estimator.kind`` x ``controller.gains.R``, with or without ``seed``): one column of panels
  per controller, rows LSED (median over the draws, 10-90 % band) and share of stable runs
  against the numeric field, one line per combination of the other fields;
* the same with more than :data:`MAX_LINES` combinations of the other fields (five fields of
  two values, say): one row per grid setting (per period and setting when several periods are
  swept), one panel per metric, one marker per controller;
* otherwise (categorical grid fields, e.g. ``controller.recovery``): grouped bars per
  controller, one bar per grid setting, "unstable" / "not recovered" written where a bar is
  missing.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from ballplate_cli.analysis.figures.style import (
    _UNSTABLE_COLOR,
    _new_figure,
    _style,
    controller_label,
)

__all__ = ["grid_study_figure", "numeric_axis"]

_LINESTYLES = ["-", "--", ":", "-."]
#: Most lines a panel of the facets layout draws; a grid with more combinations of the other
#: fields gets the settings layout (one row per grid setting) instead.
MAX_LINES = 6
_PANELS = {"fastest_stable_period": ("fastest stable T_r [s]", False),
           "lsed": ("normalized LSED at T_r = {ref:g} s [m]", True),
           "peak_deviation": ("peak deviation [m]", False),
           "recovery_time": ("recovery time [s]", False)}
_UNITS = {"controller.sample_rate": "controller sample rate [Hz]",
          "sensors.position.noise": "position noise std [m]",
          "disturbances.0.velocity.0": "poke: ball velocity change along x [m/s]",
          "controller.gains.R": "LQR torque weight R [1/(N m)^2]"}


def numeric_axis(table: pd.DataFrame, fields: list[str]) -> str | None:
    """The first of ``fields`` whose values in ``table`` are all numbers and take >1 values."""
    for f in fields:
        if f not in table.columns:
            continue
        v = pd.to_numeric(table[f], errors="coerce")
        if v.notna().all() and v.nunique() > 1 and table[f].map(lambda x: not isinstance(x, bool)).all():
            return f
    return None


def _kinds(table: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(table["controller"]))


def _panels(table: pd.DataFrame) -> list[str]:
    return [p for p in _PANELS if p in table.columns]


def grid_study_figure(runs: pd.DataFrame, table: pd.DataFrame, grid_fields: list[str],
                      title: str, ref_period: float,
                      period_rows: pd.DataFrame | None = None) -> Figure:
    """Figure of a grid study (layouts: module docstring). ``period_rows``: with several
    periods swept, the grid summary of each period with the period as a first setting column
    ``setpoint.period``; the one-row-per-setting layout then has a row per period and setting."""
    setting = [f for f in grid_fields if f != "seed"]
    x = numeric_axis(table, setting)
    if x is not None and len(setting) > 1:
        others = [f for f in setting if f != x]
        if len(table[others].drop_duplicates()) > MAX_LINES:
            if period_rows is not None:
                return _settings_figure(period_rows, ["setpoint.period", *setting], title, None)
            return _settings_figure(table, setting, title, ref_period)
        return _facets_figure(table, x, others, title, ref_period)
    if "seed" in grid_fields:
        return _draws_figure(runs, table, setting, title, ref_period)
    if x is not None:
        return _lines_figure(table, x, [f for f in setting if f != x], title, ref_period)
    return _bars_figure(table, setting, title, ref_period)


def _label(kind: str, combo: dict) -> str:
    extra = ", ".join(_short(k, v) for k, v in combo.items())
    return controller_label(kind) + (f" ({extra})" if extra else "")


def _series(table, kind, combo, x, p):
    """Rows of one controller and setting sorted by the numeric field x; (rows, x, metric p)."""
    sub = table[table["controller"] == kind]
    for k, v in combo.items():
        sub = sub[sub[k] == v]
    sub = sub.sort_values(x, key=lambda s: pd.to_numeric(s))
    return (sub, pd.to_numeric(sub[x]).to_numpy(float),
            pd.to_numeric(sub[p], errors="coerce").to_numpy(float))


def _lines_figure(table, x, others, title, ref) -> Figure:
    panels = _panels(table)
    fig = _new_figure((5.0 * len(panels), 4.6))
    axes = [fig.add_subplot(1, len(panels), i + 1) for i in range(len(panels))]
    xs_all = pd.to_numeric(table[x]).to_numpy(float)
    logx = xs_all.min() > 0 and xs_all.max() / xs_all.min() >= 10
    combos = [dict(zip(others, k)) for k in
              (table[others].drop_duplicates().itertuples(index=False) if others else [()])]
    for ax, p in zip(axes, panels):
        label, logy = _PANELS[p]
        top = blended_transform_factory(ax.transData, ax.transAxes)
        for i, kind in enumerate(_kinds(table)):
            st = _style(kind, i)
            for j, combo in enumerate(combos):
                sub, xv, yv = _series(table, kind, combo, x, p)
                ax.plot(xv, yv, color=st["color"], marker=st["marker"],
                        linestyle=_LINESTYLES[j % len(_LINESTYLES)], label=_label(kind, combo))
                miss = ~np.isfinite(yv)
                if miss.any():
                    ax.plot(xv[miss], np.full(miss.sum(), 0.97 - 0.04 * (i * len(combos) + j)),
                            "x", color=_UNSTABLE_COLOR, transform=top, clip_on=False)
        if logx:
            ax.set_xscale("log")
        if logy and np.isfinite(pd.to_numeric(table[p], errors="coerce")).any():
            ax.set_yscale("log")
        ax.set_xlabel(_UNITS.get(x, x))
        ax.set_ylabel(label.format(ref=ref))
        ax.grid(True, which="both", alpha=0.3)
    axes[0].plot([], [], "x", color=_UNSTABLE_COLOR, label="no value (unstable / not recovered)")
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    return fig


def _short(field: str, value) -> str:
    """``name = value`` of a grid setting (the name: the field's last part that is not an
    index, ``velocity`` for ``disturbances.0.velocity.0``); a field left at its schema default
    (an empty cell of the runs table, NaN here) reads ``name = default``."""
    if field == "setpoint.period":
        return f"T_r = {value:g} s"
    name = next((part for part in reversed(field.split(".")) if not part.isdigit()), field)
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return f"{name} = default"
    return f"{name} = {value:g}" if isinstance(value, float) else f"{name} = {value}"


def _facets_figure(table, x, others, title, ref) -> Figure:
    kinds = _kinds(table)
    share = "stable_share_at_ref" if "stable_share_at_ref" in table.columns else "stable_share"
    rows = [p for p in ("lsed", "peak_deviation", "recovery_time") if p in table.columns] + [share]
    fig = _new_figure((max(4.2 * len(kinds), 8.0), 3.2 * len(rows) + 0.8))  # title fits
    xs_all = pd.to_numeric(table[x]).to_numpy(float)
    combos = table[others].drop_duplicates().to_dict("records")
    handles = {}
    for c, kind in enumerate(kinds):
        for r, p in enumerate(rows):
            ax = fig.add_subplot(len(rows), len(kinds), r * len(kinds) + c + 1)
            top = blended_transform_factory(ax.transData, ax.transAxes)
            for j, combo in enumerate(combos):
                sub, xv, yv = _series(table, kind, combo, x, p)
                if p == share:
                    yv = 100 * yv
                lab = ", ".join(_short(k, v) for k, v in combo.items())
                (h,) = ax.plot(xv, yv, color=f"C{j}", marker="os^Dv"[j % 5],
                               linestyle=_LINESTYLES[j % len(_LINESTYLES)], label=lab)
                handles.setdefault(lab, h)
                lo, hi = f"{p}_p10", f"{p}_p90"
                if lo in sub.columns and hi in sub.columns:
                    ax.fill_between(xv, pd.to_numeric(sub[lo], errors="coerce").to_numpy(float),
                                    pd.to_numeric(sub[hi], errors="coerce").to_numpy(float),
                                    color=f"C{j}", alpha=0.15, linewidth=0)
                miss = ~np.isfinite(yv)
                if miss.any():
                    ax.plot(xv[miss], np.full(miss.sum(), 0.96 - 0.05 * j), "x", color=f"C{j}",
                            transform=top, clip_on=False)
            if xs_all.min() > 0 and xs_all.max() / xs_all.min() >= 10:
                ax.set_xscale("log")
            if p == "lsed" and np.isfinite(pd.to_numeric(table[p], errors="coerce")).any():
                ax.set_yscale("log")
            if p == share:
                ax.set_ylim(-5, 105)
            if r == 0:
                ax.set_title(controller_label(kind), fontsize=9)
            if r == len(rows) - 1:
                ax.set_xlabel(_UNITS.get(x, x))
            if c == 0:
                ax.set_ylabel("stable runs [%]" if p == share else _PANELS[p][0].format(ref=ref))
            ax.grid(True, which="both", alpha=0.3)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 4), fontsize=8,
               title="x marks: no stable run (its height says which line)", title_fontsize=7)
    fig.suptitle(title)
    return fig


def _settings_figure(table, setting, title, ref) -> Figure:
    """One row per grid setting (every combination of the grid fields), one panel per metric,
    one marker per controller; a controller without a value in a row (unstable, not recovered)
    is an ``x`` in its colour at the panel's right edge."""
    kinds = _kinds(table)
    share = "stable_share_at_ref" if "stable_share_at_ref" in table.columns else "stable_share"
    panels = [p for p in ("lsed", "peak_deviation", "recovery_time") if p in table.columns]
    combos = table[setting].drop_duplicates().to_dict("records")
    n = len(combos)
    fig = _new_figure((3.6 * len(panels) + 3.2, 0.24 * n + 2.2))
    axes = [fig.add_subplot(1, len(panels), i + 1) for i in range(len(panels))]
    offsets = np.linspace(-0.22, 0.22, len(kinds)) if len(kinds) > 1 else [0.0]
    for ax, p in zip(axes, panels):
        edge = blended_transform_factory(ax.transAxes, ax.transData)
        for i, kind in enumerate(kinds):
            st = _style(kind, i)
            ys, vals, miss = [], [], []
            for r, combo in enumerate(combos):
                sub = table[table["controller"] == kind]
                for k, v in combo.items():
                    sub = sub[(sub[k] == v) | (sub[k].isna() & pd.isna(v))]
                y = n - 1 - r + offsets[i]
                val = float(pd.to_numeric(sub[p], errors="coerce").iloc[0]) if len(sub) else np.nan
                if p == "lsed" and len(sub) and share in sub and float(sub[share].iloc[0]) < 1:
                    val = np.nan  # LSED of the stable draws only would hide the unstable ones
                (ys if np.isfinite(val) else miss).append(y)
                if np.isfinite(val):
                    vals.append(val)
            ax.plot(vals, ys, linestyle="none", marker=st["marker"], color=st["color"],
                    markersize=5, label=controller_label(kind))
            if miss:  # (an empty line in axes coordinates would stretch the layout to the origin)
                ax.plot(np.full(len(miss), 0.985), miss, "x", color=st["color"], transform=edge,
                        clip_on=False, markersize=5)
        if p == "lsed" and np.isfinite(pd.to_numeric(table[p], errors="coerce")).any():
            ax.set_xscale("log")
        ax.set_xlabel(_PANELS[p][0].format(ref=ref) if ref is not None
                      else _PANELS[p][0].replace(" at T_r = {ref:g} s", " at the row's T_r"))
        ax.set_ylim(-0.6, n - 0.4)
        ax.set_yticks(range(n))
        ax.grid(True, axis="x", which="both", alpha=0.3)
        for r in range(n):
            if r % 2:
                ax.axhspan(n - 1 - r - 0.5, n - 1 - r + 0.5, color="0.93", zorder=0, linewidth=0)
        if ax is axes[0]:  # row r is drawn at height n - 1 - r: the first setting on top
            ax.set_yticklabels([", ".join(_short(k, v) for k, v in c.items())
                                for c in reversed(combos)], fontsize=7)
        else:
            ax.set_yticklabels([])
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(kinds), fontsize=8,
               title="x at the right edge: unstable in that setting (no value)", title_fontsize=7)
    fig.suptitle(title)
    return fig


def _bars_figure(table, setting, title, ref) -> Figure:
    panels = [p for p in _panels(table) if p != "fastest_stable_period"]
    fig = _new_figure((4.8 * len(panels), 4.6))
    kinds = _kinds(table)
    combos = table[setting].drop_duplicates().to_dict("records") if setting else [{}]
    width = 0.8 / max(len(combos), 1)
    for pi, p in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), pi + 1)
        for j, combo in enumerate(combos):
            for i, kind in enumerate(kinds):
                sub = table[table["controller"] == kind]
                for k, v in combo.items():
                    sub = sub[sub[k] == v]
                y = float(pd.to_numeric(sub[p], errors="coerce").iloc[0]) if len(sub) else np.nan
                xpos = i - 0.4 + width * (j + 0.5)
                lab = ", ".join(_short(k, v) for k, v in combo.items())
                if np.isfinite(y):
                    ax.bar(xpos, y, width, color=f"C{j}", label=lab if i == 0 else None)
                else:
                    ax.text(xpos, 0.02, "unstable" if p == "lsed" else "not recovered",
                            rotation=90, ha="center", va="bottom", color=_UNSTABLE_COLOR,
                            transform=blended_transform_factory(ax.transData, ax.transAxes),
                            fontsize=8)
                    ax.bar(xpos, 0, width, color=f"C{j}", label=lab if i == 0 else None)
        ax.set_xticks(range(len(kinds)), [controller_label(k).replace(" with ", "\nwith ")
                                          for k in kinds], fontsize=7)
        ax.set_ylabel(_PANELS[p][0].format(ref=ref))
        ax.grid(True, axis="y", alpha=0.3)
        if pi == 0:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    return fig


def _draws_figure(runs, table, setting, title, ref) -> Figure:
    fig = _new_figure((11.0, 4.6))
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    rows = table.to_dict("records")
    at = runs[np.isclose(runs["setpoint.period"].astype(float), ref, atol=1e-6)]
    rng = np.random.default_rng(0)  # jitter only
    names = []
    for i, row in enumerate(rows):
        kind = row["controller"]
        st = _style(kind, i)
        sub = at[at["controller.kind"] == kind]
        for f in setting:
            sub = sub[sub[f] == row[f]]
        ok = pd.to_numeric(sub.loc[sub["status"] == "stable", "lsed_normalized"],
                           errors="coerce").dropna().to_numpy(float)
        ax.plot(i + rng.uniform(-0.15, 0.15, ok.size), ok, st["marker"], color=st["color"],
                alpha=0.6, markersize=4)
        if ok.size:
            ax.plot([i - 0.3, i + 0.3], [np.median(ok)] * 2, color="black", lw=2)
        n_bad = int((sub["status"] != "stable").sum())
        share = row.get("stable_share_at_ref", row["stable_share"])
        ax2.bar(i, 100 * share, color=st["color"])
        ax2.text(i, 100 * share + 1, f"{100 * share:.0f} %", ha="center", fontsize=8)
        extra = ", ".join(_short(f, row[f]) for f in setting)
        names.append(controller_label(kind).replace(" with ", "\nwith ") + (f"\n{extra}" if extra else "")
                     + f"\n{n_bad} of {len(sub)} unstable")
    for a in (ax, ax2):
        a.set_xticks(range(len(rows)), names, fontsize=7)
        a.grid(True, axis="y", alpha=0.3)
    ax.set_yscale("log")
    ax.set_ylabel(f"normalized LSED at T_r = {ref:g} s [m] (stable draws; bar = median)")
    ax2.set_ylabel("stable draws [%]")
    ax2.set_ylim(0, 110)
    fig.suptitle(title)
    return fig
