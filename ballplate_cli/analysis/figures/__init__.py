"""Figures for single runs and LSED studies (thesis Figs 3.5-3.8, 3.12-3.14, 3.26-3.31, 4.1-4.3, A.1-A.4).

Every ``*_figure`` function takes data and returns a :class:`matplotlib.figure.Figure` built on
the Agg backend; :func:`save_figure` writes it as a PNG at 120 dpi, atomically (temporary file in
the target directory, then :func:`os.replace`), and closes it.

Modules: :mod:`.style` (controller styles, titles, saving), :mod:`.run` (time series, ball path,
sliding variables of one run), :mod:`.study` (LSED study figures, rose setpoint panels).
"""

from ballplate_cli.analysis.figures.run import (
    ball_path_figure,
    sliding_figure,
    steady_state_window,
    time_series_figure,
)
from ballplate_cli.analysis.figures.study import (
    _rose_closing_angle,
    lsed_study_figure,
    rose_points,
    setpoint_curve_figure,
)
from ballplate_cli.analysis.figures.style import (
    controller_label,
    controller_styles,
    records_sliding_variables,
    save_figure,
)

__all__ = [
    "controller_label",
    "controller_styles",
    "records_sliding_variables",
    "save_figure",
    "time_series_figure",
    "ball_path_figure",
    "sliding_figure",
    "steady_state_window",
    "lsed_study_figure",
    "setpoint_curve_figure",
    "rose_points",
    "_rose_closing_angle",
]
