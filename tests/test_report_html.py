"""report.html (study.report_html): self-contained, same content as report.md, and - in a real
headless Chromium - no console errors, every figure and table present, sorting works."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ballplate_cli.study import spec as S
from ballplate_cli.study.report import write_study_outputs
from ballplate_cli.study.report_html import lsed_svg, write_report_html

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                 if shutil.which(n)), None)
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def _df():
    rows = []
    for n, d, kinds in [(2, 1, ("integral", "sliding_mode", "feedforward")), (1, 2, ("feedforward",))]:
        for kind in kinds:
            edge = {"integral": 5.5, "sliding_mode": 5.25, "feedforward": 3.75}[kind]
            for T in np.arange(3.0, 8.01, 0.5):
                ok = T >= edge
                rows.append({"run_id": f"r{n}{d}-{kind}-{T:g}", "controller.kind": kind,
                             "setpoint.n": n, "setpoint.d": d, "setpoint.period": T,
                             "status": "stable" if ok else "diverged",
                             "failure_time": np.nan if ok else 2.0 * T,
                             "lsed_normalized": 1e-3 * (10 / T) ** 2 if ok else np.nan,
                             "dtw_normalized": 5e-4 * (10 / T) ** 2 if ok else np.nan,
                             "max_error": np.nan, "peak_torque": 1.0})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    st = S.load_study(ROOT / "studies" / "chapter4.yaml")
    df = _df()
    (out / "runs").mkdir()
    (out / "runs" / "r21-feedforward-6").mkdir()
    (out / "runs" / "r21-feedforward-6" / "trajectory.npz").write_bytes(b"x")
    df.to_csv(out / "runs.csv", index=False)
    write_study_outputs(st, df, out)
    return write_report_html(st, df, out), out, df


def test_html_is_self_contained_with_the_report_md_content(report):
    path, out, df = report
    text = path.read_text(encoding="utf-8")
    md = (out / "report.md").read_text(encoding="utf-8")
    assert path == out / "report.html"
    # nothing fetched from anywhere: no http(s) URLs in src/href, all PNGs inline
    assert not re.search(r'(src|href)="(https?:)?//', text)
    pngs = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", md)
    assert pngs and all(f'static figure ({p})' in text for p in pngs if p.startswith("lsed_"))
    assert text.count('src="data:image/png;base64,') == len(pngs)
    for heading in re.findall(r"^## (.+)$", md, flags=re.M):
        assert f"<h2>{heading}</h2>" in text, heading
    n_md_tables = len(re.findall(r"^\|(---\|)+$", md, flags=re.M))
    assert n_md_tables >= 3 and text.count("<table>") == n_md_tables + 1  # + the all-runs table
    # hover text, run links and file links
    assert "<title>r21-feedforward-6 | feedforward | T_r = 6 s | stable | lsed_normalized" in text
    assert '<a href="runs/r21-feedforward-6/">r21-feedforward-6</a>' in text
    assert '<a href="runs.csv">runs.csv</a>' in text and '<a href="summary.csv">' in text
    assert '<option value="dtw_normalized">' in text


def test_svg_points_and_unstable_marks():
    df = _df()
    sub = df[(df["setpoint.n"] == 2) & (df["setpoint.d"] == 1)]
    svg = lsed_svg(sub, "lsed_normalized", "Quadrifolium")
    assert svg.count('<g class="pt"') == len(sub)
    assert svg.count('data-status="diverged"') == int((sub["status"] != "stable").sum())
    assert svg.count("<polyline") == 3  # one unbroken line per controller (stable above the edge)


def test_missing_report_md_is_an_error(tmp_path):
    st = S.load_study(ROOT / "studies" / "chapter4.yaml")
    with pytest.raises(FileNotFoundError, match="report.md"):
        write_report_html(st, _df(), tmp_path)


def _chromium_or_skip():
    if CHROMIUM:
        return CHROMIUM
    if IN_CI:
        pytest.fail("chromium is not installed in CI: `make chromium` (apt-get install chromium) "
                    "must run before the tests")
    pytest.skip("chromium not installed (run `make chromium`); the browser test is required in CI")


@pytest.mark.slow  # needs headless Chromium, which `make test-slow` installs
def test_report_in_headless_chromium(report, tmp_path):
    chromium = _chromium_or_skip()
    path, _, _ = report
    cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr",
           "--v=0", "--virtual-time-budget=10000", "--dump-dom", path.as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    dom = r.stdout
    m = re.search(r'<pre id="selfcheck" data-status="(\w+)">(.*?)</pre>', dom, flags=re.S)
    assert m, "self-check block missing from the rendered DOM:\n" + dom[-1500:]
    assert m.group(1) == "pass", m.group(2)
    assert "sorting: ok" in m.group(2) and "errors: none" in m.group(2)
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert not console, "\n".join(console)
