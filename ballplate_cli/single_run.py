"""The output folder of one ``ballplate simulate`` run.

``simulate`` owns the files in :data:`OWNED_FILES`: before writing it removes every one of them
that exists in the folder (so a stale ``sliding.png`` of an earlier sliding-mode run, or old
figures after ``--no-figures``, never sit beside new data), then writes the new set. Other files
in the folder are left alone.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

from ballplate_cli.atomic import atomic_write, atomic_write_text
from ballplate_cli.loop.trajectory import Trajectory
from ballplate_cli.provenance import PROVENANCE_FILE, write_provenance

FIGURE_FILES = ("time_series.png", "ball_path.png", "sliding.png")
#: Every file ``simulate`` may write into its folder.
OWNED_FILES = ("trajectory.npz", "trajectory.csv", "trajectory.parquet", "measured.csv",
               "summary.json", "config.resolved.yaml", PROVENANCE_FILE, *FIGURE_FILES)


def clear_owned_files(out_dir: Path) -> list[Path]:
    """Remove the :data:`OWNED_FILES` present in ``out_dir``; the removed paths."""
    removed = []
    for name in OWNED_FILES:
        path = Path(out_dir) / name
        if path.is_file() or path.is_symlink():
            path.unlink()
            removed.append(path)
    return removed


def write_run_outputs(out_dir: Path, resolved: dict, summary: dict, recorded: Trajectory,
                      written: Trajectory, figures: bool = True, exports: Sequence[str] = (),
                      command: list[str] | None = None,
                      measured: dict | None = None) -> list[Path]:
    """Replace the folder's owned files by this run's; the paths written.

    Parameters
    ----------
    out_dir : Path
    resolved : dict
        The resolved config (its ``output.dir`` is the real folder).
    summary : dict
        ``summary.json``.
    recorded : Trajectory
        At the integrator's samples (drawn in the figures).
    written : Trajectory
        What goes into ``trajectory.npz`` and the exports (resampled at ``output.rate``, or
        ``recorded``).
    figures : bool
        Write the PNGs.
    exports : sequence of {'csv', 'parquet'}
        Also write ``trajectory.csv`` / ``trajectory.parquet`` (labelled columns).
    command : list of str or None
        For ``provenance.json`` (``None`` = ``sys.argv``).
    measured : dict or None
        Columns of ``measured.csv`` (``simulate --export-measured``): what the sensors read at
        the controller's samples and the applied torques
        (:func:`ballplate_cli.loop.hardware.measured_record`); ``None`` writes none.
    """
    import yaml

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clear_owned_files(out_dir)
    paths = [written.save(out_dir / "trajectory.npz")]
    for fmt in dict.fromkeys(exports):
        paths.append(written.export(out_dir / f"trajectory.{fmt}", fmt))
    if measured is not None:
        paths.append(write_measured_csv(out_dir / "measured.csv", measured))
    paths.append(atomic_write_text(out_dir / "config.resolved.yaml",
                                   yaml.safe_dump(resolved, sort_keys=False)))
    paths.append(atomic_write_text(out_dir / "summary.json", json.dumps(summary, indent=2)))
    paths.append(write_provenance(out_dir, resolved, command))
    if figures:
        paths += _write_figures(out_dir, recorded)
    return paths


def write_measured_csv(path: Path, columns: dict) -> Path:
    """Write the columns of a measured record (name -> 1-D array) as CSV, atomically."""
    import pandas as pd

    df = pd.DataFrame(columns)
    return atomic_write(path, lambda fh: df.to_csv(fh, index=False), binary=False)


def _write_figures(out_dir: Path, traj: Trajectory) -> list[Path]:
    from ballplate_cli.analysis import figures as F

    jobs = [(lambda: F.time_series_figure(traj), out_dir / "time_series.png"),
            (lambda: F.ball_path_figure(traj), out_dir / "ball_path.png")]
    if F.records_sliding_variables(traj.meta.get("controller", "")):
        jobs.append((lambda: F.sliding_figure(traj), out_dir / "sliding.png"))
    return F.save_figures(jobs)


def summary_lines(summary: dict[str, Any], tau: float | None) -> list[str]:
    """The terminal summary of ``simulate`` (without ``--json``)."""
    m = summary
    ft = "" if m["failure_time"] is None else f" at t = {m['failure_time']:.3f} s"
    lines = [f"{m['name']}: {m['controller']} on the {m['plant']} plant -> {m['status']}{ft}"]
    if m["lsed_normalized"] is None:
        lines.append("  steady-state normalized LSED  n/a (the run is not stable)")
    else:
        lines.append(f"  steady-state normalized LSED  {m['lsed_normalized']:.4e} m  "
                     f"(max error {m['max_error']:.4e} m)")
    lines.append(f"  peak torque {m['peak_torque']:.3f} N m, saturated "
                 f"{100 * m['saturated_fraction']:.1f} % of the time")
    if m.get("torque_rms") is not None:
        tv = m.get("torque_tv_per_s")
        lines.append(f"  torque RMS {m['torque_rms']:.3f} N m (commanded {m['torque_cmd_rms']:.3f} N m), "
                     f"variation {'n/a' if tv is None else f'{tv:.3g}'} N m/s")
    smoothing = f"  smoothing {m['smoothing']}" + (f" (tau = {tau} s)" if "tau" in m else "")
    if "measurement" in m:
        smoothing += f", output measurement {m['measurement']}"
    lines.append(smoothing)
    where = f"; wrote {m['out_dir']}/" if m.get("out_dir") else ""
    lines.append(f"  wall time {m['wall_time']:.3f} s{where}")
    return lines
