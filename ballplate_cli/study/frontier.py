"""The frontier study's goals: the torque-aware controller against feed-forward.

:func:`frontier_claims` states each target of ``studies/frontier.yaml`` with the measured
numbers and a verdict, in the claim-row format of :mod:`ballplate_cli.study.claims`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ballplate_cli.study.curves import curve_name

KIND = "optimal_tracking"


def _sel(df: pd.DataFrame, kind: str, n: int | None = None, d: int | None = None) -> pd.DataFrame:
    m = df["controller.kind"] == kind
    if n is not None:
        m &= (df["setpoint.n"].astype(int) == n) & (df["setpoint.d"].astype(int) == d)
    return df[m]


def frontier_claims(df: pd.DataFrame) -> list[dict]:
    """Target rows: T_r = 3.5 s quadrifolium < 1 mm; stable for every curve and T_r; at or below
    feed-forward wherever it is stable; >= 10x below it on the quadrifolium at 6 s."""
    if KIND not in set(df["controller.kind"]):
        return []
    out = []
    period = df["setpoint.period"].astype(float)
    df = df.assign(**{"setpoint.period": period})
    q = _sel(df, KIND, 2, 1)
    row = q[np.isclose(q["setpoint.period"], 3.5)]
    if len(row):
        v = float(row["lsed_normalized"].iloc[0])
        ok = row["status"].iloc[0] == "stable" and v < 1e-3
        out.append({"claim": "Quadrifolium at T_r = 3.5 s: normalized LSED < 1 mm (thesis feed-forward: unstable)",
                    "thesis": "not in the thesis", "ours": f"{row['status'].iloc[0]}, LSED {v * 1e3:.3g} mm",
                    "verdict": "agree" if ok else "disagree"})
    opt = _sel(df, KIND)
    bad = opt[opt["status"] != "stable"]
    lo, hi = float(opt["setpoint.period"].min()), float(opt["setpoint.period"].max())
    curves = sorted({(int(a), int(b)) for a, b in zip(opt["setpoint.n"], opt["setpoint.d"])})
    ours = (f"{len(opt) - len(bad)} of {len(opt)} runs stable ({len(curves)} curves, T_r {lo:g}-{hi:g} s)"
            + ("" if bad.empty else "; not stable: " + ", ".join(
                f"{curve_name(int(r['setpoint.n']), int(r['setpoint.d']))} {r['setpoint.period']:g} s ({r['status']})"
                for _, r in bad.head(8).iterrows())))
    out.append({"claim": "Every rose curve stays stable (ball on the plate) for every T_r from 2 to 10 s",
                "thesis": "not in the thesis", "ours": ours, "verdict": "agree" if bad.empty else "disagree"})
    ff = _sel(df, "feedforward")
    if len(ff):
        keys = ["setpoint.n", "setpoint.d", "setpoint.period"]
        j = ff[ff["status"] == "stable"].merge(opt, on=keys, suffixes=("_ff", "_opt"))
        worse = j[~(j["lsed_normalized_opt"] <= j["lsed_normalized_ff"])]
        ratio = (j["lsed_normalized_ff"] / j["lsed_normalized_opt"]).replace([np.inf], np.nan)
        out.append({"claim": "LSED at or below feed-forward's wherever feed-forward is stable",
                    "thesis": "not in the thesis",
                    "ours": f"{len(j) - len(worse)} of {len(j)} common runs; feed-forward / ours = "
                            f"{np.nanmin(ratio):.3g}-{np.nanmax(ratio):.3g}x" if len(j) else "no common stable runs",
                    "verdict": ("agree" if worse.empty else "disagree") if len(j) else "n/a"})
        six = j[(j["setpoint.n"].astype(int) == 2) & (j["setpoint.d"].astype(int) == 1)
                & np.isclose(j["setpoint.period"], 6.0)]
        if len(six):
            r = float(six["lsed_normalized_ff"].iloc[0] / six["lsed_normalized_opt"].iloc[0])
            out.append({"claim": "Quadrifolium at T_r = 6 s: at least 10x below feed-forward",
                        "thesis": "not in the thesis", "ours": f"{r:.3g}x below",
                        "verdict": "agree" if r >= 10 else "disagree"})
    return out
