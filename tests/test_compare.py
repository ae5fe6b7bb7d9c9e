"""``ballplate plot`` (a runs.csv column against another) and ``ballplate compare`` (simulate
folders overlaid): the figure objects, the PNGs and the one-line usage errors."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ballplate_cli.analysis.figures.compare import (
    compare_figure,
    differing_fields,
    load_run_folders,
    runs_plot_figure,
)
from ballplate_cli.cli import app
from ballplate_cli.loop.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
FF6 = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
runner = CliRunner()


def _runs_table() -> pd.DataFrame:
    """A runs.csv as a sweep writes it: integral unstable at T_r = 3 s (no LSED)."""
    rows = []
    for kind, scale in (("integral", 1e-2), ("feedforward", 1e-4)):
        for period in (3.0, 4.0, 5.0, 6.0):
            unstable = kind == "integral" and period == 3.0
            rows.append({"run_id": f"{kind[:3]}{period}", "controller.kind": kind,
                         "setpoint.period": period,
                         "status": "diverged" if unstable else "stable",
                         "lsed_normalized": np.nan if unstable else scale / period})
    return pd.DataFrame(rows).sample(frac=1.0, random_state=1)  # row order must not matter


def _lines(fig, gid):
    return [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == gid]


def test_plot_one_line_per_hue_value_with_the_stable_runs_and_the_unstable_marked():
    fig = runs_plot_figure(_runs_table(), "setpoint.period", "lsed_normalized",
                           hue="controller.kind", log=True)
    series = {ln.get_label(): ln for ln in _lines(fig, "series")}
    assert set(series) == {"integral", "feedforward"}
    np.testing.assert_allclose(series["integral"].get_xdata(), [4.0, 5.0, 6.0])
    np.testing.assert_allclose(series["integral"].get_ydata(), [1e-2 / 4, 1e-2 / 5, 1e-2 / 6])
    np.testing.assert_allclose(series["feedforward"].get_xdata(), [3.0, 4.0, 5.0, 6.0])
    unstable = _lines(fig, "unstable")
    assert len(unstable) == 1 and list(unstable[0].get_xdata()) == [3.0]
    main_ax = series["integral"].axes
    assert unstable[0].axes is not main_ax  # in the strip below, not among the data
    assert main_ax.get_yscale() == "log"
    assert unstable[0].get_color() == series["integral"].get_color()


def test_plot_legend_is_off_the_data_and_no_label_is_clipped():
    fig = runs_plot_figure(_runs_table(), "setpoint.period", "lsed_normalized",
                           hue="controller.kind", log=True)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    main_ax = _lines(fig, "series")[0].axes
    legend = main_ax.get_legend()
    assert legend is not None
    assert legend.get_window_extent(renderer).x0 >= main_ax.get_window_extent(renderer).x1
    fig_box, tight = fig.bbox, fig.get_tightbbox(renderer).transformed(fig.dpi_scale_trans)
    assert tight.x0 >= fig_box.x0 - 1 and tight.x1 <= fig_box.x1 + 1
    assert tight.y0 >= fig_box.y0 - 1 and tight.y1 <= fig_box.y1 + 1


def test_plot_splits_a_hue_by_the_other_varying_config_field():
    a, b = _runs_table(), _runs_table()
    a["setpoint.n"], b["setpoint.n"] = 2, 3
    b["lsed_normalized"] *= 0.5
    fig = runs_plot_figure(pd.concat([a, b]), "setpoint.period", "lsed_normalized",
                           hue="controller.kind")
    labels = sorted(ln.get_label() for ln in _lines(fig, "series"))
    assert labels == ["controller.kind=feedforward, setpoint.n=2",
                      "controller.kind=feedforward, setpoint.n=3",
                      "controller.kind=integral, setpoint.n=2",
                      "controller.kind=integral, setpoint.n=3"]
    for ln in _lines(fig, "series"):  # a line never joins two curves: x strictly increasing
        assert np.all(np.diff(ln.get_xdata()) > 0)


def test_plot_command_writes_a_png(tmp_path):
    csv = tmp_path / "runs.csv"
    _runs_table().to_csv(csv, index=False)
    res = runner.invoke(app, ["plot", str(csv), "--x", "setpoint.period", "--y",
                              "lsed_normalized", "--hue", "controller.kind", "--log"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "lsed_normalized_vs_setpoint.period.png"
    assert out.read_bytes()[:8] == PNG_MAGIC and out.stat().st_size > 10_000


@pytest.mark.parametrize("option,value,hint", [
    ("--x", "setpoint.perod", "setpoint.period"),
    ("--y", "lsed_normalised", "lsed_normalized"),
    ("--hue", "controler.kind", "controller.kind"),
])
def test_plot_unknown_column_is_one_line_exit_2_naming_the_option(tmp_path, option, value, hint):
    csv = tmp_path / "runs.csv"
    _runs_table().to_csv(csv, index=False)
    res = runner.invoke(app, ["plot", str(csv), option, value, "--out", str(tmp_path / "p.png")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.output
    assert lines[0].startswith(f"error: {option}: unknown column {value!r}")
    assert f"did you mean '{hint}'" in lines[0]
    assert not (tmp_path / "p.png").exists()


def test_plot_y_must_be_numeric(tmp_path):
    csv = tmp_path / "runs.csv"
    _runs_table().to_csv(csv, index=False)
    res = runner.invoke(app, ["plot", str(csv), "--y", "controller.kind"])
    assert res.exit_code == 2
    assert res.stderr.startswith("error: --y: column 'controller.kind' is not numeric")


def test_plot_runs_csv_without_runs_is_an_error(tmp_path):
    csv = tmp_path / "runs.csv"
    _runs_table().head(0).to_csv(csv, index=False)
    res = runner.invoke(app, ["plot", str(csv)])
    assert res.exit_code == 2 and res.stderr.strip() == f"error: RUNS_CSV: {csv} has no runs"


def test_plot_out_must_be_png(tmp_path):
    csv = tmp_path / "runs.csv"
    _runs_table().to_csv(csv, index=False)
    res = runner.invoke(app, ["plot", str(csv), "--out", str(tmp_path / "p.pdf")])
    assert res.exit_code == 2 and res.stderr.startswith("error: --out:")


def test_differing_fields_ignores_output_and_sees_missing_keys():
    a = {"controller": {"kind": "integral", "tau": 1.0}, "output": {"dir": "a"}}
    b = {"controller": {"kind": "feedforward", "tau": 1.0}, "output": {"dir": "b"}, "x": 1}
    assert differing_fields([a, b]) == ["controller.kind", "x"]
    assert differing_fields([a, dict(a, output={"dir": "c"})]) == []


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """Two short simulate folders that differ in controller.kind only."""
    base = tmp_path_factory.mktemp("runs")
    dirs = []
    for kind in ("feedforward", "integral"):
        d = base / kind
        res = runner.invoke(app, ["simulate", str(FF6), "--set", f"controller.kind={kind}",
                                  "--set", "setpoint.period=2", "--set", "duration=5", "--out", str(d), "--no-figures"])
        assert res.exit_code == 0, res.output
        dirs.append(d)
    return dirs


def test_compare_legend_names_the_differing_field_and_draws_each_run(two_runs):
    fig = compare_figure(two_runs)
    legend_texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("controller.kind=feedforward") for t in legend_texts)
    assert any(t.startswith("controller.kind=integral") for t in legend_texts)
    assert not any("output.dir" in t for t in legend_texts)
    path_ax = next(ax for ax in fig.axes if ax.get_title() == "ball path on the plate")
    for folder, run in zip(two_runs, load_run_folders(two_runs)):
        traj = Trajectory.load(folder / "trajectory.npz")
        line = next(ln for ln in path_ax.get_lines()
                    if ln.get_label().startswith(f"controller.kind={folder.name}"))
        np.testing.assert_array_equal(line.get_xdata(), traj.state[:, 0])
        np.testing.assert_array_equal(line.get_ydata(), traj.state[:, 4])
        assert run.config["controller"]["kind"] == folder.name
    # same desired curve for both runs: drawn once
    assert sum(ln.get_label() == "desired curve" for ln in path_ax.get_lines()) == 1
    torque_axes = [ax for ax in fig.axes if ax.get_title().startswith("applied torque")]
    tmax = Trajectory.load(two_runs[0] / "trajectory.npz").meta["torque_max"]
    for ax in torque_axes:  # the shared torque limit, dashed at +-T_max
        levels = sorted(ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_linestyle() == "--")
        assert levels == pytest.approx([-tmax, tmax])


def test_compare_command_writes_a_png(two_runs, tmp_path):
    out = tmp_path / "cmp.png"
    res = runner.invoke(app, ["compare", *map(str, two_runs), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:8] == PNG_MAGIC and out.stat().st_size > 20_000


def test_compare_folder_without_trajectory_is_one_line_exit_2(two_runs, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "cmp.png"
    res = runner.invoke(app, ["compare", str(two_runs[0]), str(empty), "--out", str(out)])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0] == (f"error: {empty}: no trajectory.npz (not a "
                                            "`ballplate simulate` output folder)")
    assert not out.exists()


def _log_of(folder: Path, path: Path, drop: str | None = None) -> Path:
    """A rig log CSV from a simulate folder's trajectory (the columns of --export csv)."""
    df = Trajectory.load(folder / "trajectory.npz").to_pandas()
    cols = ["t", "x", "y", "beta", "gamma", "T_beta", "T_gamma"]
    df[[c for c in cols if c != drop]].to_csv(path, index=False)
    return path


def test_compare_draws_a_log_csv_on_the_same_axes_as_the_runs(two_runs, tmp_path):
    log = _log_of(two_runs[1], tmp_path / "rig.csv")
    fig = compare_figure([two_runs[0], log])
    traj = Trajectory.load(two_runs[1] / "trajectory.npz")
    path_ax = next(ax for ax in fig.axes if ax.get_title() == "ball path on the plate")
    (logged,) = [ln for ln in path_ax.get_lines() if ln.get_gid() == "log"]
    assert logged.get_label() == "rig.csv (log)"
    np.testing.assert_allclose(logged.get_xdata(), traj.state[:, 0][np.append(traj.t[1:] > traj.t[:-1], True)])
    run_line = next(ln for ln in path_ax.get_lines() if ln.get_label().startswith(two_runs[0].name))
    assert run_line.get_color() != logged.get_color()
    torque_axes = [ax for ax in fig.axes if ax.get_title().startswith("applied torque")]
    assert all(any(ln.get_gid() == "log" for ln in ax.get_lines()) for ax in torque_axes)
    assert "with 1 log" in fig._suptitle.get_text()
    out = tmp_path / "cmp.png"
    res = runner.invoke(app, ["compare", str(two_runs[0]), str(log), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_compare_log_without_a_column_is_one_line_exit_2_naming_it(two_runs, tmp_path):
    log = _log_of(two_runs[0], tmp_path / "rig.csv", drop="gamma")
    out = tmp_path / "cmp.png"
    res = runner.invoke(app, ["compare", str(two_runs[0]), str(log), "--out", str(out)])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {log}: gamma: column 'gamma' is missing")
    assert not out.exists()
