"""Grid-study figures (:mod:`ballplate_cli.analysis.figures.hardware`): the layout follows the grid."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from ballplate_cli.analysis.figures.hardware import grid_study_figure
from ballplate_cli.study.grid_summary import grid_summary


def _runs(fields: dict) -> pd.DataFrame:
    """A synthetic runs table: LSED grows with the noise, kalman < finite_difference; the
    finite-difference runs are unstable above 1 mm."""
    rows = []
    for kind, *vals in itertools.product(["integral", "feedforward"], *fields.values()):
        row = dict(zip(fields, vals), **{"controller.kind": kind, "setpoint.period": 6.0,
                                         "setpoint.n": 2, "setpoint.d": 1})
        noise = row.get("sensors.position.noise", 0.0)
        fd = row.get("estimator.kind") == "finite_difference"
        stable = not (fd and noise > 0.001)
        row["status"] = "stable" if stable else "off_plate"
        row["lsed_normalized"] = (1e-3 + noise * (10 if fd else 1) + 1e-5 * row.get("seed", 0)
                                  if stable else np.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def test_numeric_axis_with_other_settings_and_seeds_gives_one_column_per_controller():
    fields = {"sensors.position.noise": [0.0, 0.001, 0.002],
              "estimator.kind": ["finite_difference", "kalman"], "seed": [0, 1, 2]}
    runs = _runs(fields)
    table = grid_summary(runs, list(fields))
    fig = grid_study_figure(runs, table, list(fields), "t", 6.0)
    axes = fig.get_axes()
    assert len(axes) == 4  # rows LSED and stable share x 2 controllers
    assert axes[0].get_title() and axes[2].get_title() and not axes[1].get_title()
    legend = fig.legends[0]
    assert sorted(t.get_text() for t in legend.get_texts()) == [
        "kind = finite_difference", "kind = kalman"]
    share_ax = axes[3]  # feed forward, stable share: 100, 100, 0 for finite differences
    fd_line = next(line for line in share_ax.get_lines() if line.get_label() == "kind = finite_difference")
    assert list(fd_line.get_ydata()) == [100.0, 100.0, 0.0]
    lsed_ax = axes[2]  # feed forward, LSED (axes are made column by column)
    kal = next(line for line in lsed_ax.get_lines() if line.get_label() == "kind = kalman")
    np.testing.assert_allclose(kal.get_ydata(), [1e-3 + 1e-5, 2e-3 + 1e-5, 3e-3 + 1e-5])  # medians


def test_seeds_alone_still_give_the_draws_layout():
    fields = {"seed": [0, 1, 2]}
    runs = _runs(fields)
    fig = grid_study_figure(runs, grid_summary(runs, list(fields)), list(fields), "t", 6.0)
    assert len(fig.get_axes()) == 2 and fig.get_axes()[1].get_ylabel() == "stable draws [%]"


def test_a_grid_setting_at_its_default_is_labelled_default_not_nan():
    """A field left at its schema default is an empty cell of the runs table (NaN): the legend
    says ``default``."""
    import math

    from ballplate_cli.analysis.figures.hardware import _short

    assert _short("controller.delay", math.nan) == "delay = default"
    assert _short("controller.delay", None) == "delay = default"
    assert _short("controller.delay", 1.0) == "delay = 1"
    assert _short("estimator.kind", "kalman") == "kind = kalman"


def test_many_settings_get_one_row_each_with_unstable_ones_marked_at_the_edge():
    """Four two-valued fields next to a numeric one (more combinations than a panel can show as
    lines): one row per grid setting, top to bottom in grid order, a marker per controller
    where it has a value and an x at the right edge where it was unstable."""
    from ballplate_cli.analysis.figures import hardware as H

    fields = {"sensors.position.noise": [0.0, 0.002], "estimator.kind": ["finite_difference", "kalman"],
              "controller.delay": [0, 1], "plant.randomize.z_p": [0.0, 0.1],
              "disturbances.0.velocity.0": [0.0, 0.5]}
    runs = _runs(fields)
    table = grid_summary(runs, list(fields))
    fig = grid_study_figure(runs, table, list(fields), "t", 6.0)
    axes = fig.get_axes()
    assert len(axes) == 1  # the synthetic table has only the LSED
    ax = axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert len(labels) == 32 and labels[-1] == ("noise = 0, kind = finite_difference, delay = 0, "
                                                "z_p = 0, velocity = 0")  # the first setting, on top
    ff = next(line for line in ax.get_lines() if line.get_label() == H.controller_label("feedforward"))
    assert len(ff.get_xdata()) == 24  # 8 of the 32 settings (finite differences at 2 mm) unstable
    edge = [line for line in ax.get_lines() if line.get_marker() == "x"]
    assert sorted(len(line.get_ydata()) for line in edge) == [8, 8]  # per controller


def test_several_periods_get_a_row_per_period_and_setting_laid_out_without_collapse():
    """The same layout with three periods swept (the poke study of the orbit MPC): a row per
    period and setting, each with that period's LSED, and a panel with nothing unstable in it
    (peak deviations) does not collapse the layout."""
    import warnings

    from ballplate_cli.study.grid_report import _period_rows

    fields = {"sensors.position.noise": [0.0, 0.002], "estimator.kind": ["finite_difference", "kalman"],
              "controller.delay": [0, 1], "plant.randomize.z_p": [0.0, 0.1]}
    runs = pd.concat([_runs(fields).assign(**{"setpoint.period": p}) for p in (6.0, 3.0)],
                     ignore_index=True)
    runs.loc[runs["setpoint.period"] == 3.0, "lsed_normalized"] *= 10
    runs["peak_deviation"] = 0.2
    runs["recovery_time"] = 1.0
    table = grid_summary(runs, list(fields))
    fig = grid_study_figure(runs, table, list(fields), "t", 6.0,
                            period_rows=_period_rows(runs, list(fields)))
    lsed_ax, peak_ax = fig.get_axes()[:2]
    labels = [t.get_text() for t in lsed_ax.get_yticklabels()]
    assert len(labels) == 32 and labels[-1].startswith("T_r = 6 s, noise = 0, kind = finite_difference")
    assert labels[0].startswith("T_r = 3 s, noise = 0.002, kind = kalman")
    ff = next(line for line in lsed_ax.get_lines() if line.get_marker() != "x")
    assert np.nanmax(ff.get_xdata()) > 5 * np.nanmin(ff.get_xdata())  # both periods' LSED
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "constrained_layout not applied" is a warning
        fig.canvas.draw()
    assert peak_ax.get_position().x0 > lsed_ax.get_position().x1  # laid out side by side
