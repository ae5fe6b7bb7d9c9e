"""Shared look of every figure: controller styles, titles, failure marks, PNG saving.

Figures are :class:`matplotlib.figure.Figure` objects on the Agg backend (no display is ever
needed); :func:`save_figure` writes one as a PNG at 120 dpi atomically.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from ballplate_cli.atomic import atomic_write  # noqa: E402

#: Colours and markers of the controllers that declare none in their registry entry, taken by
#: the controller's place in the figure.
_EXTRA_STYLES = [("tab:orange", "D"), ("tab:brown", "v"), ("tab:pink", "P"), ("tab:olive", "*")]
_UNSTABLE_COLOR = "red"
_DPI = 120


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def controller_label(kind: str) -> str:
    """Human-readable name of a controller kind: its registry entry's label (the kind itself
    when it has none or is unknown)."""
    from ballplate_cli.control import registry

    return registry.label(str(kind))


def controller_styles() -> dict[str, dict[str, str]]:
    """Colour, marker and display name of each registered controller that declares its own
    (fixed, so every study looks the same), in registration order."""
    from ballplate_cli.control import registry

    return {e.kind: {"color": e.color, "marker": e.marker, "label": e.display_label}
            for e in registry.entries() if e.has_style}


def controller_short(kind: str) -> str:
    """A controller's name in tight spaces: its entry's ``short`` (the kind itself otherwise)."""
    from ballplate_cli.control import registry

    entry = registry.find(str(kind))
    return entry.short if entry is not None and entry.short else str(kind)


def torque_split_names(kind: str) -> tuple[str, str]:
    """Names of a controller's two torque parts (its entry's ``torque_split``)."""
    from ballplate_cli.control import registry

    entry = registry.find(str(kind))
    return entry.torque_split if entry is not None else ("feed-forward", "feedback")


def records_sliding_variables(kind: str) -> bool:
    """Whether a controller's runs get the sliding-variable figure (its entry says so)."""
    from ballplate_cli.control import registry

    entry = registry.find(str(kind))
    return entry is not None and entry.sliding_variables


def _style(kind: str, index: int) -> dict[str, str]:
    styles = controller_styles()
    if kind in styles:
        return styles[kind]
    color, marker = _EXTRA_STYLES[index % len(_EXTRA_STYLES)]
    return {"color": color, "marker": marker, "label": controller_label(kind)}


def set_title(ax: Any, text: str, **kwargs: Any) -> Any:
    """``ax.set_title(text, **kwargs)`` at the top edge of the axes (``y = 1``), where matplotlib
    puts it when nothing is drawn above the axes, as in the figures that use this.

    A fixed place skips matplotlib's automatic one, which measures every tick label of the
    axes to find out whether one is in the way: a fifth of the drawing time of a study figure.
    """
    return ax.set_title(text, y=1.0, **kwargs)


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG (dpi 120) to ``path`` atomically; return the path.

    The figure needs no closing: figures here are made with ``Figure()``, not pyplot, so no
    registry holds them and the garbage collector frees one once its caller drops it.
    ``fig.clf()`` is not called either: clearing rebuilds every axis's ticks before throwing
    them away, a fifth of the time of saving the ten-panel time-series figure.
    """
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=_DPI))


def save_figures(jobs: Sequence[tuple[Callable[[], Figure], str | os.PathLike]]) -> list[Path]:
    """Build and save several figures: for each ``(make, path)``, ``save_figure(make(), path)``,
    two at a time where the machine can (:func:`drawing_figures`). Returns the paths, in the
    order of ``jobs``."""
    with drawing_figures(jobs) as paths:
        pass
    return paths


@contextlib.contextmanager
def drawing_figures(jobs: Sequence[tuple[Callable[[], Figure], str | os.PathLike]]
                    ) -> Iterator[list[Path]]:
    """Draw and save the figures ``jobs`` (``(make, path)``: ``save_figure(make(), path)``)
    while the body of the ``with`` runs; every file is written when the block is left.

    Drawing a figure is pure Python (threads would take turns), and a fresh process would spend
    longer importing matplotlib than drawing. So with two figures or more, on a POSIX machine
    with a second core, a forked copy of this process draws half of them (the larger half,
    every other one from the first) from the start of the block, while this process runs the
    body and then draws the rest; then it waits for the copy. The body must not read the
    figure files. The copy only writes its PNG files (atomically, as :func:`save_figure`
    does), ignores Ctrl-C (this process handles it, and waits for the copy to finish what it
    began) and leaves with ``os._exit``, without running this process's exit handlers. A figure
    the copy did not draw (it failed, or cannot be forked) is drawn here, so the files are the
    same either way. Without a fork every figure is drawn here, after the body. When the body
    raises, the copy is waited for and nothing more is drawn.
    """
    jobs = [(make, Path(path)) for make, path in jobs]
    pid = _fork_drawing(jobs[0::2]) if _can_fork(len(jobs)) else None
    theirs, ours = (jobs[0::2], jobs[1::2]) if pid is not None else ([], jobs)
    try:
        yield [path for _, path in jobs]
        for make, path in ours:
            save_figure(make(), path)
    finally:
        ok = pid is None or _reaped(pid)
    if theirs and not ok:  # the copy failed: draw its figures here (raising what they raise)
        for make, path in theirs:
            save_figure(make(), path)


def _can_fork(n_jobs: int) -> bool:
    import threading

    if n_jobs < 2 or not hasattr(os, "fork") or threading.current_thread() is not threading.main_thread():
        return False
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores > 1


def _fork_drawing(jobs: list[tuple[Callable[[], Figure], Path]]) -> int | None:
    """Fork a copy that draws ``jobs`` and exits (0: all written); its pid, None if no fork."""
    import signal

    try:
        pid = os.fork()
    except OSError:  # no process to spare: draw everything here
        return None
    if pid:
        return pid
    code = 1
    try:  # the copy: nothing of this process's other work may run here
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for make, path in jobs:
            save_figure(make(), path)
        code = 0
    finally:
        os._exit(code)


def _reaped(pid: int) -> bool:
    """Wait for the drawing copy; True if it wrote everything."""
    try:
        _, status = os.waitpid(pid, 0)
    except ChildProcessError:  # reaped elsewhere: its figures are drawn again here
        return False
    return os.waitstatus_to_exitcode(status) == 0


def _new_figure(figsize: tuple[float, float], constrained: bool = True) -> Figure:
    """A figure with an Agg canvas; laid out by matplotlib's constrained layout unless
    ``constrained`` is False (the caller places its axes)."""
    fig = Figure(figsize=figsize, layout="constrained" if constrained else None)
    # Attach an Agg canvas so the figure can be drawn and saved without pyplot.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    return fig


def _meta(traj: Any) -> dict:
    meta = getattr(traj, "meta", None)
    return meta if isinstance(meta, dict) else {}


def _find_key(obj: Any, key: str) -> Any:
    """First value stored under ``key`` anywhere in a nested dict (depth-first), else None."""
    if isinstance(obj, dict):
        if key in obj and obj[key] is not None:
            return obj[key]
        for v in obj.values():
            found = _find_key(v, key)
            if found is not None:
                return found
    return None


def _fmt_num(v: Any) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isfinite(f) and f == int(f):
        return str(int(f))
    return f"{f:g}"


def _setpoint_text(sp: Any) -> str:
    if not isinstance(sp, dict):
        return str(sp) if sp is not None else "setpoint ?"
    kind = sp.get("kind", "?")
    parts = [str(kind)]
    if kind == "rose":
        if sp.get("n") is not None and sp.get("d") is not None:
            parts.append(f"n={_fmt_num(sp['n'])} d={_fmt_num(sp['d'])}")
        if sp.get("r") is not None:
            parts.append(f"r={_fmt_num(sp['r'])} m")
        if sp.get("period") is not None:
            parts.append(f"T_r={_fmt_num(sp['period'])} s")
    else:
        for k, v in sp.items():
            if k != "kind" and not isinstance(v, (dict, list)) and v is not None:
                parts.append(f"{k}={_fmt_num(v)}")
    return ", ".join(parts)


def _controller_text(meta: dict) -> str:
    c = meta.get("controller", "?")
    if isinstance(c, dict):
        c = c.get("kind", "?")
    return controller_label(str(c))


def _controller_kind(meta: dict) -> str:
    c = meta.get("controller", "")
    return str(c.get("kind", "") if isinstance(c, dict) else c)


def _robust_ylim(ax, values: np.ndarray) -> None:
    """Keep a short spike (e.g. at the failure instant) from flattening the rest of a panel."""
    v = np.abs(values[np.isfinite(values)])
    if v.size < 10:
        return
    q = float(np.percentile(v, 99.0))
    if q > 0 and v.max() > 4.0 * q:
        ax.set_ylim(-1.3 * q, 1.3 * q)
        ax.text(0.01, 0.03, f"clipped: peak |value| {v.max():.3g}", transform=ax.transAxes,
                fontsize=7, color="0.3", ha="left", va="bottom")


def _plant_text(meta: dict) -> str:
    p = meta.get("plant", "?")
    if isinstance(p, dict):
        p = p.get("model", "?")
    return f"{p} plant"


def _title(traj: Any, what: str) -> str:
    meta = _meta(traj)
    status = getattr(traj, "status", "?")
    line1 = f"{what}: {_controller_text(meta)}, {_plant_text(meta)}"
    line2 = f"{_setpoint_text(meta.get('setpoint'))} | status: {status}"
    if status != "stable" and getattr(traj, "failure_time", None) is not None:
        line2 += f" at t = {float(traj.failure_time):.3g} s"
    return line1 + "\n" + line2


def _mark_failure(ax, traj: Any, note: bool = False) -> None:
    status = getattr(traj, "status", "stable")
    ft = getattr(traj, "failure_time", None)
    if status == "stable" or ft is None or not np.isfinite(ft):
        return
    ax.axvline(float(ft), color=_UNSTABLE_COLOR, lw=1.2, ls=":", zorder=5)
    if note:
        ax.text(
            float(ft), 0.03, f" {status} at {float(ft):.3g} s", color=_UNSTABLE_COLOR,
            transform=blended_transform_factory(ax.transData, ax.transAxes),
            ha="left", va="bottom", fontsize=8,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1.0},
        )


# --------------------------------------------------------------------------------------------
