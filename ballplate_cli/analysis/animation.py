"""Animation of one run: the plate tilting on its u-joint with the ball on it (thesis Fig 2.1).

:class:`PlateAnimator` draws one frame at any instant of a
:class:`~ballplate_cli.loop.trajectory.Trajectory`: on the left the plate in 3D, rotated by the
u-joint angles beta (about the y axis) and gamma (about the x axis) in the configured axle order,
with the desired curve drawn on it, the ball's trace so far and the ball; on the right a top view
of the plate (to scale) and the two torques as bars against the saturation limit, with a clock.
Signs follow the linear model: beta > 0 lowers the +x edge (the ball rolls towards +x),
gamma > 0 raises the +y edge.

:func:`render_animation` writes every frame to an MP4 (``imageio`` with the ``imageio-ffmpeg``
binary, installed from PyPI) or to a GIF (Pillow only, no extra binaries), ``fps`` frames per
second of video, ``speed`` seconds of simulated time per second of video.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402, F401 (registers 3d)

__all__ = ["PlateAnimator", "load_run", "frame_times", "render_animation", "save_frame",
           "VIDEO_SUFFIXES"]

VIDEO_SUFFIXES = (".mp4", ".gif")
_WIDTH_PX, _HEIGHT_PX = 1280, 640  # multiples of 16 (the H.264 macro block)


def load_run(run: Any):
    """A Trajectory from itself, a ``trajectory.npz`` path or a ``simulate`` output folder."""
    from ballplate_cli.loop.trajectory import Trajectory

    if hasattr(run, "state") and hasattr(run, "t"):
        return run
    path = Path(run)
    if path.is_dir():
        path = path / "trajectory.npz"
    if not path.is_file():
        raise ValueError(f"{run}: no trajectory.npz here (give a `ballplate simulate` output folder)")
    return Trajectory.load(path)


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _interp(t_new: float, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.array([np.interp(t_new, t, values[:, j]) for j in range(values.shape[1])])


class PlateAnimator:
    """Draws frames of one run on a fixed figure (1280 x 640 pixels at ``dpi`` 100).

    Parameters
    ----------
    traj : Trajectory
        The run (``t``, ``state``, ``torque``, ``desired``, ``status``, ``failure_time``, ``meta``
        with ``torque_max``, ``half_width``, ``axle_order``, ``params``).
    dpi : float, optional
        Resolution; 100 gives 1280 x 640 pixels, 50 gives 640 x 320.
    tilt_scale : float, optional
        Factor applied to the drawn angles (1 = true angles; the title says when it is not 1).
    """

    def __init__(self, traj: Any, dpi: float = 100.0, tilt_scale: float = 1.0):
        self.traj = traj
        meta = traj.meta if isinstance(getattr(traj, "meta", None), dict) else {}
        params = meta.get("params") or {}
        self.hw = float(meta.get("half_width") or params.get("half_width") or 0.25)
        self.tmax = float(meta.get("torque_max") or params.get("torque_max") or 1.33)
        self.r_ball = float(params.get("r_b", 0.0195))
        # plate surface above the u-joint centre: the ball's centre is z_b above it (thesis Table 1.1)
        self.h_plate = float(params.get("z_b", 0.122)) - self.r_ball
        self.axle = str(meta.get("axle_order", "beta_outer"))
        self.tilt_scale = float(tilt_scale)
        self.t = np.asarray(traj.t, dtype=float)
        self.state = np.asarray(traj.state, dtype=float)
        self.torque = np.asarray(traj.torque, dtype=float)
        des = np.asarray(getattr(traj, "desired", np.zeros((0, 2))), dtype=float)
        self.desired = des if des.ndim == 2 and des.shape[1] == 2 and len(des) else None
        self.fig = Figure(figsize=(_WIDTH_PX / 100, _HEIGHT_PX / 100), dpi=dpi)
        FigureCanvasAgg(self.fig)
        self._build()
        self._background = None
        # drawn every frame, in this order, over a cached background (blitting)
        self._dynamic = [self.outer_axle, self.inner_axle, self.stem, self.plate, self.des3,
                         self.trace3, self.ball3, self.trace2, self.target2, self.ball2,
                         *self.bars, self.clock]
        for artist in self._dynamic:
            artist.set_animated(True)

    # ---------------------------------------------------------------- layout
    def _build(self) -> None:
        fig, hw = self.fig, self.hw
        gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1.0], height_ratios=[4.2, 1.0],
                              left=0.02, right=0.98, top=0.9, bottom=0.1, wspace=0.12, hspace=0.35)
        ax3 = fig.add_subplot(gs[:, 0], projection="3d")
        ax3.set_xlim(-hw, hw)
        ax3.set_ylim(-hw, hw)
        ax3.set_zlim(-0.12, 0.2)
        ax3.set_box_aspect((1.0, 1.0, 0.64))
        ax3.computed_zorder = False  # draw in the order below: base, post, plate, curves, ball
        ax3.view_init(elev=28, azim=-58)
        ax3.set_xlabel("x [m]", fontsize=8, labelpad=-4)
        ax3.set_ylabel("y [m]", fontsize=8, labelpad=-4)
        ax3.set_zticks([])
        ax3.tick_params(labelsize=7, pad=-2)
        # base, post and u-joint (the post stands still; the joint sits at the origin)
        ax3.plot([-0.06, 0.06, 0.06, -0.06, -0.06], [-0.06, -0.06, 0.06, 0.06, -0.06],
                 [-0.12] * 5, color="0.5", lw=1, zorder=1)
        ax3.plot([0, 0], [0, 0], [-0.12, -0.01], color="0.35", lw=5, solid_capstyle="butt",
                 zorder=2)
        (self.outer_axle,) = ax3.plot([], [], [], color="0.15", lw=3, zorder=3)
        (self.inner_axle,) = ax3.plot([], [], [], color="0.45", lw=3, zorder=3)
        (self.stem,) = ax3.plot([], [], [], color="0.45", lw=3, zorder=3)
        self.plate = Poly3DCollection([np.zeros((4, 3))], facecolor=(0.72, 0.8, 0.9, 0.8),
                                      edgecolor="0.25", lw=1.2, zorder=4)
        ax3.add_collection3d(self.plate)
        (self.des3,) = ax3.plot([], [], [], color="tab:red", lw=1.0, ls="--", zorder=5)
        (self.trace3,) = ax3.plot([], [], [], color="tab:blue", lw=1.2, zorder=6)
        (self.ball3,) = ax3.plot([], [], [], "o", color="0.1", ms=11, mec="k", zorder=7)
        self.ax3 = ax3
        scale = "" if self.tilt_scale == 1.0 else f" (angles x{self.tilt_scale:g})"
        ax3.set_title("plate on its u-joint" + scale, fontsize=10)

        top = fig.add_subplot(gs[0, 1])
        top.plot([-hw, hw, hw, -hw, -hw], [-hw, -hw, hw, hw, -hw], color="0.3", lw=1.5)
        if self.desired is not None:
            top.plot(self.desired[:, 0], self.desired[:, 1], color="tab:red", lw=1.0, ls="--",
                     label="desired path")
        (self.trace2,) = top.plot([], [], color="tab:blue", lw=1.1, label="ball trace")
        (self.target2,) = top.plot([], [], "x", color="tab:red", ms=7, mew=1.8,
                                   label="desired now")
        from matplotlib.patches import Circle

        self.ball2 = Circle((0, 0), self.r_ball, facecolor="0.15", edgecolor="k", zorder=5,
                            label="ball (to scale)")
        top.add_patch(self.ball2)
        top.set_aspect("equal")
        pad = 0.04 * hw
        top.set_xlim(-hw - pad, hw + pad)
        top.set_ylim(-hw - pad, hw + pad)
        top.set_title("top view", fontsize=10)
        top.tick_params(labelsize=7)
        top.grid(True, alpha=0.3)
        top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)

        bars = fig.add_subplot(gs[1, 1])
        self.bars = bars.barh([1, 0], [0.0, 0.0], height=0.6, color="tab:blue")
        for sgn in (-1, 1):
            bars.axvline(sgn * self.tmax, color="k", ls="--", lw=1.0)
        bars.axvline(0.0, color="0.5", lw=0.6)
        bars.set_yticks([1, 0], [r"$T_\beta$", r"$T_\gamma$"])
        bars.set_xlim(-1.15 * self.tmax, 1.15 * self.tmax)
        bars.set_ylim(-0.6, 1.6)
        bars.set_xlabel(f"torque [N m]   (dashed: limit +-{self.tmax:g} N m)", fontsize=8)
        bars.tick_params(labelsize=7)
        self.clock = fig.text(0.02, 0.955, "", fontsize=12, family="monospace", va="center")
        self.info = fig.text(0.98, 0.955, self._info_text(), fontsize=9, ha="right", va="center")

    def _info_text(self) -> str:
        from ballplate_cli.analysis.figures.style import _controller_text, _setpoint_text

        meta = self.traj.meta if isinstance(getattr(self.traj, "meta", None), dict) else {}
        return f"{_controller_text(meta)} | {_setpoint_text(meta.get('setpoint'))}"

    # ---------------------------------------------------------------- one frame
    def rotation(self, beta: float, gamma: float) -> tuple[np.ndarray, np.ndarray]:
        """(outer, full) rotation matrices plate -> world for the u-joint angles [rad]."""
        rb, rg = _rot_y(self.tilt_scale * beta), _rot_x(self.tilt_scale * gamma)
        if self.axle == "gamma_outer":
            return rg, rg @ rb
        return rb, rb @ rg

    def update(self, t_now: float) -> None:
        """Move every artist to the instant ``t_now`` [s] (clamped to the run)."""
        t_now = float(min(max(t_now, self.t[0]), self.t[-1]))
        s = _interp(t_now, self.t, self.state)
        u = _interp(t_now, self.t, self.torque)
        outer, R = self.rotation(s[2], s[6])
        hw, h = self.hw, self.h_plate
        corners = np.array([[-hw, -hw, h], [hw, -hw, h], [hw, hw, h], [-hw, hw, h]])
        self.plate.set_verts([corners @ R.T])
        ax_o = np.array([[0.0, -0.06, 0.0], [0.0, 0.06, 0.0]])
        ax_i = np.array([[-0.06, 0.0, 0.0], [0.06, 0.0, 0.0]])
        if self.axle == "gamma_outer":
            ax_o, ax_i = ax_i, ax_o
        self._set3(self.outer_axle, ax_o @ outer.T)
        self._set3(self.inner_axle, ax_i @ R.T)
        self._set3(self.stem, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, h]]) @ R.T)
        if self.desired is not None:
            d = np.column_stack([self.desired, np.full(len(self.desired), h + 0.001)])
            self._set3(self.des3, d @ R.T)
        k = int(np.searchsorted(self.t, t_now, side="right"))
        path = np.vstack([self.state[:k][:, [0, 4]], s[[0, 4]]])
        p3 = np.column_stack([path, np.full(len(path), h + 0.002)]) @ R.T
        self._set3(self.trace3, p3)
        self._set3(self.ball3, (np.array([[s[0], s[4], h + self.r_ball]]) @ R.T))
        self.trace2.set_data(path[:, 0], path[:, 1])
        self.ball2.center = (s[0], s[4])
        if self.desired is not None:
            dnow = _interp(t_now, self.t, self.desired)
            self.target2.set_data([dnow[0]], [dnow[1]])
        for bar, val in zip(self.bars, u):
            bar.set_width(val)
            bar.set_color("tab:red" if abs(val) >= self.tmax * (1 - 1e-6) else "tab:blue")
        status = getattr(self.traj, "status", "stable")
        ft = getattr(self.traj, "failure_time", None)
        text = f"t = {t_now:5.2f} s / {self.t[-1]:.2f} s"
        if status != "stable" and ft is not None and t_now >= float(ft) - 1e-9:
            text += f"   {status} at {float(ft):.3g} s"
        self.clock.set_text(text)
        self.clock.set_color("red" if status != "stable" and ft is not None
                             and t_now >= float(ft) - 1e-9 else "black")

    @staticmethod
    def _set3(line, pts: np.ndarray) -> None:
        line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])

    def draw(self, t_now: float) -> np.ndarray:
        """The frame at ``t_now`` as an RGB array (height, width, 3) of uint8.

        The static parts (axes, ticks, legend, the desired path of the top view) are rendered
        once and restored for every frame; only the moving artists are drawn again.
        """
        canvas = self.fig.canvas
        if self._background is None:
            canvas.draw()  # also fixes the 3-D projection, which never changes (fixed view)
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        self.update(t_now)
        canvas.restore_region(self._background)
        self.plate.do_3d_projection()
        for artist in self._dynamic:
            if artist is self.clock:
                self.fig.draw_artist(artist)
            else:
                artist.axes.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def frame_times(traj: Any, fps: float = 30.0, speed: float = 1.0) -> np.ndarray:
    """Simulated instants of the frames [s]: every ``speed / fps`` s from the start, the end last."""
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be > 0, got {fps!r}")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"--speed must be > 0, got {speed!r}")
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    n = int(math.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    times = t0 + np.arange(n) * (speed / fps)
    if times[-1] < t1 - 1e-9:
        times = np.append(times, t1)
    return times


def save_frame(run: Any, t_now: float, out: str | os.PathLike, dpi: float = 100.0) -> Path:
    """Write the frame at ``t_now`` [s] of a run as a PNG; return its path."""
    from PIL import Image

    anim = PlateAnimator(load_run(run), dpi=dpi)
    out = Path(out)
    Image.fromarray(anim.draw(t_now)).save(out)
    return out


def render_animation(run: Any, out: str | os.PathLike, fps: float = 30.0, speed: float = 1.0,
                     progress: bool | None = None, max_frames: int | None = None,
                     tilt_scale: float = 1.0) -> Path:
    """Render a run to ``out`` (``.mp4`` or ``.gif``); return the path.

    Parameters
    ----------
    run : Trajectory, str or Path
        A trajectory, its ``trajectory.npz`` or a ``simulate`` output folder.
    out : str or Path
        Output file; ``.mp4`` (H.264 through imageio-ffmpeg, 1280 x 640) or ``.gif`` (Pillow,
        640 x 320).
    fps : float, optional
        Frames per second of the video.
    speed : float, optional
        Simulated seconds per second of video (2 = twice as fast as real time).
    progress : bool, optional
        Show a progress bar (rich) on stderr; None: when there are more than 60 frames.
    max_frames : int, optional
        Stop after this many frames (for previews and tests).
    tilt_scale : float, optional
        Exaggeration of the drawn plate angles (1 = true).
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"--out: unknown video type {out.suffix or '(none)'!r} for {out}; "
                         f"allowed: {', '.join(VIDEO_SUFFIXES)}")
    traj = load_run(run)
    times = frame_times(traj, fps, speed)
    if max_frames is not None:
        times = times[: max(1, int(max_frames))]
    anim = PlateAnimator(traj, dpi=100.0 if suffix == ".mp4" else 50.0, tilt_scale=tilt_scale)
    out.parent.mkdir(parents=True, exist_ok=True)
    show = len(times) > 60 if progress is None else progress
    tmp = out.with_name(f".{out.stem}.tmp{os.getpid()}{suffix}")
    try:
        if suffix == ".mp4":
            _write_mp4(anim, times, tmp, fps, show)
        else:
            _write_gif(anim, times, tmp, fps, show)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _frames(anim: PlateAnimator, times: np.ndarray, show: bool):
    if not show:
        for t in times:
            yield anim.draw(t)
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    cols = (TextColumn("rendering"), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
            TimeRemainingColumn())
    with Progress(*cols, transient=True) as bar:
        task = bar.add_task("frames", total=len(times))
        for t in times:
            yield anim.draw(t)
            bar.advance(task)


def _write_mp4(anim: PlateAnimator, times: np.ndarray, path: Path, fps: float, show: bool) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(str(path), format="FFMPEG", mode="I", fps=fps, codec="libx264",
                            quality=7, pixelformat="yuv420p", macro_block_size=16) as w:
        for frame in _frames(anim, times, show):
            w.append_data(frame)


def _write_gif(anim: PlateAnimator, times: np.ndarray, path: Path, fps: float, show: bool) -> None:
    from PIL import Image

    frames = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
              for f in _frames(anim, times, show)]
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:],
                   duration=max(20, int(round(1000.0 / fps))), loop=0, optimize=False)
