"""Figures for single runs and LSED studies (thesis Figs 3.5-3.8, 3.12-3.14, 3.26-3.31, 4.1-4.3, A.1-A.4).

Every ``*_figure`` function takes data and returns a :class:`matplotlib.figure.Figure` built on
the Agg backend; :func:`save_figure` writes it as a PNG at 120 dpi, atomically (temporary file in
the target directory, then :func:`os.replace`).

Modules: :mod:`.style` (controller styles, titles, saving), :mod:`.run` (time series, ball path,
sliding variables of one run), :mod:`.study` (LSED study figures, rose setpoint panels).
"""

from ballplate_cli.lazy_exports import lazy_exports

#: Where each public name lives (imported on first access, PEP 562: drawing one run's figures
#: does not import the study figures' pandas).
_WHERE = {
    "ball_path_figure": "run",
    "sliding_figure": "run",
    "steady_state_window": "run",
    "time_series_figure": "run",
    "_rose_closing_angle": "study",
    "lsed_study_figure": "study",
    "rose_points": "study",
    "setpoint_curve_figure": "study",
    "controller_label": "style",
    "controller_styles": "style",
    "drawing_figures": "style",
    "records_sliding_variables": "style",
    "save_figure": "style",
    "save_figures": "style",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
