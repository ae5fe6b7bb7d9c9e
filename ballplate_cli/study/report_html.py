"""``report.html``: the study report to browse, self-contained (no network, no external files needed).

:func:`write_report_html` turns the study's ``report.md`` (written by
:func:`ballplate_cli.study.report.write_study_outputs`, same arguments) into one HTML page with

* the same content, rendered by ``markdown-it-py``; every figure embedded as a base64 PNG;
* every table sortable (click a header; numbers sort as numbers, "–" last), by a small inline
  script;
* one interactive LSED figure per curve as inline SVG: hover a point for its run id, controller,
  period, status and value (SVG ``<title>``); a selector switches between the distance measures
  present in ``runs.csv`` (``lsed_normalized``, ``dtw_normalized``, ``frechet``, ``max_error``);
* an "All runs" table and a "Files" list, with links to each run's files where they exist
  (``<out>/runs/<run_id>/`` or ``<out>/<run_id>/``) and to the study's CSV/JSONL files;
* an in-page self-check (``<pre id="selfcheck" data-status="pass|fail">``) that counts the figures
  and tables against what the page declares and checks that sorting a numeric column orders it;
  the browser test reads it.
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.colors import to_hex

from ballplate_cli.atomic import atomic_write_text

__all__ = ["write_report_html", "prepare_report_html", "lsed_svg", "run_links", "DISTANCE_MEASURES"]

#: runs.csv columns offered in the interactive figures (distances in metres, log scale).
DISTANCE_MEASURES = ("lsed_normalized", "dtw_normalized", "frechet", "max_error")
_RUN_FILE_DIRS = ("runs/{}", "{}")


def run_links(out_dir: Path, run_id: str) -> str | None:
    """Relative link to a run's own files inside the study folder, if any exist."""
    for pattern in _RUN_FILE_DIRS:
        p = out_dir / pattern.format(run_id)
        if p.is_dir() and any(p.iterdir()):
            return pattern.format(run_id) + "/"
    return None


def _color(kind: str, i: int) -> str:
    from ballplate_cli.analysis.figures.style import _style

    return to_hex(_style(kind, i)["color"])


def _fmt(v) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def lsed_svg(runs: pd.DataFrame, measure: str = "lsed_normalized", title: str = "",
             out_dir: Path | None = None, width: int = 720, height: int = 400) -> str:
    """An inline SVG of ``measure`` (log scale) against T_r per controller, one hoverable point
    per run (stable: filled marker on the controller's line; not stable: red cross, at its value
    when finite, else in a band along the top)."""
    from ballplate_cli.analysis.figures.study import _ordered_kinds
    from ballplate_cli.analysis.figures.style import controller_label

    ml, mr, mt, mb = 70, 170, 30, 45
    pw, ph = width - ml - mr, height - mt - mb
    per = pd.to_numeric(runs.get("setpoint.period"), errors="coerce").to_numpy(float) \
        if len(runs) else np.zeros(0)
    val = pd.to_numeric(runs.get(measure), errors="coerce").to_numpy(float) \
        if (len(runs) and measure in runs) else np.full(len(runs), np.nan)
    ok = np.isfinite(val) & (val > 0)
    lo, hi = (np.log10(val[ok].min()) - 0.2, np.log10(val[ok].max()) + 0.6) if ok.any() else (-6, 0)
    p_lo, p_hi = (per.min(), per.max()) if per.size else (0.0, 1.0)
    span = max(p_hi - p_lo, 1.0)
    p_lo, p_hi = p_lo - 0.03 * span, p_hi + 0.03 * span

    def X(p):
        return ml + (p - p_lo) / (p_hi - p_lo) * pw

    def Y(v):
        return mt + (hi - math.log10(v)) / (hi - lo) * ph

    e = html.escape
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="lsed" viewBox="0 0 {width} {height}" '
             f'width="{width}" height="{height}" data-measure="{e(measure)}" role="img">',
             f'<title>{e(title)} ({e(measure)})</title>',
             f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="#fff" stroke="#888"/>']
    for dec in range(math.floor(lo), math.ceil(hi) + 1):
        if lo <= dec <= hi:
            y = Y(10.0**dec)
            parts.append(f'<line x1="{ml}" x2="{ml + pw}" y1="{y:.1f}" y2="{y:.1f}" stroke="#ddd"/>'
                         f'<text x="{ml - 6}" y="{y + 4:.1f}" text-anchor="end" class="tick">'
                         f'1e{dec}</text>')
    from matplotlib.ticker import MaxNLocator

    for p in MaxNLocator(8).tick_values(p_lo, p_hi):
        if p_lo <= p <= p_hi:
            x = X(p)
            parts.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{mt}" y2="{mt + ph}" stroke="#eee"/>'
                         f'<text x="{x:.1f}" y="{mt + ph + 16}" text-anchor="middle" class="tick">'
                         f'{p:g}</text>')
    parts.append(f'<text x="{ml + pw / 2}" y="{height - 8}" text-anchor="middle">T_r [s]</text>'
                 f'<text x="16" y="{mt + ph / 2}" transform="rotate(-90 16 {mt + ph / 2})" '
                 f'text-anchor="middle">{e(measure)} [m]</text>')
    kinds = _ordered_kinds(runs["controller.kind"]) if len(runs) else []
    for i, kind in enumerate(kinds):
        sub = runs[runs["controller.kind"] == kind].sort_values("setpoint.period")
        col = _color(kind, i)
        sp = pd.to_numeric(sub["setpoint.period"], errors="coerce").to_numpy(float)
        sv = pd.to_numeric(sub[measure], errors="coerce").to_numpy(float) if measure in sub \
            else np.full(len(sub), np.nan)
        stable = (sub["status"] == "stable").to_numpy()
        seg: list[str] = []
        for p, v, s in list(zip(sp, sv, stable)) + [(None, None, False)]:
            if s and np.isfinite(v) and v > 0:
                seg.append(f"{X(p):.1f},{Y(v):.1f}")
            elif seg:
                parts.append(f'<polyline fill="none" stroke="{col}" stroke-width="1.5" '
                             f'points="{" ".join(seg)}"/>')
                seg = []
        for (_, row), p, v, s in zip(sub.iterrows(), sp, sv, stable):
            rid = str(row.get("run_id", ""))
            tip = (f"{rid} | {kind} | T_r = {p:g} s | {row['status']} | {measure} = {_fmt(v)}"
                   + (f" | failure at {_fmt(row.get('failure_time'))} s" if not s else ""))
            fin = np.isfinite(v) and v > 0
            x, y = X(p), (Y(v) if fin else mt + 10 + 12 * i)
            if s and fin:
                mark = f'<circle cx="{x:.1f}" cy="{y:.1f}" r="4" fill="{col}"/>'
            else:
                mark = (f'<path d="M{x - 4:.1f},{y - 4:.1f}L{x + 4:.1f},{y + 4:.1f}M{x - 4:.1f},'
                        f'{y + 4:.1f}L{x + 4:.1f},{y - 4:.1f}" stroke="#d62728" stroke-width="2"/>')
            link = run_links(out_dir, rid) if (out_dir is not None and rid) else None
            g = (f'<g class="pt" data-run="{e(rid)}" data-status="{e(str(row["status"]))}">'
                 f'<title>{e(tip)}</title>{mark}</g>')
            parts.append(f'<a href="{e(link)}">{g}</a>' if link else g)
        ly = mt + 14 + 18 * i
        parts.append(f'<circle cx="{ml + pw + 14}" cy="{ly}" r="4" fill="{col}"/>'
                     f'<text x="{ml + pw + 24}" y="{ly + 4}" class="legend">'
                     f'{e(controller_label(kind))}</text>')
    if kinds:
        ly = mt + 14 + 18 * len(kinds)
        parts.append(f'<path d="M{ml + pw + 10},{ly - 4}l8,8m-8,0l8,-8" stroke="#d62728" '
                     f'stroke-width="2"/><text x="{ml + pw + 24}" y="{ly + 4}" class="legend">'
                     f'not stable</text>')
    parts.append("</svg>")
    return "".join(parts)


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _curve_figures(study, df: pd.DataFrame, out: Path) -> dict[str, str]:
    """lsed_<slug>.png -> the interactive figure block that goes before it."""
    measures = [m for m in DISTANCE_MEASURES if m in df.columns
                and pd.to_numeric(df[m], errors="coerce").notna().any()] or ["lsed_normalized"]
    blocks = {}
    for c in study.curves:
        sub = df[(df["setpoint.n"].astype(int) == c.n) & (df["setpoint.d"].astype(int) == c.d)] \
            if len(df) else df
        svgs = []
        for j, m in enumerate(measures):
            svg = lsed_svg(sub, m, f"{c.label} (n = {c.n}, d = {c.d})", out)
            svgs.append(svg if j == 0 else svg.replace('class="lsed"', 'class="lsed" hidden', 1))
        select = ""
        if len(measures) > 1:
            opts = "".join(f'<option value="{m}">{m}</option>' for m in measures)
            select = f'<label>measure <select class="measure">{opts}</select></label>'
        blocks[f"lsed_{c.slug}.png"] = (
            f'<figure class="interactive" data-curve="{html.escape(c.slug)}">{select}'
            + "".join(svgs) + "<figcaption>Interactive: hover a point for its run; "
            "the PNG below is the static figure.</figcaption></figure>")
    return blocks


def _runs_table(df: pd.DataFrame, out: Path) -> str:
    cols = [c for c in ("run_id", "setpoint.n", "setpoint.d", "controller.kind", "setpoint.period",
                        "status", "failure_time", *DISTANCE_MEASURES, "lcss", "edr",
                        "offband_energy", "peak_torque", "saturated_fraction") if c in df.columns]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    rows = []
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            text = _fmt(float(v)) if isinstance(v, (float, np.floating)) else html.escape(str(v))
            if c == "run_id" and (link := run_links(out, str(v))):
                text = f'<a href="{html.escape(link)}">{text}</a>'
            cells.append(f"<td>{text}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


_FILES = ("report.md", "runs.csv", "summary.csv", "claims.csv", "records.jsonl")

_CSS = """body{font:14px/1.45 system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:12px;display:block;overflow-x:auto}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:left}th{background:#f2f2f2;cursor:pointer;
user-select:none;white-space:nowrap}th.asc:after{content:" \\25B2"}th.desc:after{content:" \\25BC"}
img{max-width:100%}svg.lsed{display:block;max-width:100%;height:auto;font-size:11px}figure.interactive label{display:block;margin:.3em 0}svg .pt:hover circle{r:7}
svg .tick{fill:#555}figure{margin:1em 0}figcaption{font-size:12px;color:#666}
pre#selfcheck{font-size:11px;color:#666}svg[hidden]{display:none}details{margin:.5em 0}"""

_JS = r"""(function(){
var errors=[];window.addEventListener('error',function(e){errors.push(String(e.message));});
var NUM=/^[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$/i;
function key(td){var s=(td?td.textContent:'').trim();if(NUM.test(s))return [0,parseFloat(s)];
 if(s===''||s==='\u2013')return [2,0];return [1,s];}
function cmp(a,b){if(a[0]!==b[0])return a[0]-b[0];if(a[0]===1)return a[1].localeCompare(b[1]);
 return a[1]-b[1];}
function sortBy(table,col,asc){var body=table.tBodies[0];var rows=Array.prototype.slice.call(body.rows);
 rows.sort(function(r1,r2){var k1=key(r1.cells[col]),k2=key(r2.cells[col]);
  if(k1[0]===2||k2[0]===2)return cmp(k1,k2);return asc?cmp(k1,k2):cmp(k2,k1);});
 rows.forEach(function(r){body.appendChild(r);});
 Array.prototype.forEach.call(table.tHead.rows[0].cells,function(th,i){
  th.classList.remove('asc','desc');if(i===col)th.classList.add(asc?'asc':'desc');});}
document.querySelectorAll('table').forEach(function(t){if(!t.tHead||!t.tBodies.length)return;
 t.classList.add('sortable');Array.prototype.forEach.call(t.tHead.rows[0].cells,function(th,i){
 th.title='click to sort';th.addEventListener('click',function(){
  sortBy(t,i,!th.classList.contains('asc'));});});});
document.querySelectorAll('figure.interactive select.measure').forEach(function(sel){
 sel.addEventListener('change',function(){sel.closest('figure').querySelectorAll('svg.lsed')
  .forEach(function(s){s.toggleAttribute('hidden',s.getAttribute('data-measure')!==sel.value);});});});
function check(){var b=document.body.dataset,out=[],ok=true;
 function want(name,got,exp){var pass=got===exp;ok=ok&&pass;out.push(name+': '+got+' of '+exp+(pass?' ok':' MISSING'));}
 var imgs=document.querySelectorAll('img[src^="data:image/png;base64,"]');
 want('png figures',imgs.length,+b.figures);
 want('png figures decoded',Array.prototype.filter.call(imgs,function(i){return i.naturalWidth>0;}).length,+b.figures);
 want('hoverable points',document.querySelectorAll('figure.interactive svg.lsed:not([hidden]) g.pt').length,+b.points);
 want('interactive figures',document.querySelectorAll('figure.interactive').length,+b.interactive);
 want('tables',document.querySelectorAll('table.sortable').length,+b.tables);
 var sorted='no numeric column';document.querySelectorAll('table.sortable').forEach(function(t){
  if(sorted!=='no numeric column')return;var n=t.tHead.rows[0].cells.length;
  for(var c=0;c<n;c++){var ks=Array.prototype.map.call(t.tBodies[0].rows,function(r){return key(r.cells[c]);})
   .filter(function(k){return k[0]===0;});var distinct={};ks.forEach(function(k){distinct[k[1]]=1;});
   if(Object.keys(distinct).length<2)continue;var th=t.tHead.rows[0].cells[c];
   var orig=Array.prototype.slice.call(t.tBodies[0].rows);th.click();var a=vals(t,c);th.click();var d=vals(t,c);
   orig.forEach(function(r){t.tBodies[0].appendChild(r);});th.classList.remove('asc','desc');
   var up=a.every(function(v,i){return i===0||a[i-1]<=v;}),dn=d.every(function(v,i){return i===0||d[i-1]>=v;});
   sorted=(up&&dn)?'ok ('+th.textContent.replace(/[\u25B2\u25BC]/g,'').trim()+')':'WRONG ORDER';ok=ok&&up&&dn;return;}});
 document.querySelectorAll('figure.interactive select.measure').forEach(function(sel){
  var f=sel.closest('figure'),last=sel.options[sel.options.length-1].value;sel.value=last;
  sel.dispatchEvent(new Event('change'));var vis=f.querySelectorAll('svg.lsed:not([hidden])');
  var good=vis.length===1&&vis[0].getAttribute('data-measure')===last&&vis[0].getBoundingClientRect().height>0;
  sel.value=sel.options[0].value;sel.dispatchEvent(new Event('change'));
  good=good&&f.querySelectorAll('svg.lsed:not([hidden])').length===1;
  if(!good){ok=false;out.push('measure selector: WRONG');}});
 var shown=Array.prototype.filter.call(document.querySelectorAll('svg.lsed'),function(s){return s.getBoundingClientRect().height>0;}).length;
 want('visible interactive figures',shown,+b.interactive);
 out.push('sorting: '+sorted);out.push('errors: '+(errors.length?errors.join('; '):'none'));
 ok=ok&&!errors.length;var pre=document.getElementById('selfcheck');
 pre.textContent='self-check '+(ok?'pass':'FAIL')+'\n'+out.join('\n');pre.dataset.status=ok?'pass':'fail';}
function vals(t,c){return Array.prototype.map.call(t.tBodies[0].rows,function(r){return key(r.cells[c]);})
 .filter(function(k){return k[0]===0;}).map(function(k){return k[1];});}
if(document.readyState==='complete')check();else window.addEventListener('load',check);})();"""


def write_report_html(study, df: pd.DataFrame, out_dir: str | os.PathLike) -> Path:
    """Write ``report.html`` next to the study's ``report.md``; return its path.

    Takes the arguments of :func:`ballplate_cli.study.report.write_study_outputs`, which must have
    written ``report.md`` and the figures into ``out_dir`` first.

    Raises
    ------
    FileNotFoundError
        If ``out_dir/report.md`` does not exist.
    """
    return prepare_report_html(study, df, out_dir)()


def prepare_report_html(study, df: pd.DataFrame, out_dir: str | os.PathLike) -> Callable[[], Path]:
    """The part of :func:`write_report_html` that does not read the figures (the Markdown
    rendered, the interactive figures, the table of runs), done now; returns the function that
    embeds the figures and writes ``report.html`` (its path), to call once they are written. So
    a report can prepare its page while its figures are still being drawn.

    Raises
    ------
    FileNotFoundError
        If ``out_dir/report.md`` does not exist.
    """
    from markdown_it import MarkdownIt

    out = Path(out_dir)
    md_path = out / "report.md"
    if not md_path.is_file():
        raise FileNotFoundError(f"{md_path}: write the study outputs (report.md) first")
    md = md_path.read_text()
    rendered = MarkdownIt("commonmark", {"html": False}).enable("table").render(md)
    blocks = _curve_figures(study, df, out)
    files = [f for f in _FILES if (out / f).is_file()]
    extra = ["<h2>All runs</h2>", f"<p>{len(df)} runs; click a header to sort.</p>",
             _runs_table(df, out), "<h2>Files</h2><ul>"]
    extra += [f'<li><a href="{f}">{f}</a></li>' for f in files] + ["</ul>"]
    n_figures = len(re.findall(r"!\[[^\]]*\]\([^)]+\)", md))
    n_points = sum(int(((df["setpoint.n"].astype(int) == c.n) & (df["setpoint.d"].astype(int) == c.d))
                       .sum()) for c in study.curves) if len(df) else 0
    title = html.escape(getattr(study, "title", "") or "study report")

    def finish() -> Path:
        def embed(m: re.Match) -> str:
            src, alt = html.unescape(m.group(1)), m.group(2)
            p = out / src
            if not p.is_file():
                return m.group(0)
            img = f'<img src="{_data_uri(p)}" alt="{alt}">'
            if src in blocks:
                return (blocks[src] + f"<details><summary>static figure ({html.escape(src)})</summary>"
                        f"{img}</details>")
            return img

        body = re.sub(r'<img src="([^"]+)" alt="([^"]*)" />', embed, rendered)
        if "run_id" in df.columns:
            for rid in df["run_id"].astype(str):
                link = run_links(out, rid)
                if link:
                    body = body.replace(f"<td>{html.escape(rid)}</td>",
                                        f'<td><a href="{html.escape(link)}">{html.escape(rid)}</a></td>')
        page = "".join([body, *extra])
        n_tables = page.count("<table>")
        n_interactive = sum(1 for v in blocks if v in re.findall(r'static figure \(([^)]+)\)', page))
        doc = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
               f'<meta name="viewport" content="width=device-width, initial-scale=1">'
               f"<style>{_CSS}</style></head><body data-figures=\"{n_figures}\" data-tables=\"{n_tables}\" "
               f'data-points="{n_points}" '
               f'data-interactive="{n_interactive}">{page}'
               f'<pre id="selfcheck" data-status="pending">self-check pending</pre>'
               f"<script>{_JS}</script></body></html>\n")
        path = out / "report.html"
        atomic_write_text(path, doc)
        return path

    return finish
