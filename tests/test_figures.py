"""Figures: single-run panels, LSED study figure, rose setpoint panel, atomic PNG saving."""

from __future__ import annotations

import math
from types import SimpleNamespace

import matplotlib
import matplotlib.patches
import numpy as np
import pandas as pd
import pytest

from ballplate_cli.analysis import figures as F


def fake_traj(status="stable", failure_time=None, kind="feedforward", n=2, d=1, T=6.0, N=1200):
    """A stand-in Trajectory: a rose with a lagging response, made-up torques."""
    t = np.linspace(0.0, 4 * T, N)
    k = n / d
    w = F._rose_closing_angle(n, d) / T
    r = 0.15
    xd = r / 2 * (np.cos((k + 1) * w * t) + np.cos((k - 1) * w * t))
    yd = r / 2 * (np.sin((k + 1) * w * t) - np.sin((k - 1) * w * t))
    sm = 1 - np.exp(-t)
    xs, ys = xd * sm + 0.075 * (1 - sm), yd * sm + 0.075 * (1 - sm)
    state = np.zeros((N, 8))
    state[:, 0] = np.roll(xs, 5) * 1.05
    state[:, 4] = np.roll(ys, 5) * 1.05
    state[:, 2] = 0.05 * np.sin(2 * w * t)
    state[:, 6] = 0.05 * np.cos(2 * w * t)
    sp = np.zeros((N, 8))
    sp[:, 0], sp[:, 4] = xs, ys
    sp[:, 2] = 0.045 * np.sin(2 * w * t)
    sp[:, 6] = 0.045 * np.cos(2 * w * t)
    tff = np.column_stack([0.8 * np.sin(3 * w * t), 0.8 * np.cos(3 * w * t)])
    tfb = 0.05 * np.column_stack([np.sin(9 * t), np.cos(9 * t)])
    torque = np.clip(tff - tfb, -1.33, 1.33)
    sliding = 5e-4 * np.column_stack([np.sin(20 * t), np.cos(20 * t)])
    meta = {"controller": kind, "plant": "coupled", "name": "fake",
            "setpoint": {"kind": "rose", "n": n, "d": d, "r": r, "period": T},
            "torque_max": 1.33, "half_width": 0.25, "smoothing": "componentwise",
            "measurement": "global" if kind == "sliding_mode" else None,
            "bl_size": 0.001 if kind == "sliding_mode" else None}
    return SimpleNamespace(t=t, state=state, torque=torque, torque_ff=tff, torque_fb=tfb,
                           setpoint=sp, desired=np.column_stack([xd, yd]), sliding=sliding,
                           status=status, failure_time=failure_time, meta=meta)


def lsed_df():
    rows = []
    for kind, edge, c in [("integral", 5.5, 2e-2), ("sliding_mode", 5.25, 1e-2),
                          ("feedforward", 3.75, 5e-4)]:
        for T in np.arange(3.0, 10.01, 0.25):
            ok = T >= edge
            lsed = c * (10 / T) ** 2 if ok else (0.5 if (kind == "integral" and T == 5.25) else np.nan)
            rows.append({"controller.kind": kind, "setpoint.n": 2, "setpoint.d": 1,
                         "setpoint.period": T, "status": "stable" if ok else "off_plate",
                         "lsed_normalized": lsed})
    return pd.DataFrame(rows)


def test_agg_backend():
    assert matplotlib.get_backend().lower() == "agg"


def test_rose_closing_angle():
    assert F._rose_closing_angle(2, 1) == pytest.approx(2 * math.pi)
    assert F._rose_closing_angle(1, 2) == pytest.approx(4 * math.pi)
    assert F._rose_closing_angle(3, 1) == pytest.approx(math.pi)
    assert F._rose_closing_angle(1, 1) == pytest.approx(math.pi)
    assert F._rose_closing_angle(1, 3) == pytest.approx(3 * math.pi)
    assert F._rose_closing_angle(2, 3) == pytest.approx(6 * math.pi)
    assert F._rose_closing_angle(3, 5) == pytest.approx(5 * math.pi)
    assert F._rose_closing_angle(4, 2) == pytest.approx(2 * math.pi)  # reduced to 2/1
    with pytest.raises(ValueError):
        F._rose_closing_angle(0, 1)


@pytest.mark.parametrize("n, d", [(2, 1), (1, 2), (3, 1), (1, 1), (1, 3), (2, 3), (3, 5)])
def test_rose_points_close_and_stay_within_r(n, d):
    x, y = F.rose_points(n, d, 0.15)
    assert x[0] == pytest.approx(0.15) and y[0] == pytest.approx(0.0, abs=1e-12)
    assert x[-1] == pytest.approx(x[0], abs=1e-9) and y[-1] == pytest.approx(y[0], abs=1e-9)
    assert np.hypot(x, y).max() <= 0.15 + 1e-12


def test_rose_circle_is_a_circle():
    x, y = F.rose_points(1, 1, 0.15)
    # r cos(theta) in polar form: circle of diameter r centred at (r/2, 0)
    assert np.allclose(np.hypot(x - 0.075, y), 0.075)


def test_time_series_figure(tmp_path):
    fig = F.time_series_figure(fake_traj())
    axes = fig.axes
    assert len(axes) == 10
    labels = [a.get_ylabel() for a in axes]
    assert any("[m]" in lab for lab in labels) and any("[rad]" in lab for lab in labels)
    assert any("[N m]" in lab for lab in labels)
    torque_ax = axes[4]  # row 3, x column
    ys = sorted(line.get_ydata()[0] for line in torque_ax.get_lines() if line.get_linestyle() == "--")
    assert ys == pytest.approx([-1.33, 1.33])
    assert "FSFB with feed forward" in fig._suptitle.get_text()
    assert "status: stable" in fig._suptitle.get_text()
    p = F.save_figure(fig, tmp_path / "ts.png")
    assert p.stat().st_size > 20_000
    assert not list(tmp_path.glob("*.tmp"))


def test_time_series_marks_failure(tmp_path):
    fig = F.time_series_figure(fake_traj(status="diverged", failure_time=10.0))
    ax = fig.axes[0]
    assert any(np.allclose(line.get_xdata(), 10.0) for line in ax.get_lines())
    assert any("diverged" in t.get_text() for t in ax.texts)
    assert "diverged" in fig._suptitle.get_text()
    assert F.save_figure(fig, tmp_path / "ts_fail.png").stat().st_size > 20_000


def test_ball_path_figure(tmp_path):
    fig = F.ball_path_figure(fake_traj())
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    labels = [line.get_label() for line in ax.get_lines()]
    assert {"plate edge", "desired path", "ball path (response)", "start"} <= set(labels)
    edge = next(line for line in ax.get_lines() if line.get_label() == "plate edge")
    assert np.abs(edge.get_xdata()).max() == pytest.approx(0.25)
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert F.save_figure(fig, tmp_path / "path.png").stat().st_size > 15_000


def test_sliding_figure(tmp_path):
    fig = F.sliding_figure(fake_traj(kind="sliding_mode"))
    assert len(fig.axes) == 2
    ys = sorted(line.get_ydata()[0] for line in fig.axes[0].get_lines() if line.get_linestyle() == "--")
    assert ys == pytest.approx([-0.001, 0.001])
    assert F.save_figure(fig, tmp_path / "s.png").stat().st_size > 10_000


def test_lsed_study_figure(tmp_path):
    fig = F.lsed_study_figure(lsed_df(), "Quadrifolium rose curve, n = 2, d = 1",
                              figure_label="Fig 4.1")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    assert "Quadrifolium" in ax.get_title() and "Fig 4.1" in ax.get_title()
    assert "[m]" in ax.get_ylabel() and "[s]" in ax.get_xlabel()
    lines = ax.get_lines()
    unstable = [ln for ln in lines if ln.get_marker() == "x"]
    assert unstable and all(ln.get_color() == "red" for ln in unstable)
    n_unstable = sum(len(ln.get_xdata()) for ln in unstable)
    assert n_unstable == 10 + 9 + 3  # every run whose status is not stable
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend.count("unstable") == 1
    assert {"FSFB with integral action", "SISO sliding mode", "FSFB with feed forward"} <= set(legend)
    # the finite unstable LSED (integral at 5.25 s) sits at its value
    pts = [(x, y) for ln in unstable for x, y in zip(ln.get_xdata(), ln.get_ydata())]
    assert (5.25, 0.5) in pts
    # stable runs are connected, the line breaks (NaN) at unstable periods
    ff = next(ln for ln in lines if ln.get_label() == "FSFB with feed forward")
    assert ff.get_linestyle() == "-" and np.isnan(ff.get_ydata()[0])
    assert np.isfinite(ff.get_ydata()[3])
    assert F.save_figure(fig, tmp_path / "lsed.png").stat().st_size > 20_000


def test_lsed_study_figure_filters_and_empty(tmp_path):
    df = lsed_df()
    other = df.assign(**{"setpoint.n": 3})
    fig = F.lsed_study_figure(pd.concat([df, other]), "x", n=3, d=1)
    assert sum(len(ln.get_xdata()) for ln in fig.axes[0].get_lines() if ln.get_marker() == "x") == 22
    fig = F.lsed_study_figure(df.iloc[0:0], "nothing")
    assert fig.axes[0].get_yscale() == "log"
    assert F.save_figure(fig, tmp_path / "empty.png").stat().st_size > 1_000


def test_setpoint_curve_figure(tmp_path):
    fig = F.setpoint_curve_figure(2, 3, 0.15)
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert "n = 2" in ax.get_title() and "d = 3" in ax.get_title() and "6" in ax.get_title()
    path = next(ln for ln in ax.get_lines() if ln.get_label() == "desired path")
    assert np.hypot(path.get_xdata(), path.get_ydata()).max() == pytest.approx(0.15, rel=1e-3)
    assert F.save_figure(fig, tmp_path / "sp.png").stat().st_size > 10_000


def test_save_figure_overwrites_atomically(tmp_path):
    target = tmp_path / "sub" / "f.png"
    F.save_figure(F.setpoint_curve_figure(1, 1, 0.15), target)
    first = target.read_bytes()
    F.save_figure(F.setpoint_curve_figure(3, 1, 0.15), target)
    assert target.read_bytes() != first and target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["f.png"]


def test_saved_png_is_world_readable(tmp_path):
    p = F.save_figure(F.setpoint_curve_figure(1, 2, 0.15), tmp_path / "r.png")
    assert p.stat().st_mode & 0o444 == 0o444


def test_time_series_spike_does_not_flatten_torque_panel():
    tr = fake_traj(kind="sliding_mode", status="off_plate", failure_time=20.0)
    tr.torque_ff[-1, 0] = 2000.0
    fig = F.time_series_figure(tr)
    ax = fig.axes[6]  # row 4 (T-hat, T-tilde), x column
    assert ax.get_ylim()[1] < 10.0
    assert any("clipped" in t.get_text() for t in ax.texts)
    assert any("nullifying" in t.get_text() for t in ax.get_legend().get_texts())


# panels that mean something, the LSED's reference and window, legends off the data


def test_time_series_integral_has_no_empty_split_panel():
    tr = fake_traj(kind="integral")
    tr.torque_ff = np.zeros_like(tr.torque_ff)
    fig = F.time_series_figure(tr)
    assert len(fig.axes) == 8
    assert not any("hat T" in (a.get_ylabel() or "") for a in fig.axes)
    assert len(F.time_series_figure(fake_traj()).axes) == 10


def test_time_series_error_against_desired_window_shaded_lsed_in_title():
    tr = fake_traj()
    fig = F.time_series_figure(tr, lsed=3.2e-4)
    err_ax = fig.axes[8]  # last row, x column
    line = err_ax.get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), tr.desired[:, 0] - tr.state[:, 0])
    assert "desired" in line.get_label()
    assert F.steady_state_window(tr) == (12.0, 24.0)
    for ax in fig.axes:
        spans = [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches
                 if isinstance(p, matplotlib.patches.Rectangle)]
        assert any(np.isclose(a, 12.0) and np.isclose(b, 24.0) for a, b in spans), spans
    assert "normalized LSED 3.200e-04 m" in fig._suptitle.get_text()
    tr.meta["config"] = {"metrics": {"reference": "smoothed"}}
    fig = F.time_series_figure(tr)
    np.testing.assert_allclose(fig.axes[8].get_lines()[0].get_ydata(),
                               tr.setpoint[:, 0] - tr.state[:, 0])


def _bbox(artist, fig):
    return artist.get_window_extent(fig.canvas.get_renderer())


def test_legends_are_off_the_data():
    for fig in (F.time_series_figure(fake_traj(status="diverged", failure_time=10.0)),
                F.ball_path_figure(fake_traj()), F.sliding_figure(fake_traj(kind="sliding_mode"))):
        fig.canvas.draw()
        for ax in fig.axes:
            leg = ax.get_legend()
            assert leg is not None
            assert _bbox(leg, fig).x0 >= _bbox(ax, fig).x1 - 1.0  # right of the panel
            assert _bbox(leg, fig).x1 <= fig.bbox.x1 + 1.0  # and not cut off


def test_ball_path_shows_where_the_ball_left_the_plate():
    tr = fake_traj(status="off_plate", failure_time=20.0)
    tr.state[-1, 4] = 0.31
    ax = F.ball_path_figure(tr).axes[0]
    assert ax.get_ylim()[1] > 0.31


def test_lsed_study_band_labels_are_not_clipped():
    fig = F.lsed_study_figure(lsed_df(), "Quadrifolium")
    fig.canvas.draw()
    ax = fig.axes[0]
    labels = [t for t in ax.texts if t.get_text() in ("integral", "sliding", "feed-fwd")]
    assert len(labels) == 3
    for t in labels:
        b, a = _bbox(t, fig), _bbox(ax, fig)
        assert a.x0 <= b.x0 and b.x1 <= a.x1  # inside the axes, so inside the figure


def test_lsed_study_figure_other_measure():
    df = lsed_df().assign(dtw_normalized=lambda d: 0.5 * d["lsed_normalized"])
    fig = F.lsed_study_figure(df, "Quadrifolium", measure="dtw_normalized")
    ax = fig.axes[0]
    assert ax.get_ylabel() == "normalized DTW [m]" and ax.get_title().startswith("normalized DTW")
    ff = next(ln for ln in ax.get_lines() if ln.get_label() == "FSFB with feed forward")
    ref = df[df["controller.kind"] == "feedforward"].sort_values("setpoint.period")
    np.testing.assert_allclose(ff.get_ydata()[3:], ref["dtw_normalized"].to_numpy()[3:])


@pytest.mark.parametrize("make", [
    lambda: F.lsed_study_figure(lsed_df(), "Quadrifolium", figure_label="Fig 4.1"),
    lambda: F.setpoint_curve_figure(3, 5, 0.15),
    lambda: F.time_series_figure(fake_traj()),
    lambda: F.ball_path_figure(fake_traj()),
], ids=["lsed_study", "setpoint_curve", "time_series", "ball_path"])
def test_fixed_title_place_draws_what_the_automatic_one_draws(make, monkeypatch):
    """The titles placed at y = 1 (to skip matplotlib's search for tick labels above the axes)
    are where the automatic placement puts them: the two renderings are the same pixels."""
    import io

    def png(fig):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=60)
        return buf.getvalue()

    fixed = png(make())
    auto_calls = []
    real = matplotlib.axes.Axes.set_title

    def automatic(self, label, *args, y=None, **kwargs):  # drop the fixed place
        auto_calls.append(label)
        return real(self, label, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "set_title", automatic)
    auto = png(make())
    assert auto_calls, "the figure sets no title through set_title"
    assert fixed == auto


def test_lsed_figure_fixed_margins_draw_what_the_constrained_layout_draws(monkeypatch):
    """At the PNG resolution the LSED figure's fixed margins are where the constrained layout
    puts its axes (the same pixels, with a report's title and decade labels of one digit);
    labels the margins were not measured for (decades of two digits, a mathtext or long
    title, less than two decades) are laid out by the constrained layout."""
    import io

    from matplotlib.layout_engine import ConstrainedLayoutEngine

    from ballplate_cli.analysis.figures import study, style

    def png(fig):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=style._DPI)
        return buf.getvalue()

    df = lsed_df()

    def make(data=df, label="Quadrifolium rose curve, n = 2, d = 1", **kw):
        return F.lsed_study_figure(data, label, figure_label="Figure 4.1", **kw)

    fixed = make()
    assert fixed.get_layout_engine() is None
    monkeypatch.setattr(study, "_fixed_lsed_layout", lambda ax, title: False)
    laid_out = make()
    assert isinstance(laid_out.get_layout_engine(), ConstrainedLayoutEngine)
    assert png(fixed) == png(laid_out)
    monkeypatch.undo()
    assert make(label="Quadrifolium", measure="max_error",
                data=df.assign(max_error=df["lsed_normalized"])).get_layout_engine() is None
    others = [make(data=df.assign(lsed_normalized=df["lsed_normalized"] * 1e-9)),  # 10^-12 ...
              make(label="$x$ rose curve"), make(label="a rose curve with a long name " * 3),
              make(data=df.assign(lsed_normalized=0.0307 + 0.0 * df["lsed_normalized"]))]  # 10^-1 only
    for fig in others:
        assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)


def _three_figures(tmp, parent_pid=None):
    """Three figure jobs; with ``parent_pid`` the one drawn away from that process fails."""
    import os

    def make(k):
        def build():
            if parent_pid is not None and os.getpid() != parent_pid:
                raise RuntimeError("drawing copy fails")
            return F.setpoint_curve_figure(k, 1, 0.15)
        return build

    return [(make(k), tmp / f"fig{k}.png") for k in (1, 2, 3)]


def test_save_figures_draws_the_same_files_two_at_a_time(tmp_path, monkeypatch):
    import os

    from ballplate_cli.analysis.figures import style

    one, two, three = tmp_path / "serial", tmp_path / "forked", tmp_path / "failing"
    monkeypatch.setattr(style, "_can_fork", lambda n: False)
    serial = F.save_figures(_three_figures(one))
    monkeypatch.undo()
    forked_pids = []
    real_fork = os.fork

    def counting_fork():
        pid = real_fork()
        if pid:
            forked_pids.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", counting_fork)
    forked = F.save_figures(_three_figures(two))
    assert len(forked_pids) == (1 if style._can_fork(3) else 0)
    assert [p.name for p in serial] == [p.name for p in forked] == ["fig1.png", "fig2.png", "fig3.png"]
    for a, b in zip(serial, forked):
        assert a.read_bytes() == b.read_bytes()
    # the copy's figure fails there: it is drawn here instead, and no temporary file is left
    failing = F.save_figures(_three_figures(three, parent_pid=os.getpid()))
    for a, b in zip(serial, failing):
        assert a.read_bytes() == b.read_bytes()
    assert sorted(p.name for p in three.iterdir()) == ["fig1.png", "fig2.png", "fig3.png"]


def test_drawing_figures_runs_the_body_first_and_stops_when_it_raises(tmp_path):
    from ballplate_cli.analysis.figures import style

    jobs = _three_figures(tmp_path / "a")
    with F.drawing_figures(jobs) as paths:
        assert not paths[1].exists()  # this process draws its share after the body
    assert all(p.exists() for p in paths)
    jobs = _three_figures(tmp_path / "b")
    with pytest.raises(RuntimeError, match="the body failed"):
        with F.drawing_figures(jobs) as paths:
            raise RuntimeError("the body failed")
    assert not paths[1].exists()  # nothing more is drawn here; the copy was waited for
    if style._can_fork(3):  # the copy's share (the first and the third) was drawn meanwhile
        assert paths[0].exists() and paths[2].exists()
