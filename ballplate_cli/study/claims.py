"""The thesis's Chapter 4 claims checked against a runs table (:func:`evaluate_claims`).

"About" claims on stability edges use a tolerance of +-0.5 s (:data:`EDGE_TOLERANCE`): a claim
"edge about c" agrees when the interval that must contain the true edge (see
:mod:`ballplate_cli.study.summary`) meets [c - 0.5, c + 0.5].

Most claims need only the standard columns of ``runs.csv`` (status, normalized LSED). The
smoothness claim also needs the plate's smoothness, which a run computes only when its config
asks for it (``metrics.measures``); :func:`measures_needed` says which runs it uses and what
they lack, and :func:`ballplate_cli.study.measures.claim_measures` measures just those runs for
:func:`evaluate_claims` (``measured``).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ballplate_cli.study.curves import curve_name, curve_rank, kind_rank
from ballplate_cli.study.summary import require_columns, stability_edges

__all__ = ["EDGE_TOLERANCE", "evaluate_claims", "measures_needed", "with_measured"]

#: Tolerance [s] for the thesis's "about T_r = ..." stability-edge statements.
EDGE_TOLERANCE = 0.5


def _average_ranks(v: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``v``, ties sharing the mean of their ranks (exact half-integers)."""
    order = np.argsort(v, kind="mergesort")
    sv = v[order]
    first = np.r_[True, sv[1:] != sv[:-1]]  # where each group of equal values starts
    group = first.cumsum()
    bounds = np.r_[np.nonzero(first)[0], len(v)]
    ranks = np.empty(len(v), dtype=float)
    ranks[order] = 0.5 * (bounds[group] + bounds[group - 1] + 1)
    return ranks


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (average ranks for ties); NaN with < 3 points or no spread.

    The Pearson correlation (``numpy.corrcoef``) of the average ranks, computed as
    ``scipy.stats.spearmanr`` computes it (the same value to the last bit), without importing
    ``scipy.stats`` (over a second of the report's time).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) < 3 or (x == x[0]).all() or (y == y[0]).all() or np.isnan(x).any() \
            or np.isnan(y).any():
        return float("nan")
    ranked = np.column_stack((_average_ranks(x), _average_ranks(y)))
    return float(np.corrcoef(ranked, rowvar=False)[1, 0])


def _f(v: float) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:g} s"


class _Runs:
    """Runs of one table indexed by curve and controller."""

    def __init__(self, df: pd.DataFrame):
        self.df = df

    def get(self, n: int, d: int, kind: str) -> pd.DataFrame:
        df = self.df
        m = (df["setpoint.n"].astype(int) == n) & (df["setpoint.d"].astype(int) == d) \
            & (df["controller.kind"] == kind)
        return df[m].sort_values("setpoint.period")

    def has_curve(self, n: int, d: int) -> bool:
        df = self.df
        return bool(((df["setpoint.n"].astype(int) == n) & (df["setpoint.d"].astype(int) == d)).any())

    def curves(self) -> list[tuple[int, int]]:
        pairs = self.df[["setpoint.n", "setpoint.d"]].astype(int).drop_duplicates()
        return sorted(((int(a), int(b)) for a, b in pairs.itertuples(index=False)),
                      key=lambda nd: curve_rank(*nd))

    def kinds(self, n: int, d: int) -> list[str]:
        df = self.df
        m = (df["setpoint.n"].astype(int) == n) & (df["setpoint.d"].astype(int) == d)
        present = list(dict.fromkeys(df.loc[m, "controller.kind"]))
        return sorted(present, key=kind_rank)


def _edges(sub: pd.DataFrame) -> dict[str, float]:
    return stability_edges(sub["setpoint.period"], (sub["status"] == "stable").to_numpy())


def _edge_check(sub: pd.DataFrame, claim_edge: float, tol: float) -> tuple[str | None, str]:
    """Compare the stability edge of one controller with 'edge at about claim_edge'.

    Returns (ok, text): ok is 'yes', 'no' or None (cannot tell from the grid).
    """
    if sub.empty:
        return None, "no runs"
    e = _edges(sub)
    lo_c, hi_c = claim_edge - tol, claim_edge + tol
    pmin, pmax = e["min_period"], e["max_period"]
    if np.isnan(e["edge"]):
        txt = f"unstable at the slowest period swept ({pmax:g} s)"
        if e["fastest_stable"] == e["fastest_stable"]:
            txt += f"; stable runs at {_stable_list(sub)}"
        return ("no" if pmax > hi_c else None), txt
    if np.isnan(e["last_unstable"]):
        txt = f"stable at every period swept, down to {pmin:g} s"
        if pmin < lo_c:
            return "no", txt
        return None, txt + " (sweep does not reach below the claimed edge)"
    # true edge in (last_unstable, edge]
    txt = (f"stable for all T_r >= {e['edge']:g} s, unstable at {e['last_unstable']:g} s")
    if e["monotone"] == 0.0:
        txt += f" (but stable again at {_stable_below(sub, e['last_unstable'])})"
    ok = e["last_unstable"] < hi_c and e["edge"] >= lo_c - 1e-9
    return ("yes" if ok else "no"), txt


def _stable_list(sub: pd.DataFrame, limit: int = 6) -> str:
    p = sub.loc[sub["status"] == "stable", "setpoint.period"].astype(float).tolist()
    s = ", ".join(f"{v:g}" for v in p[:limit])
    return (s + ", ...") if len(p) > limit else s + " s"


def _stable_below(sub: pd.DataFrame, period: float) -> str:
    p = sub.loc[(sub["status"] == "stable") & (sub["setpoint.period"].astype(float) < period),
                "setpoint.period"].astype(float).tolist()
    return ", ".join(f"{v:g}" for v in p) + " s"


def _verdict_from(oks: list[str | None]) -> str:
    known = [o for o in oks if o is not None]
    if not known:
        return "n/a"
    if len(known) < len(oks):
        return "partly" if "yes" in known else "disagree"
    if all(o == "yes" for o in known):
        return "agree"
    if any(o == "yes" for o in known):
        return "partly"
    return "disagree"


def _common_stable(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
    """Periods where both runs are stable with finite positive LSED: columns period, a, b."""
    def clean(x: pd.DataFrame) -> pd.Series:
        x = x[x["status"] == "stable"].copy()
        x["v"] = pd.to_numeric(x["lsed_normalized"], errors="coerce")
        x = x[np.isfinite(x["v"]) & (x["v"] > 0)]
        return x.groupby(x["setpoint.period"].astype(float).round(6))["v"].first()

    sa, sb = clean(a), clean(b)
    j = pd.concat([sa.rename("a"), sb.rename("b")], axis=1, join="inner").sort_index()
    return j.reset_index(names="period")


def _ratio_claim(a: pd.DataFrame, b: pd.DataFrame, name_a: str, name_b: str, factor: float
                 ) -> tuple[str, str]:
    """Is a's LSED at least ``factor`` times b's wherever both are stable?"""
    j = _common_stable(a, b)
    if j.empty:
        return "n/a", f"no period where {name_a} and {name_b} are both stable"
    ratio = j["a"] / j["b"]
    good = ratio >= factor
    k, m = int(good.sum()), len(j)
    if m == 1:
        txt = (f"{name_a}/{name_b} LSED ratio {ratio.iloc[0]:.3g} at the one common stable "
               f"period ({j['period'].iloc[0]:g} s); >= {factor:g} at {k}/{m}")
    else:
        txt = (f"{name_a}/{name_b} LSED ratio over {m} common stable periods "
               f"({j['period'].min():g}-{j['period'].max():g} s): min {ratio.min():.3g}, "
               f"median {ratio.median():.3g}, max {ratio.max():.3g}; >= {factor:g} at {k}/{m}")
    if k == m:
        return "agree", txt
    if k >= m / 2:
        bad = ", ".join(f"{p:g}" for p in j.loc[~good, "period"])
        return "partly", txt + f"; not at {bad} s"
    return "disagree", "Disagrees: " + txt


def _quadrifolium_runs(df: pd.DataFrame) -> bool:
    return bool(len(df)) and _Runs(df).has_curve(2, 1)


def measures_needed(df: pd.DataFrame) -> dict[str, tuple[str, ...]]:
    """The per-run measures the claims of :func:`evaluate_claims` use and ``df`` lacks.

    Returns ``run_id -> measure names`` (as in ``metrics.measures``): for the smoothness claim,
    ``("smoothness",)`` for each controller's run it compares (the quadrifolium at T_r = 6 s,
    :func:`ballplate_cli.analysis.smoothness.smoothness_claim_runs`) whose smoothness columns
    are missing or blank. Empty when ``df`` has no ``run_id`` column or no such run.
    """
    from ballplate_cli.analysis.smoothness import smoothness_claim_runs
    from ballplate_cli.config.measures import SMOOTHNESS, SMOOTHNESS_KEYS

    if "run_id" not in df.columns or not _quadrifolium_runs(df):
        return {}
    out: dict[str, tuple[str, ...]] = {}
    for row in smoothness_claim_runs(df).values():
        if row is None:
            continue
        have = all(k in row.index for k in SMOOTHNESS_KEYS) and not row[list(SMOOTHNESS_KEYS)].isna().any()
        if not have:
            out[str(row["run_id"])] = (SMOOTHNESS,)
    return out


def with_measured(df: pd.DataFrame, measured: dict[str, dict] | None) -> pd.DataFrame:
    """``df`` with the values of ``measured`` (``run_id -> {column: value}``) filled in, in a
    copy (columns added as needed; the other runs' cells of an added column are NaN)."""
    if not measured or "run_id" not in df.columns:
        return df
    df = df.copy()
    rows = df["run_id"].astype(str)
    for rid, values in measured.items():
        mask = (rows == rid).to_numpy()
        for key, value in values.items():
            if key not in df.columns:
                df[key] = np.nan
            df.loc[mask, key] = np.nan if value is None else value
    return df


def evaluate_claims(df: pd.DataFrame, *, tol: float = EDGE_TOLERANCE,
                    include_missing: bool = True,
                    measured: dict[str, dict] | None = None) -> list[dict]:
    """Check the thesis's Chapter 4 statements against a runs table.

    Returns a list of dicts with keys ``claim``, ``thesis`` (what the thesis says), ``ours``
    (what our runs show, with numbers) and ``verdict`` (``agree``, ``disagree``, ``partly``, or
    ``n/a`` when the runs cannot decide it). Claims about a curve that is not in ``df`` are
    reported as ``n/a`` unless ``include_missing`` is false, in which case they are omitted.

    ``measured`` (``run_id -> {column: value}``) holds per-run measures that ``df`` lacks and
    a claim uses (:func:`measures_needed`; measured by
    :func:`ballplate_cli.study.measures.claim_measures`). The smoothness claim is evaluated
    when the smoothness columns are in ``df`` or ``measured`` and omitted otherwise.
    """
    require_columns(df, ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period", "status",
                  "lsed_normalized"])
    df = with_measured(df, measured)
    R = _Runs(df)
    out: list[dict] = []

    def add(claim: str, thesis: str, ours: str, verdict: str, curve: tuple[int, int] | None):
        if curve is not None and not R.has_curve(*curve):
            if not include_missing:
                return
            ours, verdict = f"no {curve_name(*curve).lower()} (n={curve[0]}, d={curve[1]}) runs", "n/a"
        out.append({"claim": claim, "thesis": thesis, "ours": ours, "verdict": verdict})

    def missing_kinds(curve, kinds):
        return [k for k in kinds if R.get(*curve, k).empty]

    Q, D, T = (2, 1), (1, 2), (3, 1)

    # 1. quadrifolium: integral and sliding mode unstable below about 5.25 s
    thesis = ("Fig 4.1: 'At about T_r = 5.25 [s], the sliding mode and integral controllers go "
              "unstable.'")
    oks, parts = [], []
    for kind in ("integral", "sliding_mode"):
        ok, txt = _edge_check(R.get(*Q, kind), 5.25, tol)
        oks.append(ok)
        parts.append(f"{kind}: {txt}")
    miss = missing_kinds(Q, ["integral", "sliding_mode"])
    verdict = _verdict_from(oks) if len(miss) < 2 else "n/a"
    ours = "; ".join(parts) + f" (tolerance +-{tol:g} s)"
    if verdict == "disagree":
        ours = "Disagrees: " + ours
    add("Quadrifolium: integral and sliding mode go unstable below about T_r = 5.25 s",
        thesis, ours, verdict, Q)

    # 2. quadrifolium: feed-forward stable down to about 3.75 s
    thesis = ("Fig 4.1 / Fig 3.29: the feed-forward controller 'goes unstable at a significantly "
              "faster setpoint, around T_r = 3.75 [s]' (and is stable at 3.75 s in Fig 3.29).")
    sub = R.get(*Q, "feedforward")
    ok, txt = _edge_check(sub, 3.75, tol)
    verdict = "n/a" if sub.empty else _verdict_from([ok])
    ours = f"feedforward: {txt} (tolerance +-{tol:g} s)"
    if verdict == "disagree":
        ours = "Disagrees: " + ours
    add("Quadrifolium: feed-forward stable down to about T_r = 3.75 s", thesis, ours, verdict, Q)

    # 3. quadrifolium: feed-forward LSED orders of magnitude below the others
    thesis = ("Fig 4.1 / Sec 5.3: feed-forward LSED is 'orders of magnitude lower' than the "
              "integral and sliding-mode controllers where they are stable.")
    verds, parts = [], []
    ff = R.get(*Q, "feedforward")
    for kind in ("integral", "sliding_mode"):
        v, txt = _ratio_claim(R.get(*Q, kind), ff, kind, "feedforward", 10.0)
        verds.append(v)
        parts.append(txt)
    verdict = _combine(verds)
    ours = "; ".join(p.removeprefix("Disagrees: ") for p in parts)
    if verdict == "disagree":
        ours = "Disagrees: " + ours
    add("Quadrifolium: feed-forward LSED >= 10x below integral and sliding mode where stable",
        thesis, ours, verdict, Q)

    # 4. quadrifolium: sliding mode below integral where both stable
    thesis = ("Ch 3 / Fig 4.1: 'the SISO sliding mode controller was shown to perform better than "
              "the FSFB with integral action controller ... Figure 4.1 confirms this'.")
    v, txt = _ratio_claim(R.get(*Q, "integral"), R.get(*Q, "sliding_mode"), "integral",
                          "sliding_mode", 1.0)
    add("Quadrifolium: sliding mode LSED below integral where both are stable", thesis, txt, v, Q)

    # 5. Dürer folium: integral stable at faster periods than sliding mode
    thesis = ("Fig 4.2: 'the integral controller is actually able to produce more aggressive "
              "trajectories than that of the sliding mode controller'.")
    a, b = R.get(*D, "integral"), R.get(*D, "sliding_mode")
    if a.empty or b.empty:
        v, txt = "n/a", "need both integral and sliding_mode runs"
    else:
        ea, eb = _edges(a), _edges(b)
        txt = (f"integral: fastest stable {_f(ea['fastest_stable'])}, stable for all T_r >= "
               f"{_f(ea['edge'])}; sliding_mode: fastest stable {_f(eb['fastest_stable'])}, "
               f"stable for all T_r >= {_f(eb['edge'])}")
        v = _faster(ea, eb)
        if v == "disagree":
            txt = "Disagrees: " + txt
    add("Dürer folium: integral stable at faster periods than sliding mode", thesis, txt, v, D)

    # 6. Dürer folium: sliding mode better than integral where both are stable
    thesis = "Fig 4.2: 'For results where they are both stable, however, the sliding mode controller still performs better.'"
    v, txt = _ratio_claim(R.get(*D, "integral"), R.get(*D, "sliding_mode"), "integral",
                          "sliding_mode", 1.0)
    add("Dürer folium: sliding mode LSED below integral where both are stable", thesis, txt, v, D)

    # 7. trifolium: sliding-mode stability not monotone in T_r
    thesis = ("Fig 4.3: the sliding mode controller 'produces a stable response at one trajectory "
              "and an unstable response at a slower trajectory'.")
    sub = R.get(*T, "sliding_mode")
    if sub.empty or sub["setpoint.period"].nunique() < 2:
        v, txt = "n/a", "fewer than two sliding_mode periods"
    else:
        e = _edges(sub)
        if e["monotone"] == 0.0:
            v = "agree"
            txt = (f"sliding_mode unstable at {e['last_unstable']:g} s but stable at the faster "
                   f"{_stable_below(sub, e['last_unstable'])}")
        else:
            v = "disagree"
            if np.isnan(e["last_unstable"]):
                txt = f"Disagrees: sliding_mode stable at every period swept ({_stable_list(sub)})"
            elif np.isnan(e["fastest_stable"]):
                txt = "Disagrees: sliding_mode unstable at every period swept"
            else:
                txt = (f"Disagrees: stability is monotone in T_r: stable for all T_r >= "
                       f"{e['edge']:g} s, unstable at every period <= {e['last_unstable']:g} s")
    add("Trifolium: sliding-mode stability is not monotone in T_r (stable below an unstable period)",
        thesis, txt, v, T)

    # 8. every curve: LSED grows as T_r shrinks (Spearman(T_r, LSED) < 0 over stable runs)
    thesis = ("Ch 4: nonlinearity error 'increases with the frequency of the setpoint for all "
              "studies conducted' (LSED grows as T_r shrinks).")
    for curve in R.curves():
        parts, oks = [], []
        for kind in R.kinds(*curve):
            sub = R.get(*curve, kind)
            sub = sub[sub["status"] == "stable"]
            v = pd.to_numeric(sub["lsed_normalized"], errors="coerce")
            m = np.isfinite(v.to_numpy(dtype=float))
            rho = _spearman(sub["setpoint.period"].to_numpy(dtype=float)[m],
                            v.to_numpy(dtype=float)[m])
            if np.isnan(rho):
                parts.append(f"{kind}: n/a ({int(m.sum())} stable run(s), need 3)")
                continue
            oks.append("yes" if rho < 0 else "no")
            parts.append(f"{kind}: Spearman rho = {rho:+.2f} over {int(m.sum())} stable runs")
        verdict = "n/a" if not oks else (
            "agree" if all(o == "yes" for o in oks)
            else "partly" if any(o == "yes" for o in oks) else "disagree")
        ours = "; ".join(parts)
        if verdict == "disagree":
            ours = "Disagrees: " + ours
        add(f"{curve_name(*curve)} (n={curve[0]}, d={curve[1]}): LSED grows as T_r shrinks, "
            "for every controller", thesis, ours, verdict, None)

    # 9. every curve: feed-forward best (lowest LSED at common stable periods, fastest edge)
    thesis = ("Ch 4 / Sec 5.3: feed-forward 'performs better than the other two designs over a "
              "wide range of trajectories and is stable for more aggressive dynamics'.")
    for curve in R.curves():
        kinds = R.kinds(*curve)
        if "feedforward" not in kinds or len(kinds) < 2:
            continue
        ff = R.get(*curve, "feedforward")
        eff = _edges(ff)
        parts, oks = [], []
        for kind in kinds:
            if kind == "feedforward":
                continue
            other = R.get(*curve, kind)
            eo = _edges(other)
            j = _common_stable(other, ff)
            if not j.empty:
                better = bool((j["b"] < j["a"]).all())
                oks.append("yes" if better else "no")
                parts.append(f"feedforward LSED below {kind} at {int((j['b'] < j['a']).sum())}/"
                             f"{len(j)} common stable periods")
            if not (np.isnan(eff["last_unstable"]) and np.isnan(eo["last_unstable"])):
                kf = math.inf if np.isnan(eff["edge"]) else eff["edge"]
                ko = math.inf if np.isnan(eo["edge"]) else eo["edge"]
                oks.append("yes" if kf < ko else "no")
                parts.append(f"feedforward stable for all T_r >= {_f(eff['edge'])} vs {kind} "
                             f">= {_f(eo['edge'])}")
        verdict = _verdict_from(oks) if oks else "n/a"
        ours = "; ".join(parts) or "no comparable runs"
        if verdict == "disagree":
            ours = "Disagrees: " + ours
        add(f"{curve_name(*curve)} (n={curve[0]}, d={curve[1]}): feed-forward has the lowest LSED "
            "and is stable at the fastest periods", thesis, ours, verdict, None)

    # Section 2.3 / 3.2: "qualitatively pleasing" -- sliding mode out of sync, the others in sync
    from ballplate_cli.analysis.smoothness import SMOOTHNESS_KEYS, smoothness_claim_from_runs

    if R.has_curve(*Q) and all(k in df.columns for k in SMOOTHNESS_KEYS):
        c = smoothness_claim_from_runs(df)
        add(c["claim"], c["thesis"], c["ours"], c["verdict"], Q)
    return out


def _combine(verds: list[str]) -> str:
    known = [v for v in verds if v != "n/a"]
    if not known:
        return "n/a"
    if all(v == "agree" for v in known) and len(known) == len(verds):
        return "agree"
    if all(v == "disagree" for v in known):
        return "disagree"
    return "partly"


def _faster(ea: dict, eb: dict) -> str:
    """Is A stable at faster periods than B? Compare stability edges, then fastest stable runs."""
    def key(e):  # edge; NaN (never stable at the top) counts as +inf
        return math.inf if np.isnan(e["edge"]) else e["edge"]

    ka, kb = key(ea), key(eb)
    if math.isinf(ka) and math.isinf(kb):
        return "n/a"
    # both stable at every swept period: the grid cannot separate them
    if np.isnan(ea["last_unstable"]) and np.isnan(eb["last_unstable"]):
        return "n/a"
    fa = math.inf if np.isnan(ea["fastest_stable"]) else ea["fastest_stable"]
    fb = math.inf if np.isnan(eb["fastest_stable"]) else eb["fastest_stable"]
    if ka < kb:
        return "agree" if fa <= fb else "partly"
    if ka == kb:
        return "partly" if fa < fb else "disagree"
    return "partly" if fa < fb else "disagree"

