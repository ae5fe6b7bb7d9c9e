"""LSED studies (thesis Chapter 4 and Appendix A): study files, run expansion, summary, claims.

A *study* is a grid of simulations -- rose curves x controllers x periods T_r -- that share one
base configuration, plus what to make of the results: one normalized-LSED figure per curve
(Figs 4.1-4.3, A.1-A.4), optional setpoint-curve panels (Figs A.3a, A.4a), a summary table and a
check of the thesis's Chapter 4 claims against our numbers.

Study YAML format
-----------------
::

    name: chapter4                      # required; [A-Za-z0-9_.-]+, used for run names
    title: "Chapter 4: normalized LSED studies"   # optional (defaults to name)
    description: "..."                  # optional free text copied into the report
    base:                               # optional; a simulate config dict (same schema)
      plant: {model: coupled}
      setpoint: {kind: rose, r: 0.15}
      integrator: {dt: 0.002}
    periods: "3:10:0.25"                # required; see below
    controllers: [integral, sliding_mode, feedforward]   # required, non-empty, unique
    curves:                             # required, non-empty
      - {label: "Quadrifolium", n: 2, d: 1, figure: "Fig 4.1"}
      - {label: "Rose n=2 d=3", n: 2, d: 3, figure: "Fig A.3", setpoint_panel: true}
    setpoint_panels: false              # optional; true = a setpoint panel for every curve
    claims: true                        # optional (default true); evaluate Chapter 4 claims
    refine_edges: 0.02                  # optional [s]; resample between a curve/controller's
                                        # last unstable period and its stability edge

``periods`` is ``"start:stop:step"`` (stop inclusive), a comma list ``"5,6"``, a YAML list of
numbers, or one number; all must be positive. A curve's ``label`` defaults to the rose's name
(Quadrifolium, Dürer folium, ...), ``figure`` is optional, ``setpoint_panel`` overrides the
study-wide ``setpoint_panels``. Unknown keys are errors (typos should not silently change a
study). Every error is a :class:`ValueError` naming the file and the field.

Each run's config is the deep merge of ``base`` with
``{name, controller: {kind}, setpoint: {kind: rose, n, d, period}}``; :func:`study_configs`
returns ``(configs, swept_fields)``, the swept fields being :data:`SWEPT_FIELDS` (dotted names,
as they appear as ``runs.csv`` columns). Gains and ``tau``
are not set by the study files shipped in ``studies/``, so each controller uses its thesis gains
and its per-kind default time constant.

Results
-------
:func:`summarize` and :func:`evaluate_claims` take the sweep's runs table (one row per run with
the swept columns, ``status`` and ``lsed_normalized``); :func:`write_study_outputs` (in
:mod:`ballplate_cli.study.report`) writes figures, CSV tables and ``report.md``.

Definitions used in the summary and the claims
  * *fastest stable period*: the smallest T_r whose run is stable.
  * *stability edge*: the smallest X such that every run with T_r >= X is stable (NaN when the
    slowest run is unstable). Below the edge lies the *last unstable period*. Because the sweep
    is a grid, the true edge lies in (last unstable period, edge]; when every run is stable it
    lies at or below the fastest period swept.
  * "about" claims on edges use a tolerance of +-0.5 s: a claim "edge about c" agrees when the
    interval that must contain the true edge meets [c - 0.5, c + 0.5].
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

__all__ = [
    "Curve",
    "Study",
    "SWEPT_FIELDS",
    "ROSE_NAMES",
    "EDGE_TOLERANCE",
    "REFERENCE_PERIOD",
    "load_study",
    "parse_periods",
    "study_configs",
    "swept_fields",
    "deep_merge",
    "curve_name",
    "slugify",
    "stability_edges",
    "summarize",
    "evaluate_claims",
    "write_study_outputs",
]

#: Dotted names of the fields a study sweeps (the ``runs.csv`` columns that identify a run).
SWEPT_FIELDS = ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period"]

#: Names the thesis gives the rose curves, by (n, d) in lowest terms.
ROSE_NAMES = {
    (2, 1): "Quadrifolium",
    (1, 2): "Dürer folium",
    (3, 1): "Trifolium",
    (1, 1): "Circle",
    (1, 3): "Limaçon trisectrix",
}

#: Tolerance [s] for the thesis's "about T_r = ..." stability-edge statements.
EDGE_TOLERANCE = 0.5
#: Period [s] at which the summary compares controllers (the period of Figs 3.7, 3.12, 3.28).
REFERENCE_PERIOD = 6.0

_TOP_KEYS = {"name", "title", "description", "base", "periods", "controllers", "curves",
             "setpoint_panels", "claims", "refine_edges"}
_CURVE_KEYS = {"label", "n", "d", "figure", "setpoint_panel"}
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_KIND_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Curve:
    """One rose curve of a study."""

    label: str
    n: int
    d: int
    figure: str | None = None
    setpoint_panel: bool = False

    @property
    def slug(self) -> str:
        return slugify(self.label)


@dataclass
class Study:
    """A parsed study file (see the module docstring for the YAML format)."""

    name: str
    title: str
    base: dict
    periods: list[float]
    controllers: list[str]
    curves: list[Curve]
    claims: bool = True
    description: str = ""
    path: Path | None = None
    refine_edges: float | None = None
    periods_spec: Any = None
    extra: dict = field(default_factory=dict)

    @property
    def r(self) -> float | None:
        sp = self.base.get("setpoint") if isinstance(self.base, dict) else None
        return sp.get("r") if isinstance(sp, dict) else None


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------


def slugify(text: str) -> str:
    """ASCII file-name slug: 'Dürer folium' -> 'durer_folium'."""
    import unicodedata

    s = unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode("ascii")
    s = re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_").lower()
    return s or "curve"


def curve_name(n: int, d: int) -> str:
    """The thesis's name of the rose (n, d), or 'rose n=.. d=..'."""
    g = math.gcd(int(n), int(d)) or 1
    return ROSE_NAMES.get((int(n) // g, int(d) // g), f"Rose n={int(n)} d={int(d)}")


_CURVE_ORDER = list(ROSE_NAMES)
_KIND_ORDER = ["integral", "sliding_mode", "feedforward", "feedforward_off"]


def _curve_rank(n: int, d: int) -> tuple:
    g = math.gcd(int(n), int(d)) or 1
    key = (int(n) // g, int(d) // g)
    return (_CURVE_ORDER.index(key) if key in _CURVE_ORDER else len(_CURVE_ORDER), int(n), int(d))


def _kind_rank(kind: str) -> tuple:
    return (_KIND_ORDER.index(kind) if kind in _KIND_ORDER else len(_KIND_ORDER), str(kind))


def parse_periods(spec: Any, *, where: str = "periods") -> list[float]:
    """Periods from ``"a:b:step"`` (inclusive), ``"5,6"``, a list, or a number; sorted, unique."""

    def num(v: Any) -> float:
        if isinstance(v, bool):
            raise ValueError(f"{where}: {v!r} is not a number")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {v!r} is not a number") from None
        if not math.isfinite(f) or f <= 0:
            raise ValueError(f"{where}: periods must be positive finite seconds, got {v!r}")
        return f

    if spec is None:
        raise ValueError(f"{where}: missing (e.g. \"3:10:0.25\" or [5, 6])")
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        vals = [num(spec)]
    elif isinstance(spec, (list, tuple)):
        vals = [num(v) for v in spec]
    elif isinstance(spec, str):
        s = spec.strip()
        if ":" in s:
            parts = s.split(":")
            if len(parts) != 3:
                raise ValueError(f"{where}: range must be \"start:stop:step\", got {spec!r}")
            a, b, step = (num(p) for p in parts)
            if b < a:
                raise ValueError(f"{where}: stop {b:g} is below start {a:g} in {spec!r}")
            count = int(math.floor((b - a) / step + 1e-9)) + 1
            if count > 100000:
                raise ValueError(f"{where}: {spec!r} expands to {count} periods")
            vals = [a + i * step for i in range(count)]
        else:
            vals = [num(p) for p in s.split(",") if p.strip()]
    else:
        raise ValueError(f"{where}: expected a string, list or number, got {type(spec).__name__}")
    if not vals:
        raise ValueError(f"{where}: no periods in {spec!r}")
    return sorted({round(v, 9) for v in vals})


def _err(src: str, fieldname: str, msg: str) -> ValueError:
    return ValueError(f"{src}: field '{fieldname}': {msg}")


def _int_field(src: str, fieldname: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) != int(v) or int(v) <= 0:
        raise _err(src, fieldname, f"must be a positive integer, got {v!r}")
    return int(v)


def load_study(path: str | Path) -> Study:
    """Read and validate a study YAML file; raise ValueError naming the file and field."""
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{src}: cannot read study file: {exc}") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{src}: not valid YAML: {exc}") from exc
    study = study_from_dict(raw, source=src)
    study.path = path
    return study


def study_from_dict(raw: Any, *, source: str = "<study>") -> Study:
    """Validate a study mapping (the parsed YAML); see :func:`load_study`."""
    src = source
    if not isinstance(raw, dict):
        raise ValueError(f"{src}: a study file must be a mapping, got {type(raw).__name__}")
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        raise _err(src, unknown[0], f"unknown key (allowed: {', '.join(sorted(_TOP_KEYS))})")

    name = raw.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _err(src, "name", f"required, letters/digits/_.- only, got {name!r}")
    title = raw.get("title", name)
    if not isinstance(title, str):
        raise _err(src, "title", f"must be a string, got {title!r}")
    description = raw.get("description", "") or ""
    if not isinstance(description, str):
        raise _err(src, "description", "must be a string")

    base = raw.get("base", {}) or {}
    if not isinstance(base, dict):
        raise _err(src, "base", f"must be a mapping (a simulate config), got {type(base).__name__}")
    for sec in ("controller", "plant", "setpoint", "integrator"):
        if sec in base and base[sec] is not None and not isinstance(base[sec], dict):
            raise _err(src, f"base.{sec}", f"must be a mapping, got {base[sec]!r}")
    sp = base.get("setpoint") or {}
    if sp.get("kind", "rose") != "rose":
        raise _err(src, "base.setpoint.kind", f"an LSED study sweeps rose curves, got {sp['kind']!r}")
    if "r" in sp:
        r = sp["r"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (r > 0):
            raise _err(src, "base.setpoint.r", f"must be a positive number [m], got {r!r}")

    try:
        periods = parse_periods(raw.get("periods"), where=f"{src}: field 'periods'")
    except ValueError as exc:
        msg = str(exc)
        if not msg.startswith(src):
            msg = f"{src}: field 'periods': {msg}"
        raise ValueError(msg) from None

    ctrls = raw.get("controllers")
    if isinstance(ctrls, str):
        ctrls = [ctrls]
    if not isinstance(ctrls, list) or not ctrls:
        raise _err(src, "controllers", f"required non-empty list of controller kinds, got {ctrls!r}")
    for i, c in enumerate(ctrls):
        if not isinstance(c, str) or not _KIND_RE.match(c):
            raise _err(src, f"controllers[{i}]", f"not a controller kind: {c!r}")
    if len(set(ctrls)) != len(ctrls):
        raise _err(src, "controllers", f"duplicate entries in {ctrls}")

    panels_all = raw.get("setpoint_panels", False)
    if not isinstance(panels_all, bool):
        raise _err(src, "setpoint_panels", f"must be true or false, got {panels_all!r}")
    claims = raw.get("claims", True)
    if not isinstance(claims, bool):
        raise _err(src, "claims", f"must be true or false, got {claims!r}")
    refine = raw.get("refine_edges")
    if refine is not None and (isinstance(refine, bool) or not isinstance(refine, (int, float))
                               or not 0 < refine < 1):
        raise _err(src, "refine_edges", f"must be a step in seconds, 0 < step < 1, or null; got {refine!r}")

    rc = raw.get("curves")
    if not isinstance(rc, list) or not rc:
        raise _err(src, "curves", "required non-empty list of {label, n, d[, figure]}")
    curves: list[Curve] = []
    seen: set[tuple[int, int]] = set()
    slugs: set[str] = set()
    for i, c in enumerate(rc):
        f = f"curves[{i}]"
        if not isinstance(c, dict):
            raise _err(src, f, f"must be a mapping with n and d, got {c!r}")
        unk = sorted(set(c) - _CURVE_KEYS)
        if unk:
            raise _err(src, f"{f}.{unk[0]}", f"unknown key (allowed: {', '.join(sorted(_CURVE_KEYS))})")
        for k in ("n", "d"):
            if k not in c:
                raise _err(src, f"{f}.{k}", "required")
        n = _int_field(src, f"{f}.n", c["n"])
        d = _int_field(src, f"{f}.d", c["d"])
        if (n, d) in seen:
            raise _err(src, f, f"duplicate curve n={n} d={d}")
        seen.add((n, d))
        label = c.get("label") or curve_name(n, d)
        if not isinstance(label, str):
            raise _err(src, f"{f}.label", f"must be a string, got {label!r}")
        fig = c.get("figure")
        if fig is not None and not isinstance(fig, str):
            raise _err(src, f"{f}.figure", f"must be a string, got {fig!r}")
        panel = c.get("setpoint_panel", panels_all)
        if not isinstance(panel, bool):
            raise _err(src, f"{f}.setpoint_panel", f"must be true or false, got {panel!r}")
        curve = Curve(label=label, n=n, d=d, figure=fig, setpoint_panel=panel)
        if curve.slug in slugs:
            raise _err(src, f"{f}.label", f"label {label!r} gives a file name used by another curve")
        slugs.add(curve.slug)
        curves.append(curve)

    return Study(name=name, title=title, base=copy.deepcopy(base), periods=periods,
                 controllers=list(ctrls), curves=curves, claims=claims, description=description,
                 periods_spec=raw.get("periods"),
                 refine_edges=None if refine is None else float(refine))


# --------------------------------------------------------------------------------------------
# expansion
# --------------------------------------------------------------------------------------------


def deep_merge(base: dict, over: dict) -> dict:
    """Recursive merge: mappings merge key by key, anything else in ``over`` replaces."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def swept_fields(study: Study | None = None) -> list[str]:
    """Dotted names of the swept fields (the same for every study: :data:`SWEPT_FIELDS`)."""
    return list(SWEPT_FIELDS)


def _period_text(p: float) -> str:
    return f"{p:g}"


def study_configs(study: Study) -> tuple[list[dict], list[str]]:
    """Expand a study into run configs; return ``(configs, swept_fields)``.

    ``configs`` has one config dict per curve x controller x period (in that nesting order):
    ``base`` deep-merged with ``{name, controller: {kind}, setpoint: {kind: rose, n, d,
    period}}``. ``swept_fields`` is :data:`SWEPT_FIELDS`, the dotted names under which the
    sweep records the varied values in ``runs.csv``.
    """
    out = []
    for curve in study.curves:
        for kind in study.controllers:
            for p in study.periods:
                over = {
                    "name": f"{study.name}-{curve.slug}-{kind}-T{_period_text(p)}",
                    "controller": {"kind": kind},
                    "setpoint": {"kind": "rose", "n": curve.n, "d": curve.d, "period": float(p)},
                }
                out.append(deep_merge(study.base, over))
    return out, swept_fields(study)


def refinement_configs(study: Study, df: pd.DataFrame) -> list[dict]:
    """Extra runs that locate each curve/controller's stability edge more finely.

    For every curve and controller whose coarse grid has a stability edge E (every period >= E
    stable) and a last unstable period U < E, the periods strictly between U and E at the
    ``refine_edges`` step are added (the thesis: "a higher density of periods may be necessary"
    to see non-monotone stability). Returns [] when ``refine_edges`` is unset.
    """
    step = study.refine_edges
    if not step:
        return []
    out = []
    for curve in study.curves:
        for kind in study.controllers:
            sub = df[(df["setpoint.n"] == curve.n) & (df["setpoint.d"] == curve.d)
                     & (df["controller.kind"] == kind)]
            if sub.empty:
                continue
            periods = sub["setpoint.period"].to_numpy(float)
            stable = (sub["status"] == "stable").to_numpy()
            st = stability_edges(periods, stable)
            edge, last_unstable = st["edge"], st["last_unstable"]
            if math.isnan(edge) or math.isnan(last_unstable):
                continue
            k = 1
            have = set(np.round(periods, 9))
            while last_unstable + k * step < edge - 1e-9:
                p = round(last_unstable + k * step, 9)
                k += 1
                if p in have:
                    continue
                over = {
                    "name": f"{study.name}-{curve.slug}-{kind}-T{_period_text(p)}",
                    "controller": {"kind": kind},
                    "setpoint": {"kind": "rose", "n": curve.n, "d": curve.d, "period": float(p)},
                }
                out.append(deep_merge(study.base, over))
    return out


# --------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------


def _require(df: pd.DataFrame, cols: list[str]) -> None:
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
    if not s[-1]:
        edge = nan
    elif np.isnan(last_unstable):
        edge = float(p[0])
    else:
        edge = float(p[p > last_unstable].min())
    monotone = 1.0 if (np.isnan(last_unstable) or not (s & (p < last_unstable)).any()) else 0.0
    return dict(fastest_stable=fastest, edge=edge, last_unstable=last_unstable,
                min_period=float(p[0]), max_period=float(p[-1]), monotone=monotone)


def _at_period(sub: pd.DataFrame, period: float) -> pd.DataFrame:
    return sub[np.isclose(sub["setpoint.period"].astype(float), period, atol=1e-6)]


def _lsed_at(sub: pd.DataFrame, period: float) -> float:
    """Normalized LSED of the stable run at ``period`` (NaN if absent, unstable or not finite)."""
    rows = _at_period(sub, period)
    rows = rows[rows["status"] == "stable"]
    vals = pd.to_numeric(rows["lsed_normalized"], errors="coerce").dropna()
    return float(vals.iloc[0]) if len(vals) else float("nan")


def _extra_group_cols(df: pd.DataFrame) -> list[str]:
    """Other dotted (swept) columns that vary; the summary keeps their values apart."""
    base = {"controller.kind", "setpoint.n", "setpoint.d", "setpoint.period"}
    return [c for c in df.columns if "." in c and c not in base and df[c].nunique(dropna=False) > 1]


def summarize(df: pd.DataFrame, *, ref_period: float = REFERENCE_PERIOD,
              labels: dict[tuple[int, int], str] | None = None) -> pd.DataFrame:
    """Per curve (n, d) and controller: stability edges, LSED at ``ref_period`` and LSED ratios.

    Columns: ``curve``, ``n``, ``d``, ``controller``, (any other varying swept column),
    ``runs``, ``stable``, ``unstable``, ``fastest_stable_period``, ``stable_edge`` (stable for
    every T_r >= this), ``last_unstable_period``, ``monotone_stability``, ``lsed_at_<ref>s``,
    ``ratio_to_feedforward_<ref>s`` and ``ratio_to_sliding_mode_<ref>s`` (this controller's LSED
    over the other's at ``ref_period``, both stable; so integral/feedforward, sliding_mode/
    feedforward and integral/sliding_mode are all in the table).
    """
    _require(df, ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period", "status",
                  "lsed_normalized"])
    tag = f"{ref_period:g}s"
    lsed_col = f"lsed_at_{tag}"
    extra = _extra_group_cols(df)
    keys = ["setpoint.n", "setpoint.d", *extra, "controller.kind"]
    rows = []
    if len(df) == 0:
        return pd.DataFrame(columns=["curve", "n", "d", *extra, "controller", "runs", "stable",
                                     "unstable", "fastest_stable_period", "stable_edge",
                                     "last_unstable_period", "monotone_stability", lsed_col,
                                     f"ratio_to_feedforward_{tag}", f"ratio_to_sliding_mode_{tag}"])
    for key, sub in df.groupby(keys, sort=True, dropna=False):
        n, d = int(key[0]), int(key[1])
        kind = key[-1]
        stable = (sub["status"] == "stable").to_numpy()
        e = stability_edges(sub["setpoint.period"], stable)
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
            lsed_col: _lsed_at(sub, ref_period),
        }
        rows.append(row)
    out = pd.DataFrame(rows)
    order = sorted(range(len(out)), key=lambda i: (
        _curve_rank(out.at[i, "n"], out.at[i, "d"]),
        tuple(str(out.at[i, c]) for c in extra), _kind_rank(out.at[i, "controller"])))
    out = out.iloc[order].reset_index(drop=True)
    grp = ["n", "d", *extra]
    for other in ("feedforward", "sliding_mode"):
        col = f"ratio_to_{other}_{tag}"
        vals = []
        for _, r in out.iterrows():
            mask = (out["controller"] == other)
            for g in grp:
                mask &= out[g] == r[g]
            ref = out.loc[mask, lsed_col]
            if r["controller"] == other or ref.empty or not np.isfinite(ref.iloc[0]) \
                    or not np.isfinite(r[lsed_col]) or ref.iloc[0] <= 0:
                vals.append(float("nan"))
            else:
                vals.append(float(r[lsed_col] / ref.iloc[0]))
        out[col] = vals
    return out


# --------------------------------------------------------------------------------------------
# claims
# --------------------------------------------------------------------------------------------


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (average ranks for ties); NaN with < 3 points or no spread."""
    if len(x) < 3:
        return float("nan")
    rx = pd.Series(x).rank().to_numpy(dtype=float)
    ry = pd.Series(y).rank().to_numpy(dtype=float)
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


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
                      key=lambda nd: _curve_rank(*nd))

    def kinds(self, n: int, d: int) -> list[str]:
        df = self.df
        m = (df["setpoint.n"].astype(int) == n) & (df["setpoint.d"].astype(int) == d)
        present = list(dict.fromkeys(df.loc[m, "controller.kind"]))
        return sorted(present, key=_kind_rank)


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


def evaluate_claims(df: pd.DataFrame, *, tol: float = EDGE_TOLERANCE,
                    include_missing: bool = True) -> list[dict]:
    """Check the thesis's Chapter 4 statements against a runs table.

    Returns a list of dicts with keys ``claim``, ``thesis`` (what the thesis says), ``ours``
    (what our runs show, with numbers) and ``verdict`` (``agree``, ``disagree``, ``partly``, or
    ``n/a`` when the runs cannot decide it). Claims about a curve that is not in ``df`` are
    reported as ``n/a`` unless ``include_missing`` is false, in which case they are omitted.
    """
    _require(df, ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period", "status",
                  "lsed_normalized"])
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


def write_study_outputs(study: Study, df: pd.DataFrame, out_dir: str | Path) -> Path:
    """Write figures, ``summary.csv``, ``claims.csv`` and ``report.md``; return the report path.

    Thin wrapper around :func:`ballplate_cli.study.report.write_study_outputs`.
    """
    from ballplate_cli.study.report import write_study_outputs as _write

    return _write(study, df, out_dir)
