"""Study layer: YAML loading, expansion, summary numbers, claim verdicts, report outputs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ballplate_cli import study as S
from ballplate_cli.study.claims import with_measured
from ballplate_cli.study.report import write_study_outputs
from ballplate_cli.sweep_engine import parse_periods

PERIODS = [3.0 + 0.25 * i for i in range(29)]  # 3 .. 10 s
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------------------------
# synthetic runs tables
# --------------------------------------------------------------------------------------------


def _edge(x):
    return lambda T: T >= x - 1e-9


def _power(c, p):
    return lambda T: c * (10.0 / T) ** p


def thesis_like_spec():
    """A runs table that satisfies every Chapter 4 claim."""
    return {
        # quadrifolium: integral/sliding edges near 5.25, feedforward 3.75, ff >= 10x better,
        # sliding better than integral
        (2, 1, "integral"): (_edge(5.5), _power(2e-2, 2)),
        (2, 1, "sliding_mode"): (_edge(5.25), _power(1e-2, 2)),
        (2, 1, "feedforward"): (_edge(3.75), _power(5e-4, 3)),
        # Dürer folium: integral stable faster than sliding mode, sliding better where both
        (1, 2, "integral"): (_edge(4.0), _power(3e-2, 2)),
        (1, 2, "sliding_mode"): (_edge(6.0), _power(1e-2, 2)),
        (1, 2, "feedforward"): (_edge(3.5), _power(1e-3, 3)),
        # trifolium: sliding mode stable at 4.5 but unstable at 5.0 and 5.25
        (3, 1, "integral"): (_edge(5.0), _power(2e-2, 2)),
        (3, 1, "sliding_mode"): (lambda T: (T >= 5.5) or abs(T - 4.5) < 1e-9, _power(1e-2, 2)),
        (3, 1, "feedforward"): (_edge(3.5), _power(1e-3, 3)),
    }


def make_df(spec, periods=PERIODS, unstable_lsed=np.nan):
    rows = []
    for (n, d, kind), (stable_fn, lsed_fn) in spec.items():
        for T in periods:
            ok = bool(stable_fn(T))
            rows.append({
                "run_id": f"{n}{d}-{kind}-{T:g}",
                "controller.kind": kind, "setpoint.n": n, "setpoint.d": d, "setpoint.period": T,
                "status": "stable" if ok else "diverged",
                "failure_time": np.nan if ok else 2.0 * T,
                "lsed_normalized": lsed_fn(T) if ok else unstable_lsed,
                "lsed": np.nan, "max_error": np.nan, "peak_torque": 1.0,
                "saturated_fraction": 0.0, "wall_time": 0.1,
            })
    return pd.DataFrame(rows)


def claims_by_key(claims):
    """Map a short key to each claim's verdict."""
    out = {}
    for c in claims:
        text = c["claim"]
        if text.startswith("Quadrifolium: integral and sliding"):
            out["q_edges"] = c
        elif text.startswith("Quadrifolium: feed-forward stable"):
            out["q_ff_edge"] = c
        elif text.startswith("Quadrifolium: feed-forward LSED"):
            out["q_ff_ratio"] = c
        elif text.startswith("Quadrifolium: sliding mode LSED"):
            out["q_smc_vs_int"] = c
        elif text.startswith("Dürer folium: integral stable"):
            out["d_faster"] = c
        elif text.startswith("Dürer folium: sliding mode LSED"):
            out["d_smc_vs_int"] = c
        elif text.startswith("Trifolium: sliding-mode stability"):
            out["t_nonmono"] = c
        elif "LSED grows as T_r shrinks" in text:
            out[f"mono_{text.split(' (')[0]}"] = c
        elif "feed-forward has the lowest" in text:
            out[f"ffbest_{text.split(' (')[0]}"] = c
    return out


@pytest.fixture
def df():
    return make_df(thesis_like_spec())


# --------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------


def test_summarize_numbers(df):
    s = S.summarize(df)
    assert len(s) == 9
    row = s[(s["n"] == 2) & (s["d"] == 1) & (s["controller"] == "integral")].iloc[0]
    assert row["curve"] == "Quadrifolium"
    assert row["fastest_stable_period"] == 5.5
    assert row["stable_edge"] == 5.5
    assert row["last_unstable_period"] == 5.25
    assert row["stable"] == 19 and row["unstable"] == 10 and row["runs"] == 29
    assert row["lsed_at_6s"] == pytest.approx(2e-2 * (10 / 6) ** 2)
    ff6 = 5e-4 * (10 / 6) ** 3
    assert row["ratio_to_feedforward_6s"] == pytest.approx(2e-2 * (10 / 6) ** 2 / ff6)
    assert row["ratio_to_sliding_mode_6s"] == pytest.approx(2.0)
    smc = s[(s["n"] == 2) & (s["controller"] == "sliding_mode")].iloc[0]
    assert smc["ratio_to_feedforward_6s"] == pytest.approx(1e-2 * (10 / 6) ** 2 / ff6)
    assert math.isnan(smc["ratio_to_sliding_mode_6s"])
    ff = s[(s["n"] == 2) & (s["controller"] == "feedforward")].iloc[0]
    assert ff["stable_edge"] == 3.75 and ff["fastest_stable_period"] == 3.75
    assert math.isnan(ff["ratio_to_feedforward_6s"])
    assert bool(ff["monotone_stability"]) is True


def test_summarize_non_monotone_edge(df):
    s = S.summarize(df)
    t = s[(s["n"] == 3) & (s["controller"] == "sliding_mode")].iloc[0]
    assert t["fastest_stable_period"] == 4.5  # the isolated stable run
    assert t["stable_edge"] == 5.5  # stable for every T_r >= 5.5
    assert t["last_unstable_period"] == 5.25
    assert bool(t["monotone_stability"]) is False
    d = s[(s["n"] == 1) & (s["d"] == 2) & (s["controller"] == "sliding_mode")].iloc[0]
    assert d["lsed_at_6s"] == pytest.approx(1e-2 * (10 / 6) ** 2)  # 6 s is the first stable run


def test_summarize_lsed_at_6_nan_when_unstable():
    spec = {(2, 1, "integral"): (_edge(7.0), _power(1e-2, 2)),
            (2, 1, "feedforward"): (_edge(3.0), _power(1e-4, 2))}
    s = S.summarize(make_df(spec))
    row = s[s["controller"] == "integral"].iloc[0]
    assert math.isnan(row["lsed_at_6s"]) and math.isnan(row["ratio_to_feedforward_6s"])


def test_stability_edges_never_stable_and_all_stable():
    e = S.stability_edges([3, 4, 5], [False, False, False])
    assert math.isnan(e["edge"]) and math.isnan(e["fastest_stable"]) and e["last_unstable"] == 5
    e = S.stability_edges([5, 3, 4], [True, True, True])
    assert e["edge"] == 3 and e["fastest_stable"] == 3 and math.isnan(e["last_unstable"])
    e = S.stability_edges([3, 4, 5, 6], [True, False, True, True])
    assert e["edge"] == 5 and e["fastest_stable"] == 3 and e["monotone"] == 0.0


def test_stability_edges_with_several_runs_per_period():
    """Seeds pooled: the slowest period with one lost run has no edge (it used to raise)."""
    e = S.stability_edges([3, 3, 3.5, 3.5], [True, False, False, True])
    assert math.isnan(e["edge"]) and e["last_unstable"] == 3.5 and e["fastest_stable"] == 3
    e = S.stability_edges([3, 3, 3.5, 3.5], [True, False, True, True])
    assert e["edge"] == 3.5 and e["last_unstable"] == 3


# --------------------------------------------------------------------------------------------
# claims
# --------------------------------------------------------------------------------------------


def test_claims_all_agree_on_thesis_like_data(df):
    claims = S.evaluate_claims(df)
    for c in claims:
        assert set(c) == {"claim", "thesis", "ours", "verdict"}
        assert c["thesis"] and c["ours"]
    by = claims_by_key(claims)
    for key in ["q_edges", "q_ff_edge", "q_ff_ratio", "q_smc_vs_int", "d_faster", "d_smc_vs_int",
                "t_nonmono", "mono_Quadrifolium", "mono_Dürer folium", "mono_Trifolium",
                "ffbest_Quadrifolium"]:
        assert by[key]["verdict"] == "agree", (key, by[key])
    assert "5.5" in by["q_edges"]["ours"] and "5.25" in by["q_edges"]["ours"]


def test_claim_quadrifolium_edges_flip():
    base = thesis_like_spec()
    # integral stable down to 3.5 s: far below 5.25 - 0.5
    spec = base | {(2, 1, "integral"): (_edge(3.5), _power(2e-2, 2))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["q_edges"]["verdict"] == "partly"
    spec = base | {(2, 1, "integral"): (_edge(3.5), _power(2e-2, 2)),
                   (2, 1, "sliding_mode"): (_edge(8.0), _power(1e-2, 2))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["q_edges"]["verdict"] == "disagree"
    assert by["q_edges"]["ours"].startswith("Disagrees")


def test_claim_feedforward_edge_flip():
    spec = thesis_like_spec() | {(2, 1, "feedforward"): (_edge(6.0), _power(5e-4, 3))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["q_ff_edge"]["verdict"] == "disagree"
    # all stable down to 3 s: 3 < 3.75 - 0.5, so stable clearly faster than claimed
    spec = thesis_like_spec() | {(2, 1, "feedforward"): (_edge(3.0), _power(5e-4, 3))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["q_ff_edge"]["verdict"] == "disagree"
    # within tolerance: edge 4.0 (unstable at 3.75) still agrees with "about 3.75"
    spec = thesis_like_spec() | {(2, 1, "feedforward"): (_edge(4.0), _power(5e-4, 3))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["q_ff_edge"]["verdict"] == "agree"


def test_claim_ff_ratio_flip():
    spec = thesis_like_spec() | {(2, 1, "feedforward"): (_edge(3.75), _power(5e-3, 2))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))  # only 2x-4x better
    assert by["q_ff_ratio"]["verdict"] == "disagree"
    assert "median" in by["q_ff_ratio"]["ours"]


def test_claim_sliding_vs_integral_flip():
    spec = thesis_like_spec() | {(2, 1, "sliding_mode"): (_edge(5.25), _power(4e-2, 2)),
                                 (1, 2, "sliding_mode"): (_edge(6.0), _power(9e-2, 2))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["q_smc_vs_int"]["verdict"] == "disagree"
    assert by["d_smc_vs_int"]["verdict"] == "disagree"


def test_claim_durer_faster_flip():
    spec = thesis_like_spec() | {(1, 2, "integral"): (_edge(7.0), _power(3e-2, 2))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["d_faster"]["verdict"] == "disagree"


def test_claim_trifolium_non_monotone_flip():
    spec = thesis_like_spec() | {(3, 1, "sliding_mode"): (_edge(5.5), _power(1e-2, 2))}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["t_nonmono"]["verdict"] == "disagree"
    assert "monotone" in by["t_nonmono"]["ours"]


def test_claim_lsed_monotonicity_flip():
    grows_with_T = lambda T: 1e-3 * T  # noqa: E731 - LSED rising with the period
    spec = thesis_like_spec() | {(3, 1, k): (_edge(3.0), grows_with_T)
                                 for k in ("integral", "sliding_mode", "feedforward")}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["mono_Trifolium"]["verdict"] == "disagree"
    assert "rho = +1.00" in by["mono_Trifolium"]["ours"]
    spec = thesis_like_spec() | {(3, 1, "integral"): (_edge(3.0), grows_with_T)}
    by = claims_by_key(S.evaluate_claims(make_df(spec)))
    assert by["mono_Trifolium"]["verdict"] == "partly"
    assert by["mono_Quadrifolium"]["verdict"] == "agree"


def test_claims_missing_data_is_na():
    only_circle = make_df({(1, 1, "feedforward"): (_edge(3.0), _power(1e-3, 2)),
                           (1, 1, "integral"): (_edge(5.0), _power(1e-2, 2))})
    claims = S.evaluate_claims(only_circle)
    by = claims_by_key(claims)
    for key in ["q_edges", "q_ff_edge", "q_ff_ratio", "q_smc_vs_int", "d_faster",
                "d_smc_vs_int", "t_nonmono"]:
        assert by[key]["verdict"] == "n/a"
    assert by["mono_Circle"]["verdict"] == "agree"
    short = S.evaluate_claims(only_circle, include_missing=False)
    assert all("Circle" in c["claim"] for c in short)
    # smoke-like grid (5, 6 s only): edge claims that cannot be decided are n/a, not agree
    smoke = make_df(thesis_like_spec(), periods=[5.0, 6.0])
    by = claims_by_key(S.evaluate_claims(smoke))
    assert by["q_ff_edge"]["verdict"] == "n/a"


# --------------------------------------------------------------------------------------------
# study files
# --------------------------------------------------------------------------------------------


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


GOOD = """
name: t
title: "Test study"
base: {plant: {model: coupled}, setpoint: {kind: rose, r: 0.15}, integrator: {dt: 0.002}}
periods: "3:4:0.5"
controllers: [integral, feedforward]
curves:
  - {label: "Quadrifolium", n: 2, d: 1, figure: "Fig 4.1"}
  - {n: 2, d: 3, figure: "Fig A.3", setpoint_panel: true}
"""


def test_load_study_and_expand(tmp_path):
    st = S.load_study(write(tmp_path, GOOD))
    assert st.name == "t" and st.title == "Test study"
    assert st.periods == [3.0, 3.5, 4.0]
    assert [c.label for c in st.curves] == ["Quadrifolium", "Rose n=2 d=3"]
    assert [c.setpoint_panel for c in st.curves] == [False, True]
    configs, fields = S.study_configs(st)
    assert fields == S.SWEPT_FIELDS == S.swept_fields(st)
    assert len(configs) == 2 * 2 * 3
    c = configs[-1]
    assert c["controller"] == {"kind": "feedforward"}
    assert c["setpoint"] == {"kind": "rose", "r": 0.15, "n": 2, "d": 3, "period": 4.0}
    assert c["integrator"] == {"dt": 0.002} and c["plant"] == {"model": "coupled"}
    assert len({c["name"] for c in configs}) == len(configs)
    assert st.base["setpoint"] == {"kind": "rose", "r": 0.15}  # base not mutated


@pytest.mark.parametrize("fname", ["chapter4.yaml", "appendix_a.yaml", "smoke.yaml"])
def test_shipped_studies_load_and_validate(fname):
    st = S.load_study(ROOT / "studies" / fname)
    configs, _ = S.study_configs(st)
    assert st.controllers == ["integral", "sliding_mode", "feedforward"]
    assert st.r == 0.15
    if fname == "smoke.yaml":
        assert st.periods == [5.0, 6.0] and len(configs) == 6
        assert configs[0]["integrator"]["dt"] == 0.004
    else:
        assert st.periods[0] == 3.0 and st.periods[-1] == 10.0 and len(st.periods) == 29
    for c in configs:
        assert "gains" not in c["controller"] and c["controller"].get("tau") is None
    try:
        from ballplate_cli.config import config_from_dict
    except ImportError:  # pragma: no cover - config module not present
        return
    for c in configs[:: max(1, len(configs) // 12)]:
        config_from_dict(c)


def test_appendix_panels():
    st = S.load_study(ROOT / "studies" / "appendix_a.yaml")
    panels = {(c.n, c.d) for c in st.curves if c.setpoint_panel}
    assert panels == {(2, 3), (3, 5)}
    assert [(c.n, c.d) for c in st.curves] == [(1, 1), (1, 3), (2, 3), (3, 5)]


@pytest.mark.parametrize("text, field", [
    ("title: x\nperiods: '5,6'\ncontrollers: [integral]\ncurves: [{n: 2, d: 1}]\n", "name"),
    (GOOD.replace('periods: "3:4:0.5"', 'periods: "3:4:0.5:1"'), "periods"),
    (GOOD.replace('periods: "3:4:0.5"', 'periods: [5, x]'), "periods"),
    (GOOD.replace('periods: "3:4:0.5"', 'periods: "5,-1"'), "periods"),
    (GOOD.replace('periods: "3:4:0.5"', 'periods: "4:3:0.5"'), "periods"),
    (GOOD.replace("controllers: [integral, feedforward]", "controllers: []"), "controllers"),
    (GOOD.replace("controllers: [integral, feedforward]", "controllers: [integral, integral]"),
     "controllers"),
    (GOOD.replace("n: 2, d: 1,", "n: 0, d: 1,"), "curves[0].n"),
    (GOOD.replace("n: 2, d: 1,", "n: 2.5, d: 1,"), "curves[0].n"),
    (GOOD.replace("n: 2, d: 1,", "d: 1,"), "curves[0].n"),
    (GOOD.replace('figure: "Fig 4.1"', 'figur: "Fig 4.1"'), "curves[0].figur"),
    (GOOD + "claim: true\n", "claim"),
    (GOOD + "setpoint_panels: maybe\n", "setpoint_panels"),
    (GOOD.replace("base: {plant", "base: {setpoint: {kind: step}, plant").replace(
        ", setpoint: {kind: rose, r: 0.15}", ""), "base.setpoint.kind"),
    (GOOD.replace("base: {", "base: {controller: 3, "), "base.controller"),
    (GOOD.replace("curves:\n", "curves:\n  - {n: 2, d: 1}\n"), "curves[1]"),
])
def test_load_study_errors_name_file_and_field(tmp_path, text, field):
    p = write(tmp_path, text)
    with pytest.raises(ValueError) as ei:
        S.load_study(p)
    msg = str(ei.value)
    assert str(p) in msg and f"'{field}'" in msg, msg


def test_load_study_bad_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        S.load_study(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="not valid YAML"):
        S.load_study(write(tmp_path, "name: [unclosed\n"))
    with pytest.raises(ValueError, match="must be a mapping"):
        S.load_study(write(tmp_path, "- a\n- b\n"))


def test_parse_periods_forms():
    """One parser for sweep and study: ranges (with or without step), lists, YAML lists, numbers."""
    assert parse_periods("3:10:0.25")[-1] == 10.0
    assert len(parse_periods("3:10:0.25")) == 29
    assert parse_periods("3:10") == parse_periods("3:10:0.25")  # default step 0.25 s
    assert parse_periods("6,5") == [6.0, 5.0]  # given order; a study sorts (below)
    assert parse_periods([4, 4.5]) == [4.0, 4.5]
    assert parse_periods(["4", 4.5]) == [4.0, 4.5]
    assert parse_periods(6) == [6.0]
    assert parse_periods("0.1:0.3:0.1") == [0.1, 0.2, 0.3]
    for bad in (True, None, [], [1, "x"], [float("nan")], [-1], {"a": 1}):
        with pytest.raises(ValueError):
            parse_periods(bad)


@pytest.mark.parametrize("periods, expected", [
    ('"6,5,6"', [5.0, 6.0]), ('"5:6"', [5.0, 5.25, 5.5, 5.75, 6.0]), ("[6, 5]", [5.0, 6.0]),
    ("6", [6.0]), ('"5:6:0.5"', [5.0, 5.5, 6.0]),
])
def test_study_periods_every_form_sorted_unique(tmp_path, periods, expected):
    st = S.load_study(write(tmp_path, GOOD.replace('periods: "3:4:0.5"', f"periods: {periods}")))
    assert st.periods == expected


# --------------------------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------------------------


def test_write_study_outputs(tmp_path, df):
    st = S.load_study(ROOT / "studies" / "chapter4.yaml")
    out = tmp_path / "out"
    report = write_study_outputs(st, df, out)
    assert report == out / "report.md"
    assert report.stat().st_mode & 0o444 == 0o444  # world-readable like the other outputs
    for name in ["lsed_quadrifolium.png", "lsed_durer_folium.png", "lsed_trifolium.png",
                 "summary.csv", "claims.csv"]:
        assert (out / name).is_file(), name
    for name in ["lsed_quadrifolium.png", "lsed_durer_folium.png", "lsed_trifolium.png"]:
        assert (out / name).stat().st_size > 10_000
    assert not list(out.glob("setpoint_*.png"))
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*"))
    text = report.read_text(encoding="utf-8")
    assert text.startswith("# Chapter 4: normalized LSED studies")
    assert "| claim | thesis | ours | verdict |" in text
    assert "![Fig 4.1: LSED study, Quadrifolium (n = 2, d = 1)](lsed_quadrifolium.png)" in text
    assert "(lsed_durer_folium.png)" in text and "(lsed_trifolium.png)" in text
    assert "## Unstable runs" in text and "diverged" in text
    # configuration with defaults stated explicitly
    for needle in ["plant model", "coupled", "sliding-mode output measurement", "global",
                   "integrator tolerances rtol / atol", "1.000e-05 / 1.000e-08", "dopri5", "setpoint smoothing", "componentwise",
                   "sliding_mode 2", "3 to 10 s in steps of 0.25 s (29 periods)"]:
        assert needle in text, needle
    claims = pd.read_csv(out / "claims.csv")
    assert list(claims.columns) == ["claim", "thesis", "ours", "verdict"]
    assert (claims["verdict"] == "agree").all()
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 9 and "stable_edge" in summary.columns


def test_write_study_outputs_appendix_panels_and_disagreement(tmp_path):
    st = S.load_study(ROOT / "studies" / "appendix_a.yaml")
    spec = {}
    for n, d in [(1, 1), (1, 3), (2, 3), (3, 5)]:
        spec[(n, d, "integral")] = (_edge(5.0), _power(2e-2, 2))
        spec[(n, d, "sliding_mode")] = (_edge(5.5), _power(1e-2, 2))
        spec[(n, d, "feedforward")] = (_edge(3.5), lambda T: 1e-4 * T)  # grows with T_r
    report = write_study_outputs(st, make_df(spec), tmp_path)
    assert (tmp_path / "setpoint_rose_n_2_d_3.png").stat().st_size > 5_000
    assert (tmp_path / "setpoint_rose_n_3_d_5.png").stat().st_size > 5_000
    assert not (tmp_path / "setpoint_circle.png").exists()
    text = report.read_text(encoding="utf-8")
    assert "(setpoint_rose_n_2_d_3.png)" in text and "(lsed_rose_n_3_d_5.png)" in text
    assert "Quadrifolium" not in text.split("## Summary")[0]  # claims about absent curves omitted
    assert "partly" in text  # feedforward LSED grows with T_r on every curve


def test_write_study_outputs_no_claims(tmp_path, df):
    st = S.study_from_dict({"name": "x", "periods": "5,6", "controllers": ["integral"],
                            "curves": [{"n": 2, "d": 1}], "claims": False})
    report = write_study_outputs(st, df[df["controller.kind"] == "integral"], tmp_path)
    assert not (tmp_path / "claims.csv").exists()
    assert "switched off" in report.read_text(encoding="utf-8")


def test_refinement_configs_fill_the_gap_below_each_stability_edge():
    st = S.study_from_dict({
        "name": "r", "periods": "3:4:0.25", "controllers": ["integral"],
        "curves": [{"n": 3, "d": 1}], "refine_edges": 0.05,
        "base": {"setpoint": {"kind": "rose", "r": 0.15}},
    })
    df = pd.DataFrame({
        "setpoint.n": [3] * 5, "setpoint.d": [1] * 5, "controller.kind": ["integral"] * 5,
        "setpoint.period": [3.0, 3.25, 3.5, 3.75, 4.0],
        "status": ["off_plate", "stable", "diverged", "stable", "stable"],
    })
    extra = S.refinement_configs(st, df)
    periods = [c["setpoint"]["period"] for c in extra]
    assert periods == pytest.approx([3.55, 3.6, 3.65, 3.7])  # between last unstable 3.5 and edge 3.75
    assert all(c["controller"]["kind"] == "integral" for c in extra)
    st.refine_edges = None
    assert S.refinement_configs(st, df) == []


@pytest.mark.parametrize("bad", [0, -0.1, 2, True, "x"])
def test_refine_edges_must_be_a_small_positive_step(bad):
    with pytest.raises(ValueError, match="refine_edges"):
        S.study_from_dict({"name": "r", "periods": "3:4:0.5", "controllers": ["integral"],
                           "curves": [{"n": 2, "d": 1}], "refine_edges": bad})


# --------------------------------------------------------------------------------------------
# per-run measures the claims need: the smoothness of the three runs the smoothness claim uses
# --------------------------------------------------------------------------------------------

SMOOTH = ("rms_jerk_beta", "rms_jerk_gamma", "offband_energy_beta", "offband_energy_gamma",
          "offband_energy")
#: Smoothness values that satisfy the claim (sliding mode out of sync, the others in sync).
SMOOTH_VALUES = {"sliding_mode": (47.0, 60.0, 0.04, 0.04, 0.04),
                 "feedforward": (2.1, 2.1, 1.6e-4, 1.6e-4, 1.6e-4),
                 "integral": (3.4, 3.4, 5.2e-4, 5.2e-4, 5.2e-4)}


def _measured():
    return {f"21-{kind}-6": dict(zip(SMOOTH, v)) for kind, v in SMOOTH_VALUES.items()}


def test_the_smoothness_claim_says_which_runs_it_needs_measured(df):
    from ballplate_cli.study.claims import measures_needed

    assert measures_needed(df) == {"21-sliding_mode-6": ("smoothness",),
                                   "21-feedforward-6": ("smoothness",),
                                   "21-integral-6": ("smoothness",)}
    assert measures_needed(with_measured(df, _measured())) == {}
    assert measures_needed(df.drop(columns="run_id")) == {}
    assert measures_needed(df[df["setpoint.n"] == 3]) == {}  # no quadrifolium: no claim


def test_claims_evaluate_smoothness_from_the_measured_runs(df):
    plain = S.evaluate_claims(df)
    assert not [c for c in plain if c["claim"].startswith("sliding mode moves the plate")]
    measured = S.evaluate_claims(df, measured=_measured())
    smooth = [c for c in measured if c["claim"].startswith("sliding mode moves the plate")]
    assert len(smooth) == 1 and smooth[0]["verdict"] == "agree"
    assert smooth[0]["claim"].endswith("at T_r = 6 s") and "off-band energy share" in smooth[0]["ours"]
    # the other claims are those of the table alone
    assert [c for c in measured if c not in smooth] == plain
    # the same values as columns of the table give the same claims
    table = df.copy()
    for rid, values in _measured().items():
        for k, v in values.items():
            table.loc[table["run_id"] == rid, k] = v
    assert S.evaluate_claims(table) == measured


def test_claim_measures_runs_just_the_needed_runs_and_checks_they_are_the_recorded_ones(df):
    from ballplate_cli.study.measures import claim_measures

    configs = {rid: {"name": rid, "controller": {"kind": rid.split("-")[1]}}
               for rid in df["run_id"]}
    seen, lines = [], []

    def run_many(todo):
        for index, rid, cfg in todo:
            seen.append((rid, cfg["metrics"]["measures"]))
            row = df[df["run_id"] == rid].iloc[0]
            lsed = float(row["lsed_normalized"]) * (2.0 if "integral" in rid else 1.0)
            yield index, rid, {"status": "stable", "lsed_normalized": lsed,
                               **_measured()[rid], "dtw_normalized": 1.0}

    out = claim_measures(df, configs, run_many, echo=lines.append)
    assert sorted(seen) == sorted((rid, ["lsed", "smoothness"]) for rid in _measured())
    # the integral re-run is not the recorded run (another LSED): said, and left out
    assert set(out) == {"21-sliding_mode-6", "21-feedforward-6"}
    assert out["21-feedforward-6"] == _measured()["21-feedforward-6"]  # the smoothness only
    assert len(lines) == 1 and "21-integral-6" in lines[0] and "left out" in lines[0]
    assert claim_measures(with_measured(df, _measured()), configs, run_many) == {}


def _smoke_study(tmp_path, measures=None):
    import yaml

    raw = yaml.safe_load((ROOT / "studies" / "smoke.yaml").read_text(encoding="utf-8"))
    if measures:
        raw["base"]["metrics"] = {"measures": measures}
    path = tmp_path / f"smoke_{len(measures or [])}.yaml"
    path.write_text(yaml.safe_dump(raw, allow_unicode=True), encoding="utf-8")
    return path


def test_a_study_measures_smoothness_only_for_the_runs_its_claim_compares(tmp_path, monkeypatch):
    """The smoke study (quadrifolium, T_r = 5 and 6 s, three controllers): its runs compute no
    smoothness, the claim gets it for the three T_r = 6 s runs, and claims.csv is the same as
    that of the study whose every run computes the smoothness (as every run did before)."""
    from typer.testing import CliRunner

    from ballplate_cli.analysis import smoothness as SM
    from ballplate_cli.cli import app

    calls = []
    real = SM.smoothness

    def spy(traj, setpoint, start, end, *args, **kwargs):
        calls.append(traj.meta.get("controller"))
        return real(traj, setpoint, start, end, *args, **kwargs)

    monkeypatch.setattr(SM, "smoothness", spy)
    cli = CliRunner()
    res = cli.invoke(app, ["study", str(_smoke_study(tmp_path)), "--out", str(tmp_path / "on_demand"),
                           "--backend", "serial"])
    assert res.exit_code == 0, res.output
    assert sorted(calls) == ["feedforward", "integral", "sliding_mode"]  # 3 of the 6 runs
    runs = pd.read_csv(tmp_path / "on_demand" / "runs.csv")
    assert len(runs) == 6 and not set(SMOOTH) & set(runs.columns)

    calls.clear()
    res = cli.invoke(app, ["study", str(_smoke_study(tmp_path, ["lsed", "smoothness"])),
                           "--out", str(tmp_path / "every_run"), "--backend", "serial"])
    assert res.exit_code == 0, res.output
    every = pd.read_csv(tmp_path / "every_run" / "runs.csv")
    # asked for by the config: every stable run computes it, nothing is run again
    assert len(calls) == int((every["status"] == "stable").sum()) >= 3
    assert set(SMOOTH) <= set(every.columns)
    assert every.loc[every["status"] == "stable", list(SMOOTH)].notna().all().all()

    a = pd.read_csv(tmp_path / "on_demand" / "claims.csv")
    b = pd.read_csv(tmp_path / "every_run" / "claims.csv")
    pd.testing.assert_frame_equal(a, b)
    smooth = a[a["claim"].str.startswith("sliding mode moves the plate")]
    assert len(smooth) == 1 and smooth["verdict"].iloc[0] == "agree"
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "on_demand" / "summary.csv"),
                                  pd.read_csv(tmp_path / "every_run" / "summary.csv"))


def test_spearman_is_scipys_to_the_last_bit():
    """The claims' rank correlation is scipy.stats.spearmanr's value exactly (ties, constant
    inputs, fewer than 3 points), without importing scipy.stats for the report."""
    import warnings

    from scipy import stats

    from ballplate_cli.study.claims import _spearman

    rng = np.random.default_rng(7)
    for trial in range(2000):
        n = int(rng.integers(1, 30))
        x = np.round(rng.uniform(3, 10, n) * 4) / 4 if trial % 2 else rng.uniform(3, 10, n)
        y = np.round(rng.uniform(0, 3, n)) if trial % 3 == 0 else rng.lognormal(-5, 1, n)
        if trial % 7 == 0 and n:
            y[:] = y[0]
        if n < 3:
            ref = math.nan
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ref = float(stats.spearmanr(x, y).statistic)
        got = _spearman(x, y)
        assert got == ref or (math.isnan(got) and math.isnan(ref)), (x, y)


def test_the_workers_get_ready_for_the_claims_measures(tmp_path, monkeypatch):
    """A study with claims and the quadrifolium may need the smoothness of three runs after its
    sweeps; one without either does not. A worker's preparation for configs that measure
    smoothness imports SciPy's splines (and only then)."""
    from dataclasses import replace

    from ballplate_cli import warmup
    from ballplate_cli.analysis import smoothness
    from ballplate_cli.study.measures import measures_claims_may_need, with_measures

    chapter4 = S.load_study(ROOT / "studies" / "chapter4.yaml")
    appendix = S.load_study(ROOT / "studies" / "appendix_a.yaml")
    assert measures_claims_may_need(chapter4) == ("smoothness",)
    assert measures_claims_may_need(appendix) == ()  # no quadrifolium
    assert measures_claims_may_need(replace(chapter4, claims=False)) == ()
    loads = []
    monkeypatch.setattr(smoothness, "load_splines", lambda: loads.append(1))
    configs, _ = S.study_configs(chapter4)
    warmup.prepare_runs(configs[:2])
    assert loads == []
    warmup.prepare_runs([with_measures(configs[0], ("smoothness",))])
    assert loads == [1]
