"""Bode plot of the per-axis linear loop (``ballplate model --bode``).

Left: the ball-to-angle dynamics (3.49), G(s) = Theta_s / P_s, whose poles are the homogeneous
roots +-sqrt(-gamma0/kappa). Right: the closed loop P / P_s of every linear-gain controller
(the registered ones that declare it: integral (3.4), feed forward (3.33), feed forward off
(3.3.3)) on the linear plant (1.21)-(1.24), with the configured gains. The desired curve's frequencies (both axes) are marked as vertical
lines. Axis 1 (x, beta) is drawn; axis 2 (y, gamma) has the same magnitude and phase for the
symmetric plant of Table 1.1 (a test checks it).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ballplate_cli.analysis.figures import controller_label
from ballplate_cli.control.frequency import ball_to_angle_response, closed_loop_response
from ballplate_cli.setpoints.setpoint import AxisFilters

#: Frequency grid of the plot [rad/s].
W_MIN, W_MAX, N_POINTS = 1e-2, 1e3, 800


def bode_figure(A1: np.ndarray, B1: np.ndarray, gains: dict[str, np.ndarray],
                setpoint_w: np.ndarray, title: str = "") -> Figure:
    """The Bode figure (module docstring).

    Parameters
    ----------
    A1, B1 : (4, 4), (4,)
        Axis 1's linear model.
    gains : dict
        Controller kind -> gain row K1 (5,) of each closed loop to draw (its response from
        :func:`~ballplate_cli.control.frequency.closed_loop_response`), or -> (response, K1)
        with ``response(A, B, K, w)`` the controller's own (its entry's ``gain_rows``).
    setpoint_w : array
        Setpoint angular frequencies to mark [rad/s].
    title : str
        Figure title (the setpoint, the plant).
    """
    w = np.logspace(np.log10(W_MIN), np.log10(W_MAX), N_POINTS)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(11.0, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(2, 2, sharex=True)
    G = ball_to_angle_response(AxisFilters.from_axis(A1, B1), w)
    _draw(ax[0, 0], ax[1, 0], w, G, "G(s) = beta_s / x_s  (3.49)", "C0")
    ax[0, 0].set_title("Ball-to-angle dynamics (3.49)")
    ax[0, 0].set_ylabel("|G| [dB re 1 rad/m]")
    for i, (kind, spec) in enumerate(gains.items()):
        if isinstance(spec, tuple):
            response, K = spec
            H = response(A1, B1, K, w)
        else:
            H = closed_loop_response(kind, A1, B1, spec, w)
        _draw(ax[0, 1], ax[1, 1], w, H, controller_label(kind), f"C{i + 1}")
    ax[0, 1].set_title("Closed loop x / x_s, linear plant")
    ax[0, 1].set_ylabel("|x / x_s| [dB]")
    for a in ax.flat:
        for j, ws in enumerate(setpoint_w):
            a.axvline(ws, color="0.4", lw=0.8, ls=":",
                      label="setpoint frequency" if j == 0 else None)
        a.grid(True, which="both", alpha=0.3)
    for a in ax[1]:
        a.set_xlabel("angular frequency [rad/s]")
        a.set_ylabel("phase [deg]")
    for a in ax[0]:
        a.legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    return fig


def _draw(ax_mag, ax_phase, w, H, label, color) -> None:
    ax_mag.semilogx(w, 20 * np.log10(np.abs(H)), color=color, label=label)
    ax_phase.semilogx(w, np.degrees(np.unwrap(np.angle(H))), color=color, label=label)

