"""Study outputs: LSED figures, setpoint panels, ``summary.csv``, ``claims.csv``, ``report.md``.

:func:`write_study_outputs` is the one entry point (also re-exported by
:mod:`ballplate_cli.study`). It writes into ``out_dir``:

* ``lsed_<slug>.png`` -- one Figure 4.1-style LSED study per curve;
* ``setpoint_<slug>.png`` -- the rose-curve panel (Figs A.3a, A.4a) for curves that ask for it;
* ``summary.csv`` -- :func:`ballplate_cli.study.summary.summarize`;
* ``claims.csv`` -- :func:`ballplate_cli.study.claims.evaluate_claims` (when the study's ``claims`` is on);
* ``report.md`` -- title, the configuration used (defaults stated explicitly), the claims table,
  the summary table, the figures (relative links) and the list of unstable runs.

Every file is written atomically (temporary file, then :func:`os.replace`).
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ballplate_cli.analysis import figures as F
from ballplate_cli.atomic import atomic_write_text
from ballplate_cli.control import registry
from ballplate_cli.model.state import STATE_NAMES
from ballplate_cli.study.claims import evaluate_claims
from ballplate_cli.study.curves import curve_name
from ballplate_cli.study.expansion import swept_fields
from ballplate_cli.study.spec import Study
from ballplate_cli.study.summary import REFERENCE_PERIOD, summarize
from ballplate_cli.sweep_engine.dotted import deep_merge, get_dotted

__all__ = ["write_study_outputs", "config_facts", "markdown_table"]


def _atomic_write(path: Path, text: str) -> None:
    atomic_write_text(path, text)


def _atomic_csv(path: Path, df: pd.DataFrame) -> None:
    _atomic_write(path, df.to_csv(index=False))


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "–"
        if f != 0 and (abs(f) < 1e-3 or abs(f) >= 1e4):
            return f"{f:.3e}"
        return f"{f:.4g}"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    return str(v).replace("|", "\\|").replace("\n", " ")


def markdown_table(df: pd.DataFrame, columns: list[str] | None = None,
                   headers: list[str] | None = None) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (NaN shown as an en dash)."""
    cols = columns or list(df.columns)
    heads = headers or cols
    lines = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(_cell(row[c]) for c in cols) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# configuration facts
# --------------------------------------------------------------------------------------------


def _get(d: Any, dotted: str) -> Any:
    return get_dotted(d, dotted, None)


def _resolve(base: dict, kind: str) -> dict | None:
    """The simulator's fully resolved config for ``base`` with controller ``kind`` (or None)."""
    try:
        from ballplate_cli.config import config_from_dict

        cfg = deep_merge(base, {"controller": {"kind": kind}})
        return config_from_dict(cfg, source="<study base>").resolved()
    except Exception:  # config module missing or base invalid: fall back to the raw base
        return None


def _gains_text(kinds: list[str]) -> str:
    """Where each controller's default gains come from: the thesis's, or the controller's own."""
    thesis_kinds = registry.thesis_kinds()
    parts = []
    thesis = [k for k in kinds if k in thesis_kinds]
    if thesis:
        parts.append(", ".join(thesis) + ": thesis gains (LQR with Q (3.14), R (3.15); "
                     "sliding mode Table 3.2)")
    for k in kinds:
        if k not in thesis_kinds:
            entry = registry.find(k)
            summary = entry.summary if entry is not None else ""
            parts.append(f"{k}: its own design, not from the thesis"
                         + (f" ({summary})" if summary else ""))
    return "; ".join(parts)


def config_facts(study: Study, df: pd.DataFrame | None = None) -> list[tuple[str, str, str]]:
    """(setting, value, source) rows describing the configuration used by a study.

    Values come from the study's ``base`` when set there ("study file"), from the swept columns
    of ``df`` when present ("runs.csv"), otherwise from the simulator's defaults ("default").
    """
    base = study.base or {}
    kinds = list(study.controllers)
    resolved = {k: _resolve(base, k) for k in kinds}
    any_res = next((r for r in resolved.values() if r is not None), None)

    def value(dotted: str, fallback: str) -> tuple[str, str]:
        v = _get(base, dotted)
        if v is not None:
            return _cell(v), "study file"
        if df is not None and dotted in df.columns and df[dotted].notna().any():
            vals = sorted({_cell(x) for x in df[dotted].dropna()})
            return ", ".join(vals), "runs.csv"
        if any_res is not None:
            rv = _get(any_res, dotted)
            if rv is not None:
                return _cell(rv), "default"
        return fallback, "default"

    rows: list[tuple[str, str, str]] = []
    rows.append(("controllers", ", ".join(f"{k} ({F.controller_label(k)})" for k in kinds),
                 "study file"))
    p = study.periods
    if len(p) > 2:
        steps = np.diff(p)
        if np.allclose(steps, steps[0]):
            ptxt = f"{p[0]:g} to {p[-1]:g} s in steps of {steps[0]:g} s ({len(p)} periods)"
        else:
            ptxt = ", ".join(f"{x:g}" for x in p) + " s"
    else:
        ptxt = ", ".join(f"{x:g}" for x in p) + " s"
    rows.append(("periods T_r", ptxt, "study file"))
    rows.append(("curves", "; ".join(f"{c.label} (n={c.n}, d={c.d})" for c in study.curves),
                 "study file"))
    rows.append(("rose radius r [m]", *value("setpoint.r", "0.15")))
    rows.append(("plant model", *value("plant.model", "coupled")))
    rows.append(("u-joint axle order", *value("plant.axle_order", "beta_outer")))
    sm, sm_src = value("controller.smoothing", "componentwise")
    sm_text = {"componentwise": "componentwise (every setpoint component eased from its initial "
                                "value, ERRATA clarification)",
               "consistent": "consistent (dynamically consistent smoothing)",
               "none": "none (no smoothing)"}.get(sm, sm)
    rows.append(("setpoint smoothing (3.3)", sm_text, sm_src))
    # tau per controller
    tau_base = _get(base, "controller.tau")
    if tau_base is not None:
        rows.append(("smoothing time constant tau [s]", _cell(tau_base), "study file"))
    else:
        parts = []
        for k in kinds:
            r = resolved.get(k)
            t = _get(r, "controller.tau") if r else None
            parts.append(f"{k} {_cell(t) if t is not None else 'per-kind default'}")
        own = [k for k in kinds if k not in registry.thesis_kinds()]
        rows.append(("smoothing time constant tau [s]", ", ".join(parts) + (
            " (per-kind default; the thesis's for its controllers)" if own
            else " (per-kind thesis default)"), "default"))
    gains = _get(base, "controller.gains")
    rows.append(("controller gains",
                 "overridden in study file: " + _cell(gains) if gains else _gains_text(kinds),
                 "study file" if gains else "default"))
    for k in kinds:  # the rows each controller's entry asks for, when it is in the study
        entry = registry.find(k)
        for setting, dotted, default in (entry.report_settings if entry is not None else ()):
            rows.append((setting, *value(dotted, default)))
    rows.append(("integrator", *value("integrator.method", "dopri5")))
    method = _get(base, "integrator.method") or (_get(any_res, "integrator.method") if any_res else None)
    if method == "dopri5":
        rt, src = value("integrator.rtol", "1.000e-05")
        at, _ = value("integrator.atol", "1.000e-08")
        rows.append(("integrator tolerances rtol / atol", f"{rt} / {at}", src))
        rows.append(("integrator largest step [s]", *value("integrator.max_step", "0.05")))
    else:
        rows.append(("integrator step dt [s]", *value("integrator.dt", "0.002")))
    x0 = _get(base, "initial_state")
    x0_src = "study file" if x0 is not None else "default"
    if x0 is None and any_res is not None:
        x0 = _get(any_res, "initial_state")
    rows.append(("initial state", _state_text(x0), x0_src))
    rows.append(("simulated periods / discarded", _duration_text(base, any_res), "default"
                 if _get(base, "metrics.discard_periods") is None else "study file"))
    rows.append(("LSED sample rate [Hz]", *value("metrics.sample_rate", "30")))
    rows.append(("LSED reference", *value("metrics.reference", "desired")))
    rows.append(("torque limit [N m]", *value("plant.params.torque_max", "1.33")))
    return rows


def _state_text(x0: Any) -> str:
    if x0 is None:
        return "ball at rest at x0 = y0 = 0.075 m, plate level"
    if isinstance(x0, dict):
        return ", ".join(f"{k} = {_cell(v)}" for k, v in x0.items()) + " (others default)"
    if isinstance(x0, (list, tuple)) and len(x0) == 8:
        nz = [f"{n} = {_cell(float(v))}" for n, v in zip(STATE_NAMES, x0) if float(v) != 0.0]
        return (", ".join(nz) if nz else "all zero") + "; all other states 0 (at rest)"
    return _cell(x0)


def _duration_text(base: dict, res: dict | None) -> str:
    dur = _get(base, "duration")
    disc = _get(base, "metrics.discard_periods")
    if disc is None and res is not None:
        disc = _get(res, "metrics.discard_periods")
    disc_txt = f"first {disc if disc is not None else 2} periods discarded"
    if dur is not None:
        return f"duration {dur} s, {disc_txt}"
    return f"4 periods of T_r simulated, {disc_txt}"


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------


def _curve_runs(df: pd.DataFrame, n: int, d: int) -> pd.DataFrame:
    if not len(df):
        return df
    return df[(df["setpoint.n"].astype(int) == n) & (df["setpoint.d"].astype(int) == d)]


_VERDICT_MARK = {"agree": "agree", "disagree": "**disagree**", "partly": "partly", "n/a": "n/a"}


def write_study_outputs(study: Study, df: pd.DataFrame, out_dir: str | os.PathLike,
                        measured: dict[str, dict] | None = None) -> Path:
    """Write a study's figures, tables and ``report.md`` into ``out_dir``; return the report path.

    ``measured`` (``run_id -> {column: value}``) are the per-run measures the claims need and
    ``df`` lacks (:func:`ballplate_cli.study.measures.claim_measures`); ``None``: measured here,
    in this process, from the runs' configs in ``out_dir/configs.jsonl``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df = df.copy()
    labels = {(c.n, c.d): c.label for c in study.curves}

    # figures
    fig_lines: list[str] = []
    grid_lines: list[str] = []
    if study.grid:  # a figure and a table per grid setting instead of the per-curve LSED figure
        from ballplate_cli.study.grid_report import grid_outputs

        fig_lines, grid_lines = grid_outputs(study, df, out, labels)
    figures = []  # (make, path): drawn together below, two at a time where the machine can
    for c in ([] if study.grid else study.curves):
        sub = _curve_runs(df, c.n, c.d)
        name = f"lsed_{c.slug}.png"
        figures.append((functools.partial(F.lsed_study_figure, sub,
                                          f"{c.label} rose curve, n = {c.n}, d = {c.d}",
                                          figure_label=c.figure), out / name))
        caption = f"{c.figure + ': ' if c.figure else ''}LSED study, {c.label} (n = {c.n}, d = {c.d})"
        if c.setpoint_panel:
            r = study.r if study.r is not None else 0.15
            pname = f"setpoint_{c.slug}.png"
            figures.append((functools.partial(F.setpoint_curve_figure, c.n, c.d, float(r)),
                            out / pname))
            fig_lines.append(f"#### {caption}\n")
            fig_lines.append(f"(a) Setpoint curve\n\n![Setpoint curve, {c.label}]({pname})\n")
            fig_lines.append(f"(b) LSED results\n\n![{caption}]({name})\n")
        else:
            fig_lines.append(f"#### {caption}\n")
            fig_lines.append(f"![{caption}]({name})\n")
        if sub.empty:
            fig_lines.append("_No runs for this curve._\n")
    # drawn while the tables and report.md are written (the HTML report embeds the PNGs)
    with F.drawing_figures(figures):
        # tables
        summary = summarize(df, labels=labels, axes=swept_fields(study))
        _atomic_csv(out / "summary.csv", summary)
        # the thesis's claims are about its own controllers; later ones get their own targets below
        thesis_df = df[df["controller.kind"].isin(registry.thesis_kinds())]
        claims = []
        if study.claims and len(thesis_df):
            if measured is None:
                from ballplate_cli.study.measures import claim_measures
                from ballplate_cli.sweep_engine.folder import read_configs

                measured = claim_measures(thesis_df, read_configs(out))
            claims = evaluate_claims(thesis_df, include_missing=False, measured=measured)
        from ballplate_cli.study import frontier

        if len(df) and frontier.KIND in study.controllers:  # the frontier study's own targets
            claims = claims + frontier.frontier_claims(df)
        claims_df = pd.DataFrame(claims, columns=["claim", "thesis", "ours", "verdict"])
        if study.claims:
            _atomic_csv(out / "claims.csv", claims_df)

        # report
        L: list[str] = [f"# {study.title}", ""]
        src = f"`{study.path}`" if study.path else f"`{study.name}`"
        n_runs = len(df)
        n_stable = int((df["status"] == "stable").sum()) if n_runs else 0
        L += [f"Study {src}: {len(study.curves)} curve(s) x {len(study.controllers)} controller(s) x "
              f"{len(study.periods)} period(s)"
              + "".join(f" x {len(v)} {k}" for k, v in study.grid.items())
              + f"; {n_runs} runs, {n_stable} stable, "
              f"{n_runs - n_stable} not stable.", ""]
        if study.description:
            L += [study.description.strip(), ""]
        L += ["## Configuration", "",
              "| setting | value | source |", "|---|---|---|"]
        for k, v, s in config_facts(study, df):
            L.append(f"| {_cell(k)} | {_cell(v)} | {s} |")
        L += ["",
              "Normalized LSED (2.4) in metres: the mean Euclidean distance between the ball and the "
              "desired (un-smoothed) rose curve, sampled at 30 Hz over the steady-state window. "
              "\"Stable\" is the simulator's run status; any other status (diverged, off_plate, "
              "solver_failed) counts as unstable.", ""]

        L += ["## Thesis claims (Chapter 4) against our runs", ""]
        if not study.claims:
            L += ["_Claim checking is switched off for this study (`claims: false`)._", ""]
        elif not claims:
            L += ["_None of the Chapter 4 claims concern the curves of this study._", ""]
        else:
            counts = claims_df["verdict"].value_counts()
            L += ["Verdicts: " + ", ".join(f"{counts.get(v, 0)} {v}" for v in
                                           ("agree", "partly", "disagree", "n/a")) +
                  ". Edge claims (\"about T_r = ...\") use a tolerance of +-0.5 s on the period "
                  "grid; claims about curves not in this study are omitted.", ""]
            L += ["| claim | thesis | ours | verdict |", "|---|---|---|---|"]
            for c in claims:
                L.append(f"| {_cell(c['claim'])} | {_cell(c['thesis'])} | {_cell(c['ours'])} | "
                         f"{_VERDICT_MARK.get(c['verdict'], c['verdict'])} |")
            L.append("")

        L += grid_lines
        L += ["## Summary", ""]
        tag = f"{REFERENCE_PERIOD:g}s"
        cols = ["curve", "n", "d", "controller", "runs", "stable", "unstable",
                "fastest_stable_period", "stable_edge", "last_unstable_period", f"lsed_at_{tag}",
                f"ratio_to_feedforward_{tag}", f"ratio_to_sliding_mode_{tag}"]
        heads = ["curve", "n", "d", "controller", "runs", "stable", "unstable",
                 "fastest stable T_r [s]", "stable for all T_r >= [s]", "last unstable T_r [s]",
                 f"LSED at {REFERENCE_PERIOD:g} s [m]", f"ratio to feedforward at {REFERENCE_PERIOD:g} s",
                 f"ratio to sliding_mode at {REFERENCE_PERIOD:g} s"]
        extra = list(summary.attrs.get("axes", []))
        if len(summary):
            cols = cols[:4] + extra + cols[4:]
            heads = heads[:4] + extra + heads[4:]
            L += [markdown_table(summary, cols, heads), ""]
            L += ["Ratios are this controller's normalized LSED divided by the other's at "
                  f"T_r = {REFERENCE_PERIOD:g} s (both stable); \"–\" where not available. "
                  "Full table: [summary.csv](summary.csv)" +
                  (", claims: [claims.csv](claims.csv)." if study.claims else "."), ""]
        else:
            L += ["_No runs._", ""]

        L += ["## Figures", ""] + fig_lines

        L += ["## Unstable runs", ""]
        bad = df[df["status"] != "stable"] if n_runs else df
        if not len(bad):
            L += ["None: every run is stable.", ""]
        else:
            bad = bad.copy()
            bad["curve"] = [labels.get((int(a), int(b)), curve_name(int(a), int(b)))
                            for a, b in zip(bad["setpoint.n"], bad["setpoint.d"])]
            bad = bad.sort_values(["setpoint.n", "setpoint.d", "controller.kind", "setpoint.period"])
            cols = [c for c in ["run_id", "curve", "controller.kind", "setpoint.period", "status",
                                "failure_time"] if c in bad.columns]
            heads = [{"controller.kind": "controller", "setpoint.period": "T_r [s]",
                      "failure_time": "failure time [s]"}.get(c, c) for c in cols]
            L += [f"{len(bad)} run(s) not stable:", "", markdown_table(bad, cols, heads), ""]

        report = out / "report.md"
        _atomic_write(report, "\n".join(L).rstrip() + "\n")
        from ballplate_cli.study.report_html import prepare_report_html

        # the same content, browsable (sortable tables, hover figures): prepared while the
        # figures are drawn, written once they are (it embeds them)
        finish_html = prepare_report_html(study, df, out)
    finish_html()
    return report
