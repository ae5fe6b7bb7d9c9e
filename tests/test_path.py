"""Drawn setpoints (setpoints.path): a sampled rose reproduces the rose's run; bad paths are refused."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.model.plant import axis_matrices
from ballplate_cli.runner import run_scenario
from ballplate_cli.setpoints.path import (
    MAX_FILE_BYTES,
    check_path,
    path_setpoint,
    path_setpoint_from_csv,
)
from ballplate_cli.setpoints.setpoint import AxisFilters, build_setpoint, rose_curve
from ballplate_cli.study.curves import ROSE_NAMES

ROOT = Path(__file__).resolve().parent.parent
PATHS = ROOT / "configs" / "paths"


def _with_desired(scn, desired):
    """The scenario with another desired curve, built like make_scenario builds the rose's."""
    A1, B1, A2, B2 = axis_matrices(scn.params, scn.axle_order)
    filters = (AxisFilters.from_axis(A1, B1), AxisFilters.from_axis(A2, B2))
    scn.setpoint = build_setpoint(desired, filters, scn.meta["smoothing"], scn.meta["tau"], scn.x0)
    return scn


def _quadrifolium_csv(tmp_path, num=240, period=6.0, with_t=True):
    x, y = rose_curve(2, 1, 0.15, period)
    t = np.arange(num) * (period / num)
    lines = ["x,y,t" if with_t else "x,y"]
    for ti, xi, yi in zip(t, x(t), y(t)):
        lines.append(f"{xi:.9f},{yi:.9f},{ti:.9f}" if with_t else f"{xi:.9f},{yi:.9f}")
    f = tmp_path / "quadrifolium.csv"
    f.write_text("\n".join(lines) + "\n")
    return f


def test_sampled_quadrifolium_recovers_the_rose_series(tmp_path):
    fit = path_setpoint_from_csv(_quadrifolium_csv(tmp_path), 6.0)
    x, y = rose_curve(2, 1, 0.15, 6.0)
    t = np.linspace(0, 12, 997)
    assert fit.max_fit_error < 5e-4
    np.testing.assert_allclose(fit.x(t), x(t), atol=2e-4)
    np.testing.assert_allclose(fit.y(t), y(t), atol=2e-4)
    # the frequencies are harmonics of 2 pi / T, the rose's 1 and 3 dominate
    w = 2 * math.pi / 6.0
    big = np.abs(fit.x.s[np.abs(fit.x.c) > 1e-3] / (1j * w)).round().astype(int)
    assert set(big) == {1, 3}


@pytest.mark.parametrize("kind", ["feedforward", "integral"])
def test_sampled_quadrifolium_gives_the_rose_lsed(tmp_path, kind):
    fit = path_setpoint_from_csv(_quadrifolium_csv(tmp_path), 6.0)
    _, rose = run_scenario(make_scenario(kind=kind, period=6.0))
    _, drawn = run_scenario(_with_desired(make_scenario(kind=kind, period=6.0), fit.desired))
    assert drawn["status"] == rose["status"] == "stable"
    assert drawn["lsed_normalized"] == pytest.approx(rose["lsed_normalized"], rel=0.01)


@pytest.mark.parametrize("name", ["rounded_square", "figure_eight"])
def test_shipped_paths_are_tracked_by_feedforward(name):
    fit = path_setpoint_from_csv(PATHS / f"{name}.csv", 8.0)
    assert 3 <= fit.harmonics <= 30 and fit.max_fit_error <= 5e-4
    _, m = run_scenario(_with_desired(make_scenario(kind="feedforward", period=8.0), fit.desired))
    assert m["status"] == "stable" and m["lsed_normalized"] < 5e-3


def test_constant_speed_without_t(tmp_path):
    th = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    fit = path_setpoint(0.1 * np.cos(th), 0.1 * np.sin(th), 4.0)  # a circle: speed constant anyway
    t = np.linspace(0, 4, 200)
    np.testing.assert_allclose(fit.x(t), 0.1 * np.cos(2 * np.pi * t / 4), atol=1e-4)
    assert fit.harmonics == 1


def _circle(n=40, r=0.1):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return r * np.cos(th), r * np.sin(th)


def test_bad_paths_are_refused_with_a_reason(tmp_path):
    x, y = _circle()
    with pytest.raises(ValueError, match="at least 8 distinct points, got 5"):
        path_setpoint(x[:5] * 0 + np.arange(5) * 1e-3, y[:5], 5.0)
    with pytest.raises(ValueError, match="open"):
        path_setpoint(x[:25], y[:25], 5.0)  # a bit over half a circle
    with pytest.raises(ValueError, match=r"point 1 \(0.3, 0\) m is off the plate"):
        path_setpoint(3 * x, 3 * y, 5.0)
    out = np.linspace(0, 0.1, 10)
    with pytest.raises(ValueError, match="overlaps itself"):  # out along a line and back
        path_setpoint(np.concatenate([out, out[-2:0:-1]]), np.zeros(18), 5.0)
    with pytest.raises(ValueError, match="within one period"):
        path_setpoint(x, y, 5.0, t=np.linspace(0, 6, 40))
    with pytest.raises(ValueError, match=r"column t spans 2 s of the 5 s period, so the path "
                                         r"would take 3 s .* setpoint.period to about 2.05"):
        path_setpoint(x, y, 5.0, t=np.linspace(0, 2, 40))
    path_setpoint(x, y, 5.0, t=np.linspace(0, 4.6, 40))  # closing step 0.4 s = 3.4 x 0.118 s
    with pytest.raises(ValueError, match="strictly increasing"):
        path_setpoint(x, y, 5.0, t=np.r_[np.linspace(0, 4, 39), 1.0])
    with pytest.raises(ValueError, match="period must be > 0"):
        path_setpoint(x, y, 0.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match=r"bad.csv: missing column\(s\) x, y"):
        path_setpoint_from_csv(bad, 5.0)
    with pytest.raises(ValueError, match="not found"):
        path_setpoint_from_csv(tmp_path / "none.csv", 5.0)


def test_figure_eight_crossing_is_allowed_and_repeated_end_point_dropped():
    th = np.linspace(0, 2 * np.pi, 81)  # last point repeats the first
    fit = path_setpoint(0.15 * np.sin(th), 0.15 * np.sin(th) * np.cos(th), 6.0)
    assert fit.max_fit_error < 5e-4


def _rose_points(n, d, num, r=0.15):
    x, y = rose_curve(n, d, r, 1.0)
    t = np.arange(num) / num
    return x(t), y(t)


@pytest.mark.parametrize("num", [600, 5000])
@pytest.mark.parametrize("nd", sorted(ROSE_NAMES), ids=lambda nd: f"n{nd[0]}d{nd[1]}")
def test_rose_curves_that_touch_themselves_are_accepted(nd, num):
    # the quadrifolium and the Duerer folium pass through the centre twice along one line: two
    # petals touch there (a point, not a stretch), which the fit follows like any crossing
    p, _ = check_path(*_rose_points(*nd, num))
    assert len(p) == num


def test_quadrifolium_csv_of_600_samples_is_fitted(tmp_path):
    fit = path_setpoint_from_csv(_quadrifolium_csv(tmp_path, num=600), 6.0)
    x, _ = rose_curve(2, 1, 0.15, 6.0)
    t = np.linspace(0, 6, 401)
    assert fit.max_fit_error < 5e-4
    np.testing.assert_allclose(fit.x(t), x(t), atol=2e-4)


def test_retraced_stretches_are_refused_however_they_are_sampled():
    # a circle of 0.1 m traced twice: the second pass sampled at other points
    th = np.r_[np.linspace(0, 2 * np.pi, 200, endpoint=False),
               2 * np.pi + 0.01 + np.linspace(0, 2 * np.pi, 230, endpoint=False)]
    with pytest.raises(ValueError, match=r"overlaps itself for 0.6\d+ m"):
        check_path(0.1 * np.cos(th), 0.1 * np.sin(th))
    # a dense circle with a 3 cm radial stroke out and back at angle 0
    th = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    stroke = 0.1 + np.linspace(0, 0.03, 31)
    x = np.r_[stroke, stroke[-2:0:-1], 0.1 * np.cos(th)]
    y = np.r_[np.zeros(60), 0.1 * np.sin(th)]
    with pytest.raises(ValueError, match=r"overlaps itself for 0.03 m \(points 1 to 31 run along "
                                         r"points 31 to 61\); .* not retrace more than 0.0\d+ m"):
        check_path(x, y)
    # an arc of the dense circle run back over, the return sampled half-way between the points
    back = th[500:0:-1] + 0.5 * (th[1] - th[0])
    tt = np.r_[th[:501], back[1:]]
    xa, ya = 0.1 * np.cos(tt), 0.1 * np.sin(tt)
    xa = np.r_[xa, np.linspace(xa[-1], 0.1, 4)[1:-1]]  # close the gap to the first point
    ya = np.r_[ya, np.linspace(ya[-1], 0.0, 4)[1:-1]]
    with pytest.raises(ValueError, match="overlaps itself for 0.15"):
        check_path(xa, ya)


def test_a_stroke_shorter_than_the_allowance_is_accepted():
    # 2 mm out and back on a circle of 2000 points: shorter than 2 % of 0.63 m
    th = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    stroke = 0.1 + np.linspace(0, 0.002, 5)
    check_path(np.r_[stroke, stroke[-2:0:-1], 0.1 * np.cos(th)],
               np.r_[np.zeros(8), 0.1 * np.sin(th)])


def test_a_path_of_200k_points_is_checked_in_bounded_time():
    # the check is O(n log n): about 2 s here, where a pairwise check of all segments takes
    # about 15 minutes
    code = ("import numpy as np\n"
            "from ballplate_cli.setpoints.path import check_path\n"
            "from ballplate_cli.setpoints.setpoint import rose_curve\n"
            "x, y = rose_curve(2, 1, 0.15, 1.0)\n"
            "t = np.arange(200_000) / 200_000\n"
            "print(len(check_path(x(t), y(t))[0]))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=90,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["200000"]


def test_path_file_over_the_limit_or_not_regular_is_refused_before_reading(tmp_path):
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:  # sparse: the size without the disk space
        fh.write(b"x,y\n")
        fh.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(ValueError, match=r"big.csv: the path file has 10.0 MB, more than the 10 MB "
                                         r"allowed"):
        path_setpoint_from_csv(big, 6.0)
    with pytest.raises(ValueError, match="not a regular file"):
        path_setpoint_from_csv(tmp_path, 6.0)


def test_cli_refuses_an_over_large_path_file_in_one_line(tmp_path):
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:
        fh.write(b"x,y\n")
        fh.truncate(56_000_000)
    cfg = tmp_path / "drawn.yaml"
    cfg.write_text(f"setpoint: {{kind: path, file: {big}, period: 6.0}}\n")
    p = subprocess.run([sys.executable, "-m", "ballplate_cli.cli", "simulate", str(cfg), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert "setpoint.file" in p.stderr and "56.0 MB, more than the 10 MB allowed" in p.stderr
    assert not (tmp_path / "out").exists()
