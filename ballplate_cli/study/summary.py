"""Study summary: stability edges and LSED per curve and controller (:func:`summarize`).

:func:`summarize` takes the sweep's runs table (one row per run with the swept columns,
``status`` and ``lsed_normalized``).

Definitions
  * *fastest stable period*: the smallest T_r whose run is stable.
  * *stability edge*: the smallest X such that every run with T_r >= X is stable (NaN when the
    slowest run is unstable). Below the edge lies the *last unstable period*. Because the sweep
    is a grid, the true edge lies in (last unstable period, edge]; when every run is stable it
    lies at or below the fastest period swept.
  * *effort at the reference period*: what the stable run at ``ref_period`` asked of the
    motors, beside its LSED (the same run): ``torque_rms_at_<ref>``, ``torque_tv_per_s_at_<ref>``
    and ``saturated_fraction_at_<ref>`` (:data:`EFFORT_SUMMARY`; over the whole run, see
    :func:`ballplate_cli.runner.effort_metrics`). Only for a runs table that has those columns
    (tables written before them are summarized as before).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from ballplate_cli.config.fields import is_label_field
from ballplate_cli.study.curves import curve_name, curve_rank, kind_rank

__all__ = ["EFFORT_SUMMARY", "REFERENCE_PERIOD", "require_columns", "stability_edges", "summarize"]

#: Period [s] at which the summary compares controllers (the period of Figs 3.7, 3.12, 3.28).
REFERENCE_PERIOD = 6.0
#: Effort columns of a runs table reported at the reference period (when the table has them).
EFFORT_SUMMARY = ("torque_rms", "torque_tv_per_s", "saturated_fraction")


def require_columns(df: pd.DataFrame, cols: list[str]) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"runs table lacks column(s) {missing}; has {list(df.columns)}")


def stability_edges(periods: Any, stable: Any) -> dict[str, float]:
    """Stability statistics of one curve x controller over a period grid.

    Returns ``fastest_stable`` (smallest stable T_r), ``edge`` (smallest X with every run at
    T_r >= X stable; NaN when the slowest run is unstable), ``last_unstable`` (largest unstable
    T_r, NaN if none), ``min_period``/``max_period`` and ``monotone`` (1.0 when no stable run lies
    below an unstable one, else 0.0).
    """
    p = np.asarray(periods, dtype=float)
    s = np.asarray(stable, dtype=bool)
    nan = float("nan")
    if p.size == 0:
        return dict(fastest_stable=nan, edge=nan, last_unstable=nan, min_period=nan,
                    max_period=nan, monotone=nan)
    order = np.argsort(p, kind="stable")
    p, s = p[order], s[order]
    fastest = float(p[s].min()) if s.any() else nan
    last_unstable = float(p[~s].max()) if (~s).any() else nan
    above = p[p > last_unstable] if not np.isnan(last_unstable) else p
    if not s[-1] or above.size == 0:  # the slowest period has an unstable run (runs may repeat one)
        edge = nan
    else:
        edge = float(above.min())
    monotone = 1.0 if (np.isnan(last_unstable) or not (s & (p < last_unstable)).any()) else 0.0
    return dict(fastest_stable=fastest, edge=edge, last_unstable=last_unstable,
                min_period=float(p[0]), max_period=float(p[-1]), monotone=monotone)


def _stable_at(sub: pd.DataFrame, period: float) -> pd.DataFrame:
    """The stable runs of ``sub`` at ``period``."""
    rows = sub[np.isclose(sub["setpoint.period"].astype(float), period, atol=1e-6)]
    return rows[rows["status"] == "stable"]


def _first_value(rows: pd.DataFrame, column: str) -> float:
    """``column`` of the first of ``rows`` where it is a finite number (NaN if none)."""
    vals = pd.to_numeric(rows[column], errors="coerce").dropna()
    return float(vals.iloc[0]) if len(vals) else float("nan")


def _group_key(row: pd.Series, cols: list[str]) -> tuple:
    """A row's values of ``cols`` as a dict key; every missing value is the same key (None)."""
    return tuple(None if pd.isna(row[c]) else row[c] for c in cols)


def _extra_group_cols(df: pd.DataFrame) -> list[str]:
    """Other dotted (swept) columns that split a curve x controller's runs; the summary keeps
    their values apart. Columns that follow from curve and controller (the per-kind default
    ``controller.tau``) do not split anything and are left out, and so are the fields that only
    name a run's folder (``output.dir``, in tables written before it stopped being a column)."""
    base = ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period"]
    out = []
    for c in df.columns:
        if "." not in c or c in base or is_label_field(c) or df[c].nunique(dropna=False) <= 1:
            continue
        per_group = df.groupby(base[:3], dropna=False)[c].nunique(dropna=False)
        if (per_group > 1).any():
            out.append(c)
    return out


def _axis_cols(df: pd.DataFrame, axes: list[str] | None) -> list[str]:
    """The columns besides curve, controller and period that split the summary's groups: the
    given ``axes`` (a study's swept fields) that the table has, else those detected by
    :func:`_extra_group_cols`. A run's name or folder is never one."""
    if axes is None:
        return _extra_group_cols(df)
    base = {"controller.kind", "setpoint.n", "setpoint.d", "setpoint.period"}
    return [a for a in dict.fromkeys(axes)
            if a not in base and a in df.columns and not is_label_field(a)]


def summarize(df: pd.DataFrame, *, ref_period: float = REFERENCE_PERIOD,
              labels: dict[tuple[int, int], str] | None = None,
              axes: list[str] | None = None) -> pd.DataFrame:
    """Per curve (n, d) and controller: stability edges, LSED at ``ref_period`` and LSED ratios.

    ``axes`` are the study's swept fields (:func:`ballplate_cli.study.expansion.swept_fields`):
    each one the table has besides curve, controller and period splits the groups, so there is
    one row per curve x controller x grid setting. Without ``axes`` the splitting columns are
    detected from the table (dotted columns that vary within a curve x controller). The columns
    used are in ``attrs["axes"]`` of the result.

    Columns: ``curve``, ``n``, ``d``, ``controller``, (the axes besides these),
    ``runs``, ``stable``, ``unstable``, ``fastest_stable_period``, ``stable_edge`` (stable for
    every T_r >= this), ``last_unstable_period``, ``monotone_stability``, ``lsed_at_<ref>s``,
    ``ratio_to_feedforward_<ref>s`` and ``ratio_to_sliding_mode_<ref>s`` (this controller's LSED
    over the other's at ``ref_period``, both stable; so integral/feedforward, sliding_mode/
    feedforward and integral/sliding_mode are all in the table), then, when the table has the
    effort columns, ``torque_rms_at_<ref>s`` [N m], ``torque_tv_per_s_at_<ref>s`` [N m/s] and
    ``saturated_fraction_at_<ref>s`` [-] of the stable run at ``ref_period`` (NaN otherwise).
    """
    require_columns(df, ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period", "status",
                  "lsed_normalized"])
    tag = f"{ref_period:g}s"
    lsed_col = f"lsed_at_{tag}"
    extra = _axis_cols(df, axes)
    keys = ["setpoint.n", "setpoint.d", *extra, "controller.kind"]
    effort = [c for c in EFFORT_SUMMARY if c in df.columns]
    effort_cols = [f"{c}_at_{tag}" for c in effort]
    rows = []
    if len(df) == 0:
        empty = pd.DataFrame(columns=["curve", "n", "d", *extra, "controller", "runs", "stable",
                                      "unstable", "fastest_stable_period", "stable_edge",
                                      "last_unstable_period", "monotone_stability", lsed_col,
                                      f"ratio_to_feedforward_{tag}", f"ratio_to_sliding_mode_{tag}",
                                      *effort_cols])
        empty.attrs["axes"] = extra
        return empty
    for key, sub in df.groupby(keys, sort=True, dropna=False):
        n, d = int(key[0]), int(key[1])
        kind = key[-1]
        stable = (sub["status"] == "stable").to_numpy()
        e = stability_edges(sub["setpoint.period"], stable)
        at_ref = _stable_at(sub, ref_period)
        row = {
            "curve": (labels or {}).get((n, d), curve_name(n, d)),
            "n": n, "d": d,
            **{c: v for c, v in zip(extra, key[2:-1])},
            "controller": kind,
            "runs": int(len(sub)),
            "stable": int(stable.sum()),
            "unstable": int((~stable).sum()),
            "fastest_stable_period": e["fastest_stable"],
            "stable_edge": e["edge"],
            "last_unstable_period": e["last_unstable"],
            "monotone_stability": bool(e["monotone"] == 1.0) if not np.isnan(e["monotone"]) else None,
            lsed_col: _first_value(at_ref, "lsed_normalized"),
            **{col: _first_value(at_ref, c) for c, col in zip(effort, effort_cols)},
        }
        rows.append(row)
    out = pd.DataFrame(rows)
    order = sorted(range(len(out)), key=lambda i: (
        curve_rank(out.at[i, "n"], out.at[i, "d"]),
        tuple(str(out.at[i, c]) for c in extra), kind_rank(out.at[i, "controller"])))
    out = out.iloc[order].reset_index(drop=True)
    grp = ["n", "d", *extra]
    keys_of = [_group_key(r, grp) for _, r in out.iterrows()]
    for other in ("feedforward", "sliding_mode"):
        col = f"ratio_to_{other}_{tag}"
        ref_of: dict[tuple, float] = {}  # group -> LSED of ``other`` (its first row)
        for key, kind, lsed in zip(keys_of, out["controller"], out[lsed_col]):
            if kind == other:
                ref_of.setdefault(key, lsed)
        vals = []
        for key, kind, lsed in zip(keys_of, out["controller"], out[lsed_col]):
            ref = ref_of.get(key)
            if kind == other or ref is None or not np.isfinite(ref) or not np.isfinite(lsed) \
                    or ref <= 0:
                vals.append(float("nan"))
            else:
                vals.append(float(lsed / ref))
        out[col] = vals
    # the effort columns go after every existing column, so those keep their places and values
    out = out[[c for c in out.columns if c not in effort_cols] + effort_cols]
    out.attrs["axes"] = extra
    return out

