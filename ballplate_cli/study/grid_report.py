"""Report pieces of a study with a ``grid``: ``grid_summary.csv``, one figure per curve.

:func:`grid_outputs` is called by :func:`ballplate_cli.study.report.write_study_outputs` for a
study with a ``grid``; it writes ``grid_summary.csv``
(:func:`ballplate_cli.study.grid_summary.grid_summary`) and ``grid_<slug>.png`` per curve
(:func:`ballplate_cli.analysis.figures.hardware.grid_study_figure`) and returns the Markdown of
the figures and of the "Grid summary" section.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ballplate_cli.analysis import figures as F
from ballplate_cli.analysis.figures.hardware import grid_study_figure
from ballplate_cli.atomic import atomic_write_text
from ballplate_cli.study.grid_summary import grid_summary, reference_period, setting_fields

__all__ = ["fill_default_grid_values", "grid_outputs"]

_HEADS = {"fastest_stable_period": "fastest stable T_r [s]", "stable_edge": "stable for all T_r >= [s]",
          "stable_share": "stable share", "stable_share_at_ref": "stable share at ref",
          "runs_at_ref": "runs at ref", "peak_deviation": "peak deviation [m]",
          "recovery_time": "recovery time [s]"}


def fill_default_grid_values(df: pd.DataFrame, grid: dict) -> pd.DataFrame:
    """Put back grid values that ``runs.csv`` leaves empty.

    A run's resolved config omits some fields at their default (``controller.recovery: none``,
    ``controller.delay: 0``), so their column is empty for those runs. When exactly one of the
    grid's values of a field never appears in the column, the empty cells are that value.
    """
    df = df.copy()
    for f, values in grid.items():
        if f not in df.columns:
            df[f] = pd.NA
        empty = df[f].isna()
        if not empty.any():
            continue
        seen = {str(v) for v in df.loc[~empty, f]}
        missing = [v for v in values if str(v) not in seen and v is not None]
        if len(missing) == 1:
            df[f] = df[f].astype(object)
            df.loc[empty, f] = missing[0]
    return df


def _period_rows(runs: pd.DataFrame, fields: list[str]) -> pd.DataFrame | None:
    """With several periods swept, the grid summary of each period on its own (its metrics at
    that period), stacked with the period as a first setting column ``setpoint.period``: the
    rows of the one-row-per-setting figure. None with one period."""
    if not len(runs) or runs["setpoint.period"].nunique() < 2:
        return None
    parts = []
    for period in sorted(runs["setpoint.period"].astype(float).unique(), reverse=True):
        at = runs[np.isclose(runs["setpoint.period"].astype(float), period)]
        part = grid_summary(at, fields)
        part.insert(2, "setpoint.period", period)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def grid_outputs(study, df: pd.DataFrame, out: Path,
                 labels: dict) -> tuple[list[str], list[str]]:
    """Write ``grid_summary.csv`` and the grid figures; return (figure lines, section lines)."""
    from ballplate_cli.study.report import markdown_table

    fields = list(study.grid)
    df = fill_default_grid_values(df, study.grid)
    table = grid_summary(df, fields, labels=labels)
    atomic_write_text(out / "grid_summary.csv", table.to_csv(index=False))
    ref = reference_period(df["setpoint.period"]) if len(df) else reference_period(study.periods)
    fig_lines: list[str] = []
    for c in study.curves:
        sub_runs = df[(df["setpoint.n"].astype(int) == c.n) & (df["setpoint.d"].astype(int) == c.d)] \
            if len(df) else df
        sub = table[(table["n"] == c.n) & (table["d"] == c.d)] if len(table) else table
        name = f"grid_{c.slug}.png"
        caption = f"{study.title}: {c.label} (n = {c.n}, d = {c.d})"
        if len(sub):
            F.save_figure(grid_study_figure(sub_runs, sub.reset_index(drop=True), fields,
                                            f"{c.label}: " + ", ".join(fields), ref,
                                            period_rows=_period_rows(sub_runs, fields)),
                          out / name)
            fig_lines += [f"#### {caption}\n", f"![{caption}]({name})\n"]
        else:
            fig_lines += [f"#### {caption}\n", "_No runs for this curve._\n"]
    lines = ["## Grid summary", "",
             "Grid axes: " + "; ".join(f"`{f}` = {', '.join(map(str, v))}"
                                       for f, v in study.grid.items()) + ". "
             f"LSED columns are the normalized LSED at T_r = {ref:g} s of the stable runs [m] "
             "(the median over the draws of `seed`"
             + (", with its 10th/90th percentiles and range" if "seed" in fields else "")
             + "). Full table: [grid_summary.csv](grid_summary.csv).", ""]
    if len(table):
        cols = ["curve", "controller", *setting_fields(fields)] + [
            c for c in table.columns if c not in ("curve", "n", "d", "controller", *fields)]
        cols = [c for c in cols if c in table.columns]
        heads = [_HEADS.get(c, f"{c} [m]" if c.startswith("lsed") else c) for c in cols]
        lines += [markdown_table(table, cols, heads), ""]
    else:
        lines += ["_No runs._", ""]
    return fig_lines, lines
