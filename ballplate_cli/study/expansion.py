"""From a study to its runs: :func:`study_configs` and the edge refinement :func:`refinement_configs`.

Each run's config is the deep merge of the study's ``base`` with
``{name, controller: {kind}, setpoint: {kind: rose, n, d, period}}``; :func:`study_configs`
returns ``(configs, swept_fields)``, the swept fields being :data:`SWEPT_FIELDS` (dotted names,
as they appear as ``runs.csv`` columns) followed by the study's ``grid`` fields. A study with a
``grid`` (:mod:`ballplate_cli.study.spec`) has one run per curve x controller x period x grid
combination (cartesian product, grid fields innermost in the order written); each run sets its
grid values at their dotted paths and its name gets ``-<field>_<value>`` per grid field. Gains
and ``tau`` are not set by the study files
shipped in ``studies/``, so each controller uses its thesis gains and its per-kind default time
constant.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np

from ballplate_cli.study.spec import Study
from ballplate_cli.sweep_engine.dotted import deep_merge, set_dotted

if TYPE_CHECKING:  # a study file is read and expanded without pandas; the runs table needs it
    import pandas as pd

__all__ = ["SWEPT_FIELDS", "grid_combinations", "refinement_configs", "study_configs", "swept_fields"]

#: Dotted names of the fields a study sweeps (the ``runs.csv`` columns that identify a run).
SWEPT_FIELDS = ["controller.kind", "setpoint.n", "setpoint.d", "setpoint.period"]


def swept_fields(study: Study | None = None) -> list[str]:
    """Dotted names of the swept fields: :data:`SWEPT_FIELDS`, then the study's grid fields."""
    grid = getattr(study, "grid", None) or {}
    return list(SWEPT_FIELDS) + list(grid)


def _value_text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def grid_combinations(study: Study) -> list[dict]:
    """The study's grid as a list of ``{field: value}`` (cartesian product; ``[{}]`` if none)."""
    grid = getattr(study, "grid", None) or {}
    fields = list(grid)
    return [dict(zip(fields, combo)) for combo in itertools.product(*(grid[f] for f in fields))]


def _run_config(study: Study, curve, kind: str, p: float, combo: dict) -> dict:
    name = f"{study.name}-{curve.slug}-{kind}-T{_period_text(p)}"
    name += "".join(f"-{f}_{_value_text(v)}" for f, v in combo.items())
    over = {
        "name": name,
        "controller": {"kind": kind},
        "setpoint": {"kind": "rose", "n": curve.n, "d": curve.d, "period": float(p)},
    }
    cfg = deep_merge(study.base, over)
    for f, v in combo.items():
        cfg = set_dotted(cfg, f, v)
    return cfg


def _period_text(p: float) -> str:
    return f"{p:g}"


def study_configs(study: Study) -> tuple[list[dict], list[str]]:
    """Expand a study into run configs; return ``(configs, swept_fields)``.

    ``configs`` has one config dict per curve x controller x period x grid combination (in that
    nesting order): ``base`` deep-merged with ``{name, controller: {kind}, setpoint: {kind:
    rose, n, d, period}}`` and the grid values set. ``swept_fields`` is :data:`SWEPT_FIELDS`
    plus the grid fields, the dotted names under which the sweep records the varied values in
    ``runs.csv``.
    """
    combos = grid_combinations(study)
    out = []
    for curve in study.curves:
        for kind in study.controllers:
            for p in study.periods:
                for combo in combos:
                    out.append(_run_config(study, curve, kind, p, combo))
    return out, swept_fields(study)


def refinement_configs(study: Study, df: pd.DataFrame) -> list[dict]:
    """Extra runs that locate each curve/controller's stability edge more finely.

    For every curve and controller whose coarse grid has a stability edge E (every period >= E
    stable) and a last unstable period U < E, the periods strictly between U and E at the
    ``refine_edges`` step are added (the thesis: "a higher density of periods may be necessary"
    to see non-monotone stability). Returns [] when ``refine_edges`` is unset.
    """
    from ballplate_cli.study.summary import stability_edges

    step = study.refine_edges
    if not step:
        return []
    out = []
    for curve, kind, combo in itertools.product(study.curves, study.controllers,
                                                grid_combinations(study)):
        sub = df[(df["setpoint.n"] == curve.n) & (df["setpoint.d"] == curve.d)
                 & (df["controller.kind"] == kind)]
        for f, v in combo.items():
            if f not in sub.columns:
                sub = sub.iloc[:0]
            else:
                sub = sub[sub[f].isna()] if v is None else sub[sub[f] == v]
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
            out.append(_run_config(study, curve, kind, p, combo))
    return out

