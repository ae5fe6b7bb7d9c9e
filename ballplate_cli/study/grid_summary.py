"""Summary of a study with a ``grid`` (the hardware studies): one row per setting.

:func:`grid_summary` groups a study's runs table by curve, controller and every grid field
except the *draw* fields (:data:`DRAW_FIELDS`, ``seed``: repeated random draws of the same
setting, summarized as a distribution). Per group: ``runs``, ``stable``, ``stable_share``;
with more than one period the ``fastest_stable_period`` and ``stable_edge`` [s]
(:func:`ballplate_cli.study.summary.stability_edges`); at the reference period the normalized
LSED [m] of the stable runs (``lsed`` = median; with draws also ``lsed_min``, ``lsed_p10``,
``lsed_p90``, ``lsed_max``) and, when the runs have them, the median ``peak_deviation`` [m] and
``recovery_time`` [s] (NaN when any run of the group did not recover), and last, when the runs
have them, the median effort of the same stable runs: ``torque_rms`` [N m], ``torque_tv_per_s``
[N m/s] and ``saturated_fraction`` [-] (:data:`ballplate_cli.study.summary.EFFORT_SUMMARY`,
over the whole run).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ballplate_cli.study.curves import curve_name, curve_rank, kind_rank
from ballplate_cli.study.summary import EFFORT_SUMMARY, REFERENCE_PERIOD, stability_edges

__all__ = ["DRAW_FIELDS", "grid_summary", "reference_period", "setting_fields"]

#: Grid fields that draw repeated random realizations of one setting (summarized as a spread).
DRAW_FIELDS = ("seed",)


def setting_fields(grid_fields: list[str]) -> list[str]:
    """The grid fields that define a setting (all but :data:`DRAW_FIELDS`)."""
    return [f for f in grid_fields if f not in DRAW_FIELDS]


def reference_period(periods) -> float:
    """:data:`REFERENCE_PERIOD` when swept, else the slowest period swept [s]."""
    p = np.asarray(sorted(set(float(x) for x in periods)))
    if not p.size:
        return REFERENCE_PERIOD
    return REFERENCE_PERIOD if np.isclose(p, REFERENCE_PERIOD).any() else float(p[-1])


def grid_summary(df: pd.DataFrame, grid_fields: list[str],
                 labels: dict[tuple[int, int], str] | None = None) -> pd.DataFrame:
    """One row per curve x controller x setting (see the module docstring)."""
    setting = [f for f in setting_fields(grid_fields) if f in df.columns]
    draws = any(f in df.columns for f in DRAW_FIELDS if f in grid_fields)
    if not len(df):
        return pd.DataFrame(columns=["curve", "controller", *setting, "runs", "stable",
                                     "stable_share", "lsed"])
    ref = reference_period(df["setpoint.period"])
    multi_period = df["setpoint.period"].nunique() > 1
    rows = []
    keys = ["setpoint.n", "setpoint.d", "controller.kind", *setting]
    for key, sub in df.groupby(keys, sort=False, dropna=False):
        n, d, kind = int(key[0]), int(key[1]), key[2]
        stable = (sub["status"] == "stable").to_numpy()
        row = {"curve": (labels or {}).get((n, d), curve_name(n, d)), "n": n, "d": d,
               "controller": kind, **dict(zip(setting, key[3:])),
               "runs": int(len(sub)), "stable": int(stable.sum()),
               "stable_share": float(stable.mean())}
        if multi_period:
            e = stability_edges(sub["setpoint.period"], stable)
            row["fastest_stable_period"] = e["fastest_stable"]
            row["stable_edge"] = e["edge"]
        at = sub[np.isclose(sub["setpoint.period"].astype(float), ref, atol=1e-6)]
        ok = at[at["status"] == "stable"]
        vals = pd.to_numeric(ok["lsed_normalized"], errors="coerce").dropna().to_numpy()
        row["lsed"] = float(np.median(vals)) if vals.size else np.nan
        if draws:
            row["runs_at_ref"] = int(len(at))
            row["stable_share_at_ref"] = float((at["status"] == "stable").mean()) if len(at) else np.nan
            for name, q in (("lsed_min", 0), ("lsed_p10", 10), ("lsed_p90", 90), ("lsed_max", 100)):
                row[name] = float(np.percentile(vals, q)) if vals.size else np.nan
        if "peak_deviation" in sub.columns:
            pk = pd.to_numeric(at["peak_deviation"], errors="coerce").to_numpy(float)
            rt = pd.to_numeric(at["recovery_time"], errors="coerce").to_numpy(float)
            row["peak_deviation"] = float(np.nanmedian(pk)) if np.isfinite(pk).any() else np.nan
            row["recovery_time"] = (float(np.median(rt)) if rt.size and np.isfinite(rt).all()
                                    else np.nan)
        for c in EFFORT_SUMMARY:
            if c in sub.columns:
                ev = pd.to_numeric(ok[c], errors="coerce").dropna().to_numpy(float)
                row[c] = float(np.median(ev)) if ev.size else np.nan
        rows.append(row)
    out = pd.DataFrame(rows)
    order = sorted(range(len(out)), key=lambda i: (
        curve_rank(out.at[i, "n"], out.at[i, "d"]), kind_rank(out.at[i, "controller"]),
        tuple(_sort_key(out.at[i, f]) for f in setting)))
    out = out.iloc[order].reset_index(drop=True)
    out.attrs["reference_period"] = ref
    return out


def _sort_key(v):
    try:
        return (0, float(v), "")
    except (TypeError, ValueError):
        return (1, 0.0, str(v))
