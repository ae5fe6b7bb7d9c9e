"""The study summary (:mod:`ballplate_cli.study.summary`) over every shipped study file.

Each study in ``studies/`` is expanded and swept exactly as ``ballplate study`` does (the real
expansion, validation, sweep table and edge refinement), with a fast deterministic stand-in for
the simulation, so the summary's grouping is checked on the very columns a real study writes:
one row per curve x controller x grid setting, and each row's fastest stable period and LSED at
6 s equal to what that group's own rows of ``runs.csv`` say.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ballplate_cli.study import commands
from ballplate_cli.study.expansion import grid_combinations, swept_fields
from ballplate_cli.study.spec import load_study
from ballplate_cli.study.summary import REFERENCE_PERIOD, summarize

STUDIES = sorted((Path(__file__).parent.parent / "studies").glob("*.yaml"))


def _unit(*parts) -> float:
    """A number in [0, 1) fixed by ``parts`` (same on every machine and process)."""
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def fake_run(cfg: dict) -> dict:
    """Stand-in for a simulation: stable above a per-group edge, with a stable island below it
    now and then; the LSED depends on the period and on every other config value."""
    sp, kind = cfg["setpoint"], cfg["controller"]["kind"]
    period = float(sp["period"])
    group = (sp["n"], sp["d"], kind)
    edge = 3.0 + 3.0 * _unit("edge", group)
    island = _unit("island", group, period) < 0.15
    content = {k: v for k, v in cfg.items() if k not in ("name", "output")}
    if period >= edge or island:
        return {"status": "stable", "failure_time": math.nan,
                "lsed_normalized": 1e-3 * (1.0 + _unit("lsed", content)) * (1.0 + 1.0 / period)}
    return {"status": "unstable", "failure_time": 0.5 * period, "lsed_normalized": math.nan}


def _run_study(path: Path, out: Path, monkeypatch) -> pd.DataFrame:
    import ballplate_cli.runner
    import ballplate_cli.study.report
    import ballplate_cli.warmup

    captured = {}

    def keep_table(study, df, out_dir, **_):
        captured["df"] = df
        return Path(out_dir) / "report.md"

    monkeypatch.setattr(ballplate_cli.runner, "run_config", fake_run)
    monkeypatch.setattr(ballplate_cli.warmup, "warm_up", lambda **_: None)
    monkeypatch.setattr(ballplate_cli.study.report, "write_study_outputs", keep_table)
    status = commands.study_command(path, jobs=1, backend="serial", scheduler=None, out=out)
    assert status == 0
    on_disk = pd.read_csv(out / "runs.csv")
    assert len(on_disk) == len(captured["df"])
    return on_disk


def _cells(study, curve, kind: str, combo: dict) -> dict:
    """The grid fields' values as the runs table holds them: those of the resolved config of
    one of the group's runs, a value at its schema default included."""
    from ballplate_cli.config import config_from_dict
    from ballplate_cli.study.expansion import _run_config
    from ballplate_cli.sweep_engine.sweep import table_value

    resolved = config_from_dict(_run_config(study, curve, kind, study.periods[0], combo)).resolved()
    return {f: table_value(resolved, f) for f in combo}


def _matches(col: pd.Series, value) -> pd.Series:
    if value is None:
        return col.isna()
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return pd.Series(np.isclose(pd.to_numeric(col, errors="coerce"), float(value)),
                         index=col.index)
    return col.astype(str) == str(value)


def _group_mask(runs: pd.DataFrame, curve, kind: str, cells: dict) -> pd.Series:
    mask = ((runs["setpoint.n"] == curve.n) & (runs["setpoint.d"] == curve.d)
            & (runs["controller.kind"] == kind))
    for field, value in cells.items():
        mask &= _matches(runs[field], value)
    return mask


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_summary_has_one_row_per_curve_controller_and_grid_setting(path, tmp_path, monkeypatch):
    study = load_study(path)
    runs = _run_study(path, tmp_path / "out", monkeypatch)
    assert "output.dir" not in runs.columns  # a run's folder is not an axis
    combos = grid_combinations(study)
    summary = summarize(runs, labels={(c.n, c.d): c.label for c in study.curves},
                        axes=swept_fields(study))
    assert len(summary) == len(study.curves) * len(study.controllers) * len(combos), (
        summary.columns.tolist())
    lsed_col = f"lsed_at_{REFERENCE_PERIOD:g}s"
    for curve, kind, combo in itertools.product(study.curves, study.controllers, combos):
        cells = _cells(study, curve, kind, combo)
        own = runs[_group_mask(runs, curve, kind, cells)]
        assert len(own) >= len(study.periods), (curve, kind, combo)
        row_mask = (summary["n"] == curve.n) & (summary["d"] == curve.d) & (
            summary["controller"] == kind)
        for field, value in cells.items():
            row_mask &= _matches(summary[field], value)
        rows = summary[row_mask]
        assert len(rows) == 1, (curve, kind, combo, len(rows))
        row = rows.iloc[0]
        assert row["runs"] == len(own)
        stable = own[own["status"] == "stable"]
        expected_fastest = stable["setpoint.period"].min() if len(stable) else math.nan
        np.testing.assert_equal(row["fastest_stable_period"], expected_fastest)
        at_ref = stable[np.isclose(stable["setpoint.period"], REFERENCE_PERIOD)]
        expected_lsed = float(at_ref["lsed_normalized"].iloc[0]) if len(at_ref) else math.nan
        np.testing.assert_equal(row[lsed_col], expected_lsed)


def test_thesis_study_summary_compares_the_controllers(tmp_path, monkeypatch):
    """Chapter 4: nine rows, and the ratios between controllers are filled in wherever both
    runs at 6 s are stable."""
    path = next(p for p in STUDIES if p.stem == "chapter4")
    runs = _run_study(path, tmp_path / "out", monkeypatch)
    summary = summarize(runs)
    assert len(summary) == 9
    ratio = summary["ratio_to_feedforward_6s"]
    both = summary[summary["controller"] != "feedforward"]
    assert ratio[both.index].notna().any()


def test_plot_of_a_study_table_draws_one_line_per_curve_and_controller(tmp_path, monkeypatch):
    """``ballplate plot`` of a study's runs.csv: a run's folder (a column of tables written by
    earlier versions) does not split the lines."""
    from ballplate_cli.analysis.figures.compare import runs_plot_figure

    path = next(p for p in STUDIES if p.stem == "chapter4")
    runs = _run_study(path, tmp_path / "out", monkeypatch)
    runs["output.dir"] = [f"results/run{i}" for i in range(len(runs))]
    fig = runs_plot_figure(runs, "setpoint.period", "lsed_normalized", hue="controller.kind")
    lines = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == "series"]
    assert len(lines) == 9


def test_a_full_disk_while_writing_the_report_is_one_line(tmp_path, monkeypatch):
    """The runs are recorded; the report cannot be written: a usage-style error naming the
    file and the cause, not an internal error."""
    import errno

    import ballplate_cli.runner
    import ballplate_cli.study.report
    import ballplate_cli.warmup

    def full_disk(study, df, out_dir, **_):
        raise OSError(errno.ENOSPC, "No space left on device", str(Path(out_dir) / "report.md"))

    monkeypatch.setattr(ballplate_cli.runner, "run_config", fake_run)
    monkeypatch.setattr(ballplate_cli.warmup, "warm_up", lambda **_: None)
    monkeypatch.setattr(ballplate_cli.study.report, "write_study_outputs", full_disk)
    path = next(p for p in STUDIES if p.stem == "smoke")
    with pytest.raises(commands.CommandError) as info:
        commands.study_command(path, jobs=1, backend="serial", scheduler=None, out=tmp_path / "o")
    message = str(info.value)
    assert "report.md: no space left on device" in message and "\n" not in message
    assert (tmp_path / "o" / "records.jsonl").stat().st_size > 0


def test_summary_reports_the_effort_at_the_reference_period_after_the_old_columns():
    from ballplate_cli.study.grid_summary import grid_summary
    from ballplate_cli.study.summary import EFFORT_SUMMARY

    rows = []
    for kind, base in (("feedforward", 0.2), ("integral", 0.3)):
        for period in (4.0, 5.0, 6.0, 7.0):
            stable = period >= 5.0 or kind == "feedforward"
            rows.append({"controller.kind": kind, "setpoint.n": 2, "setpoint.d": 1, "setpoint.period": period,
                         "status": "stable" if stable else "diverged",
                         "lsed_normalized": 1e-3 * period if stable else np.nan,
                         "torque_rms": base / period, "torque_tv_per_s": 10 * base / period,
                         "saturated_fraction": 0.01 * period})
    runs = pd.DataFrame(rows)
    old = summarize(runs.drop(columns=list(EFFORT_SUMMARY)))
    new = summarize(runs)
    added = [f"{c}_at_{REFERENCE_PERIOD:g}s" for c in EFFORT_SUMMARY]
    assert new.columns.tolist() == old.columns.tolist() + added
    pd.testing.assert_frame_equal(new[old.columns], old)
    ff = new[new["controller"] == "feedforward"].iloc[0]
    assert ff["torque_rms_at_6s"] == pytest.approx(0.2 / 6) and ff["saturated_fraction_at_6s"] == 0.06
    # no stable run at the reference period: no effort either
    runs.loc[(runs["setpoint.period"] == 6.0) & (runs["controller.kind"] == "integral"), "status"] = "off_plate"
    integral = summarize(runs).set_index("controller").loc["integral"]
    assert math.isnan(integral["torque_rms_at_6s"]) and math.isnan(integral["torque_tv_per_s_at_6s"])
    # the grid summary: the median over a setting's stable runs at the reference period
    runs["seed"] = [0, 1] * 4
    runs["setpoint.period"] = 6.0
    runs["status"] = "stable"
    table = grid_summary(runs, ["seed"]).set_index("controller")
    assert table.loc["feedforward", "torque_rms"] == pytest.approx(np.median([0.2 / p for p in (4, 5, 6, 7)]))
    assert table.columns.tolist()[-3:] == list(EFFORT_SUMMARY)
