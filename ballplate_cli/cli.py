"""``ballplate`` command line: a thin Typer layer over the library.

Every user error (bad YAML, unknown names, impossible values, bad sweep specs, bad options) is
reported as one line naming the option or the file and field, with exit status 2 and no
traceback; nothing is written before the inputs have been validated. Exit statuses are listed
in :mod:`ballplate_cli.errors` (0 ok, 1 internal error with a log file, 2 usage, 3
``simulate --strict`` on an unstable run, 130 interrupted, 143 terminated by SIGTERM).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import List, Optional

import typer
from typer.core import TyperGroup

from ballplate_cli import errors
from ballplate_cli.errors import (
    EXIT_INTERRUPTED,
    EXIT_UNSTABLE,
    INTERRUPTED,
    UsageFailure,
    run_guarded,
)
from ballplate_cli.sweep_engine import BACKENDS
from ballplate_cli.warmup import warm_up


class OneLineErrorGroup(TyperGroup):
    """The command group: option-parsing errors become one line ``error: ...`` (exit 2)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        from typer import _click

        errors.reset_interrupt_reported()
        restore = errors.terminate_like_interrupt()  # SIGTERM stops cleanly, like Ctrl-C
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) else 0
        except _click.exceptions.NoArgsIsHelpError as exc:
            typer.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
            code = 0
        except _click.exceptions.ClickException as exc:
            typer.echo(f"error: {' '.join(exc.format_message().split())}", err=True)
            code = exc.exit_code
        except typer.Abort as exc:
            code = errors.interrupt_status(exc.__cause__ or exc.__context__)
        finally:
            restore()
        if code in (EXIT_INTERRUPTED, errors.EXIT_TERMINATED) and not errors.interrupt_reported():
            # Ctrl-C outside a command body (while parsing options): typer exits 130 silently
            typer.echo(INTERRUPTED, err=True)
        if standalone_mode:
            sys.exit(code)
        return code


app = typer.Typer(add_completion=False, no_args_is_help=True, cls=OneLineErrorGroup,
                  context_settings={"help_option_names": ["-h", "--help"]},
                  help="Study runner for ball-and-plate trajectory-tracking control (thesis reproduction).")


def _version(value: bool) -> None:
    if value:
        from ballplate_cli import __version__

        typer.echo(f"ballplate {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Study runner for ball-and-plate trajectory-tracking control (thesis reproduction)."""


RESUME_HINT = "interrupted; finished runs are kept - rerun the same command to resume"


def _guard(fn, interrupted: str = RESUME_HINT):
    """Run a command body: usage errors -> one line, exit 2; see :func:`.errors.run_guarded`."""
    return run_guarded(fn, interrupted)


# ------------------------------------------------------------------------------------------
def _model_config(config: Optional[Path], set_: List[str]):
    """The config of ``model``: the file (or defaults) with ``--set``; a bare ``NAME=VALUE``
    is a plant parameter (``plant.params.NAME``), a dotted one any config field."""
    from ballplate_cli.config import apply_overrides, config_from_dict, load_config

    overrides = []
    for item in set_:
        name = item.split("=", 1)[0].strip()
        overrides.append(item if ("." in name or "=" not in item) else f"plant.params.{item.strip()}")
    if config is not None:
        return load_config(config, overrides)
    return config_from_dict(apply_overrides({}, overrides, "<command line>"), "<command line>")


@app.command()
def model(
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="Simulation config YAML (plant, controller, setpoint); default: the thesis defaults."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    axle_order: Optional[str] = typer.Option(None, help="Which u-joint axle is fixed to the base: beta_outer | gamma_outer (default: the config's)."),
    set_: List[str] = typer.Option([], "--set", help="Override: a plant parameter m_b=0.3 (SI units) or any config field controller.kind=integral."),
    bode: Optional[Path] = typer.Option(None, "--bode", help="Also write a Bode plot PNG of (3.49) and the linear controllers' closed loops to this file."),
):
    """Print the plant parameters, labelled A and B of (1.20), the open-loop eigenvalues, and the
    configured controller's gains and closed-loop poles."""
    def body():
        from ballplate_cli.model.plant import AXLE_CODES
        from ballplate_cli.model_view import model_report, model_text, write_bode

        if axle_order is not None and axle_order not in AXLE_CODES:
            raise UsageFailure(f"--axle-order: unknown value {axle_order!r}; allowed: beta_outer, gamma_outer")
        if bode is not None and bode.suffix.lower() != ".png":
            raise UsageFailure(f"--bode: expected a .png file name, got {str(bode)!r}")
        cfg = _model_config(config, set_)
        obj = model_report(cfg, axle_order)
        if bode is not None:
            write_bode(cfg, bode, axle_order)
        if as_json:
            typer.echo(json.dumps(obj, indent=2))
        else:
            typer.echo("\n".join(model_text(obj)))
            if bode is not None:
                typer.echo(f"\nBode plot: {bode}")

    _guard(body, INTERRUPTED)


# ------------------------------------------------------------------------------------------
@app.command()
def simulate(
    config: Path = typer.Argument(..., help="Simulation config YAML."),
    set_: List[str] = typer.Option([], "--set", help="Override a config field, e.g. --set controller.tau=2."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default: output.dir or results/<name>); simulate replaces the files it owns there."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object on stdout."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Write the figures."),
    export: List[str] = typer.Option([], "--export", help="Also write the trajectory as trajectory.csv or trajectory.parquet (repeatable)."),
    export_measured: bool = typer.Option(False, "--export-measured", help="Also write measured.csv: what the sensors read at each controller sample (x, y, beta, gamma) and the applied torques, the log a rig records (needs controller.sample_rate)."),
    strict: bool = typer.Option(False, "--strict", help="Exit with status 3 when the run is not stable."),
    animate: bool = typer.Option(False, "--animate", help="Also render animation.mp4 and animation.gif of the run."),
):
    """Run one closed-loop simulation; print a summary, write the trajectory and figures."""
    def body():  # imports inside, so an interrupt while importing is reported too
        from ballplate_cli.config import ineffective_settings, load_config
        from ballplate_cli.loop.trajectory import EXPORT_FORMATS

        for fmt in export:
            if fmt not in EXPORT_FORMATS:
                raise UsageFailure(f"--export: unknown format {fmt!r}; allowed: {', '.join(EXPORT_FORMATS)}")
        cfg = load_config(config, set_)
        if export_measured and cfg.controller.sample_rate is None:
            raise UsageFailure(f"--export-measured: {config}: controller.sample_rate is not set; the "
                               "sensors are read at the controller's samples, so set it [Hz]")
        if out is not None:  # the real folder goes into config.resolved.yaml and the metadata
            cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"dir": str(out)})})
        out_dir = cfg.output_dir
        from ballplate_cli.sweep_engine.guard import resolve_all

        resolve_all([cfg], str(config))  # years of simulated time: refuse up front
        for field, why in ineffective_settings(cfg):
            typer.echo(f"warning: {config}: {field} {why}", err=True)
        # imported once the config is known to be good: a refused config does not load them
        from ballplate_cli.runner import run_simulation_config, run_summary
        from ballplate_cli.single_run import summary_lines, write_run_outputs

        warm_up(kinds=[cfg.controller.kind], methods=[cfg.integrator.method])
        scn, traj, m = run_simulation_config(cfg)
        written = traj if cfg.output.rate is None else traj.resample(cfg.output.rate, scn.setpoint.desired_xy)
        summary = run_summary(cfg, m, out_dir)
        measured = None
        if export_measured:
            from ballplate_cli.loop.hardware import measured_record

            hw = scn.hardware_inputs()
            measured = measured_record(scn.hardware, hw.snp, scn.sample_rate, traj.t, traj.state,
                                       traj.torque, hw.ap)
        write_run_outputs(out_dir, cfg.resolved(), summary, traj, written, figures, export,
                          measured=measured)
        if as_json:
            typer.echo(json.dumps(summary))
        else:
            typer.echo("\n".join(summary_lines(summary, scn.meta["tau"])))
        if animate:
            from ballplate_cli.analysis.animation import render_animation

            for name in ("animation.mp4", "animation.gif"):
                render_animation(traj, out_dir / name)
                if not as_json:
                    typer.echo(f"  wrote {out_dir / name}")
        if strict and m["status"] != "stable":
            typer.echo(f"error: --strict: the run is {m['status']}, not stable", err=True)
            raise typer.Exit(EXIT_UNSTABLE)

    _guard(body, INTERRUPTED)


# ------------------------------------------------------------------------------------------
@app.command()
def export(
    config: Path = typer.Argument(..., help="Simulation config YAML with a sampled controller (controller.sample_rate)."),
    out: Path = typer.Option(..., "--out", help="Output directory (created; the export's files in it are replaced)."),
    target: str = typer.Option("c", "--target", help="Output language: c (portable C99)."),
    precision: str = typer.Option("f64", "--precision", help="Arithmetic of the exported code: f64 (double) | f32 (float)."),
    vectors: int = typer.Option(400, "--vectors", help="Samples of the simulated run in the shipped test vectors."),
    set_: List[str] = typer.Option([], "--set", help="Override a config field, e.g. --set controller.sample_rate=500."),
    as_json: bool = typer.Option(False, "--json", help="Print what was written and measured as one JSON object."),
):
    """Write the config's sampled controller as C code for the lab's hardware: bp_init/bp_step,
    its tables, test vectors from the simulation and a README with its memory and cost."""
    def body():
        from ballplate_cli.config import load_config
        from ballplate_cli.export.c import TARGETS, export_lines
        from ballplate_cli.export.c import export as run_export
        from ballplate_cli.export.plan import PRECISIONS, ExportError

        if target not in TARGETS:
            raise UsageFailure(f"--target: unknown value {target!r}; allowed: {', '.join(TARGETS)}")
        if precision not in PRECISIONS:
            raise UsageFailure(f"--precision: unknown value {precision!r}; allowed: {', '.join(PRECISIONS)}")
        if vectors < 1:
            raise UsageFailure(f"--vectors must be >= 1, got {vectors}")
        cfg = load_config(config, set_)
        try:
            res = run_export(cfg, out, target=target, precision=precision, n_vectors=vectors,
                             source=str(config))
        except ExportError as exc:
            raise UsageFailure(f"{config}: {exc}") from None
        if as_json:
            typer.echo(json.dumps(res.as_dict()))
        else:
            typer.echo("\n".join(export_lines(res)))

    _guard(body, INTERRUPTED)


# ------------------------------------------------------------------------------------------
def _command(fn, *args, **kwargs) -> None:
    """Run a study/sweep command function; its usage errors become one-line exit-2 failures."""
    from ballplate_cli.study.commands import CommandError

    def body():
        try:
            code = fn(*args, **kwargs)
        except CommandError as exc:
            raise UsageFailure(str(exc)) from None
        if code:
            raise typer.Exit(code)

    _guard(body)


@app.command()
def sweep(
    config: Path = typer.Argument(..., help="Base simulation config YAML."),
    periods: Optional[str] = typer.Option(None, "--periods", help="Setpoint periods: start:stop[:step] (inclusive, default step 0.25), a list 3,3.5,4 or one number."),
    grid: List[str] = typer.Option([], "--grid", help="Extra axis FIELD=V1,V2,... e.g. --grid controller.kind=integral,feedforward."),
    set_: List[str] = typer.Option([], "--set", help="Override a base config field."),
    jobs: Optional[int] = typer.Option(None, "--jobs", help="Parallel workers (default: all cores)."),
    backend: str = typer.Option("loky", "--backend", help=f"{' | '.join(BACKENDS)} (loky: worker processes on this machine)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address for --backend dask, e.g. tcp://127.0.0.1:8786."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default results/<name>_sweep)."),
    run_timeout: Optional[float] = typer.Option(None, "--run-timeout", help="Stop a run after SECONDS and record it as timeout."),
    append: bool = typer.Option(False, "--append", help="Add these runs to a folder that holds a different sweep."),
    retry_errors: bool = typer.Option(False, "--retry-errors", help="Also run again the runs recorded as error (crashed and timeout runs are always run again)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the number of runs, the varying fields and how many are done; write nothing."),
):
    """Run a parameter sweep in parallel; write runs.csv (resumable: rerun to continue).

    Exit status 0 when every run finished, 4 when some run ended error, crashed or timeout.
    """
    from ballplate_cli.study.commands import sweep_command

    _command(sweep_command, config, periods, grid, set_, jobs, backend, scheduler, out,
             run_timeout=run_timeout, append=append, dry_run=dry_run, retry_errors=retry_errors)


@app.command()
def study(
    study_files: List[Path] = typer.Argument(..., help="Study YAML, e.g. studies/chapter4.yaml; several run one after the other on the same workers."),
    jobs: Optional[int] = typer.Option(None, "--jobs", help="Parallel workers (default: all cores)."),
    backend: str = typer.Option("loky", "--backend", help=f"{' | '.join(BACKENDS)}."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default results/<study name>); with several study files, the directory of one folder per study (default results)."),
    run_timeout: Optional[float] = typer.Option(None, "--run-timeout", help="Stop a run after SECONDS (overrides the study file's run_timeout)."),
    append: bool = typer.Option(False, "--append", help="Add these runs to a folder that holds a different sweep or study."),
    retry_errors: bool = typer.Option(False, "--retry-errors", help="Also run again the runs recorded as error (crashed and timeout runs are always run again)."),
):
    """Run a study (sweep + figures + summary tables + report); exit 4 if some run did not finish."""
    from ballplate_cli.study.commands import study_command

    _command(study_command, study_files, jobs, backend, scheduler, out, run_timeout=run_timeout,
             append=append, retry_errors=retry_errors)


@app.command()
def show(
    run_dir: Path = typer.Argument(..., help="A sweep or study output folder."),
    run_id: str = typer.Argument(..., help="A run id from its runs.csv (a unique prefix is enough)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object: run_id, config, result."),
):
    """Print one sweep run's resolved config (valid YAML for simulate) and its recorded result."""
    from ballplate_cli.study.commands import show_command

    _command(show_command, run_dir, run_id, as_json=as_json)


@app.command()
def rerun(
    run_dir: Path = typer.Argument(..., help="A sweep or study output folder."),
    run_id: str = typer.Argument(..., help="A run id from its runs.csv (a unique prefix is enough)."),
    out: Path = typer.Option(..., "--out", help="Output directory for the re-simulated run."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Write the figures."),
):
    """Re-simulate one run of a sweep folder from its recorded config, with figures."""
    from ballplate_cli.study.commands import write_rerun_config

    holder = {}

    def prepare() -> int:
        holder["path"] = write_rerun_config(run_dir, run_id, out)
        return 0

    _command(prepare)
    args = ["simulate", str(holder["path"]), "--out", str(out)]
    if not figures:
        args.append("--no-figures")
    code = app(args, standalone_mode=False)
    if code:
        raise typer.Exit(code)


@app.command()
def animate(
    run_dir: Path = typer.Argument(..., help="A `ballplate simulate` output folder (its trajectory.npz)."),
    out: Optional[Path] = typer.Option(None, "--out", help="run.mp4 or run.gif (default RUN_DIR/animation.mp4)."),
    fps: float = typer.Option(30.0, "--fps", help="Frames per second of the video."),
    speed: float = typer.Option(1.0, "--speed", help="Simulated seconds per second of video."),
    tilt_scale: float = typer.Option(1.0, "--tilt-scale", help="Exaggerate the drawn plate angles (1 = true)."),
):
    """Render a run as a video: the plate tilting on its u-joint, the ball, the torques."""
    from ballplate_cli.analysis.animation import render_animation

    def body():
        target = Path(out) if out else Path(run_dir) / "animation.mp4"
        try:
            path = render_animation(run_dir, target, fps=fps, speed=speed, tilt_scale=tilt_scale)
        except ValueError as exc:
            raise UsageFailure(str(exc)) from None
        typer.echo(f"wrote {path}")

    _guard(body)


def _png_out(out: Optional[Path], default: Path) -> Path:
    target = Path(out) if out is not None else default
    if target.suffix.lower() != ".png":
        raise UsageFailure(f"--out: {str(target)!r} must end in .png")
    return target


@app.command()
def plot(
    runs_csv: Path = typer.Argument(..., help="A sweep's or study's runs.csv."),
    x: str = typer.Option("setpoint.period", "--x", help="Column on the x axis."),
    y: str = typer.Option("lsed_normalized", "--y", help="Column on the y axis."),
    hue: Optional[str] = typer.Option(None, "--hue", help="Column with one colour per value, e.g. controller.kind."),
    log: bool = typer.Option(False, "--log", help="Logarithmic y axis."),
    out: Optional[Path] = typer.Option(None, "--out", help="PNG to write (default: Y_vs_X.png beside RUNS_CSV)."),
):
    """Plot one column of a runs.csv against another; runs that are not stable marked in red."""
    def body():
        import pandas as pd

        from ballplate_cli.analysis.figures import save_figure
        from ballplate_cli.analysis.figures.compare import ComparisonInputError, runs_plot_figure

        if not runs_csv.is_file():
            raise UsageFailure(f"RUNS_CSV: {str(runs_csv)!r} is not a file")
        target = _png_out(out, runs_csv.parent / f"{y}_vs_{x}.png")
        try:
            df = pd.read_csv(runs_csv)
        except (OSError, ValueError) as exc:
            raise UsageFailure(f"RUNS_CSV: {runs_csv}: cannot be read as CSV: {exc}") from None
        if df.empty:
            raise UsageFailure(f"RUNS_CSV: {runs_csv} has no runs")
        try:
            fig = runs_plot_figure(df, x, y, hue=hue, log=log)
        except ComparisonInputError as exc:
            raise UsageFailure(f"--{exc.option}: {exc} ({runs_csv})") from None
        typer.echo(f"wrote {save_figure(fig, target)}")

    _guard(body, INTERRUPTED)


@app.command()
def compare(
    run_dirs: List[Path] = typer.Argument(..., help="`ballplate simulate` output folders, and rig log CSVs (t, x, y, beta, gamma, T_beta, T_gamma) to draw beside them."),
    out: Path = typer.Option(Path("compare.png"), "--out", help="PNG to write."),
):
    """Overlay the trajectories (x, y, ball path, torques) of several simulate folders and logs."""
    def body():
        from ballplate_cli.analysis.figures import save_figure
        from ballplate_cli.analysis.figures.compare import ComparisonInputError, compare_figure

        target = _png_out(out, Path("compare.png"))
        try:
            fig = compare_figure(run_dirs)
        except ComparisonInputError as exc:
            raise UsageFailure(f"{exc.option}: {exc}") from None
        typer.echo(f"wrote {save_figure(fig, target)}")

    _guard(body, INTERRUPTED)


# ------------------------------------------------------------------------------------------
@app.command()
def identify(
    log: Path = typer.Argument(..., help="Rig log CSV: columns t, x, y, beta, gamma, T_beta, T_gamma (SI units) and optionally the motor voltages V_beta, V_gamma [V], e.g. a simulate folder's measured.csv or trajectory.csv."),
    out: Path = typer.Option(..., "--out", help="Output directory (created; fitted.yaml, fit.json, report.md, fit.png, residuals.png in it are replaced)."),
    fit: str = typer.Option("m_b,I_p", "--fit", help="Comma-separated parameters to fit: Table 1.1's (r_b, m_b, z_b, z_p, m_p, I_p, I_pzz, g), friction (viscous_beta, coulomb_beta, rolling, ...), torque_gain_beta, torque_offset_beta, ..., sensor offsets offset_x, offset_y, offset_beta, offset_gamma, and (from a voltage log, with a dc_motor --config) motor_torque_constant, motor_back_emf_constant, motor_resistance, motor_gear_ratio, motor_efficiency."),
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="Config whose plant (model, axle order, parameters, friction, and a dc_motor actuator's constants) the fit starts from and keeps for everything not fitted; default: the thesis's coupled plant."),
    set_: List[str] = typer.Option([], "--set", help="Override a field of --config for the start, e.g. --set actuator.dc_motor.torque_constant=0.03 (a datasheet value)."),
    window: float = typer.Option(0.5, "--window", help="Length of each replay window [s]; each window starts from its own fitted state."),
    max_gap: Optional[float] = typer.Option(None, "--max-gap", help="Longest interval between rows that is not a gap [s] (default: 5 x the median interval); windows never span a gap."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object {params, ci95} (SI units; ci95 the half-width of the 95 % interval) on stdout."),
):
    """Fit plant parameters to a rig log by replaying its torques through the plant in short
    windows; write the fitted values as a config fragment, a report with 95 % intervals and figures."""
    def body():
        from ballplate_cli.analysis.rig_log import LogError, read_log
        from ballplate_cli.identify import FitInputError, Plant, fit_log
        from ballplate_cli.identify.fit import check_fit_names
        from ballplate_cli.identify.report import write_identify_outputs

        try:
            names = check_fit_names(fit.split(","))
        except FitInputError as exc:
            raise UsageFailure(f"--fit: {exc}") from None
        if out.exists() and not out.is_dir():
            raise UsageFailure(f"--out: {str(out)!r} exists and is not a folder")
        plant = Plant()
        if set_ and config is None:
            raise UsageFailure("--set: overrides a field of --config; give the config to start from")
        if config is not None:
            from ballplate_cli.config import load_config

            cfg = load_config(config, set_)
            bias = ((cfg.sensors or {}).get("position") or {}).get("bias", 0.0)
            bx, by = (bias, bias) if isinstance(bias, (int, float)) else bias
            act = cfg.actuator or {}
            plant = Plant(model=cfg.plant.model, axle_order=cfg.plant.axle_order,
                          params=cfg.plant_parameters(), friction=cfg.plant.friction.parameters(),
                          sensor_offset=(float(bx), float(by), 0.0, 0.0),
                          motor=dict(act["dc_motor"]) if act.get("model") == "dc_motor" else None)
        try:
            data = read_log(log)
        except LogError as exc:
            where = "" if exc.field in ("file", "rows") else f"{exc.field}: "
            raise UsageFailure(f"{log}: {where}{exc}") from None
        try:
            result = fit_log(data, names, plant, window=window, max_gap=max_gap,
                             progress=lambda line: typer.echo(line, err=True))
        except FitInputError as exc:
            option = {"window": "--window", "max_gap": "--max-gap"}.get(exc.field)
            raise UsageFailure(f"{option}: {exc}" if option else f"{log}: {exc}") from None
        write_identify_outputs(result, out, str(log))
        if as_json:
            typer.echo(json.dumps(result.as_dict()))
            return
        for k in result.names:
            c = result.ci95[k]
            interval = "not determined" if not math.isfinite(c) else f"+- {c:.4g}"
            typer.echo(f"  {k:20s} {result.values[k]:.6g} {interval}  (start {result.nominal[k]:.6g})")
        for w in result.warnings:
            typer.echo(f"warning: {w}", err=True)
        typer.echo(f"wrote {out}/fitted.yaml, report.md, fit.png, residuals.png, fit.json")

    _guard(body, INTERRUPTED)


def main() -> None:
    """The ``ballplate`` entry point: ``app()``, plus one line for a Ctrl-C that arrives while
    Typer builds the command (before any command runs), then :func:`_leave`."""
    try:
        app()
    except KeyboardInterrupt as exc:  # also SIGTERM
        if not errors.interrupt_reported():  # a sweep may already have said what it kept
            print(INTERRUPTED, file=sys.stderr, flush=True)
        code = errors.interrupt_status(exc)
    except SystemExit as exc:
        code = exc.code
    else:
        code = 0
    _leave(code)


def _leave(code) -> None:
    """Exit with ``code`` (as ``sys.exit`` reads it) once the exit handlers have run, without
    the interpreter's teardown of every module: for numba, LLVM, SciPy and pandas that takes
    about 0.4 s, and nothing is left for it to do. Every output file is closed by then and
    the exit handlers (which stop the sweep's workers, remove temporary folders, end the
    multiprocessing helpers) run here as they would. Falls back to ``sys.exit`` when a
    non-daemon thread is still running (the interpreter would wait for it)."""
    import atexit
    import os
    import threading

    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message")
        print(code, file=sys.stderr)
        code = 1
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)
    others = [t for t in threading.enumerate()
              if t is not threading.current_thread() and not t.daemon]
    if run_exit_handlers is None or others:
        sys.exit(code)
    run_exit_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):  # closed, or a reader that went away
            pass
    os._exit(code)



# --- limits, tune, edge: exact-tracking limits, gain tuning, stability edges in T_r -----------
# Every import is lazy so `ballplate --help` stays fast.


def _period_range(spec: str, option: str) -> tuple[float, float]:
    """``lo:hi`` -> (lo, hi) with 0 < lo < hi [s]."""
    try:
        lo, hi = (float(v) for v in spec.split(":"))
    except ValueError:
        raise UsageFailure(f"{option}: expected lo:hi in seconds, got {spec!r}") from None
    if not (0 < lo < hi) or not all(map(lambda v: v == v and abs(v) != float("inf"), (lo, hi))):
        raise UsageFailure(f"{option}: need 0 < lo < hi, got {spec!r}")
    return lo, hi


def _periods_option(spec: str) -> list[float]:
    """``--periods`` (start:stop[:step] or a list) -> the T_r values [s]."""
    from ballplate_cli.sweep_engine.periods import parse_periods

    try:
        return parse_periods(spec)
    except ValueError as exc:
        raise UsageFailure(f"--periods: {exc}") from None


def _json_safe(obj):
    """NaN/inf -> None, recursively (strict JSON)."""
    import math

    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _require_rose(cfg, config: Path) -> None:
    """Usage error unless ``cfg`` has a rose setpoint (the commands sweep its period T_r)."""
    if cfg.setpoint.kind != "rose":
        raise UsageFailure(f"{config}: setpoint.kind: this command needs a rose setpoint, "
                           f"got {cfg.setpoint.kind!r}")


@app.command()
def limits(
    config: Path = typer.Argument(..., help="Simulation config YAML (a rose setpoint)."),
    periods: str = typer.Option("2:10", "--periods", help="T_r values: start:stop[:step] or a list."),
    set_: List[str] = typer.Option([], "--set", help="Override a config field."),
    points: int = typer.Option(256, "--points", help="Samples per period (>= 16)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default results/<name>_limits)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (SI units) on stdout."),
):
    """Peak torque and plate angle that exact tracking needs, linear and coupled, vs T_r."""
    from ballplate_cli.config import load_config

    def body():
        cfg = load_config(config, set_)
        _require_rose(cfg, config)
        grid = _periods_option(periods)
        if points < 16:
            raise UsageFailure(f"--points: must be >= 16, got {points}")
        from ballplate_cli.analysis.figures import save_figure
        from ballplate_cli.atomic import atomic_write_text
        from ballplate_cli.control.limits import limits_figure, limits_table

        sp = cfg.setpoint
        res = limits_table(sp.n, sp.d, sp.r, grid, cfg.plant_parameters(), cfg.plant.axle_order, points)
        out_dir = Path(out) if out else Path(f"results/{cfg.name_value}_limits")
        out_dir.mkdir(parents=True, exist_ok=True)
        fig = save_figure(limits_figure(res, f"{cfg.name_value}: exact tracking, n={sp.n}, d={sp.d}, "
                                       f"r={sp.r:g} m"), out_dir / "limits.png")
        atomic_write_text(out_dir / "limits.json", json.dumps(_json_safe(res), indent=2))
        if as_json:
            obj = {k: res[k] for k in ("rows", "limit_period_linear", "limit_period_nonlinear",
                                       "torque_max", "min_peak_torque_linear",
                                       "min_peak_torque_nonlinear", "limit_reason_linear",
                                       "limit_reason_nonlinear")}
            typer.echo(json.dumps(_json_safe(obj)))
            return
        typer.echo(f"{'T_r [s]':>8} {'T lin [N m]':>12} {'T coupled':>10} {'angle lin [deg]':>16} "
                   f"{'angle coupled':>14}")
        import math

        for row in res["rows"]:
            typer.echo(f"{row['period']:8.3f} {row['peak_torque_linear']:12.4f} "
                       f"{row['peak_torque_nonlinear']:10.4f} "
                       f"{math.degrees(row['peak_angle_linear']):16.3f} "
                       f"{math.degrees(row['peak_angle_nonlinear']):14.3f}")
        if res["limit_reason_linear"] is None and res["limit_reason_nonlinear"] is None:
            typer.echo(f"torque_max {res['torque_max']:g} N m is exceeded below T_r = "
                       f"{res['limit_period_linear']:.3f} s (linear), "
                       f"{res['limit_period_nonlinear']:.3f} s (coupled); figure {fig}")
            return
        from ballplate_cli.control.limits import MODEL_NAMES

        for key, model in MODEL_NAMES.items():
            why = res[f"limit_reason_{key}"]
            typer.echo(why if why is not None else
                       f"torque_max {res['torque_max']:g} N m is exceeded below T_r = "
                       f"{res[f'limit_period_{key}']:.3f} s ({model})")
        typer.echo(f"figure {fig}")

    _guard(body)


@app.command()
def tune(
    config: Path = typer.Argument(..., help="Base simulation config YAML."),
    param: List[str] = typer.Option(..., "--param", help="Field to tune, FIELD or FIELD=lo:hi (repeatable)."),
    periods: str = typer.Option("4:8", "--periods", help="T_r values of every trial."),
    objective: str = typer.Option("mean_lsed", "--objective", help="mean_lsed | max_lsed | fastest_stable_period."),
    effort_weight: float = typer.Option(
        0.0, "--effort-weight",
        help="Minimize objective + W * mean torque_rms [N m] over the periods (W in the objective's unit "
             "per N m; 0: the objective alone)."),
    trials: int = typer.Option(200, "--trials", help="Total trials (a rerun continues the study)."),
    jobs: int = typer.Option(1, "--jobs", help="Parallel runs within a trial (joblib)."),
    seed: int = typer.Option(0, "--seed", help="Sampler seed."),
    set_: List[str] = typer.Option([], "--set", help="Override a base config field."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default results/<name>_tune)."),
):
    """Tune numeric config fields with Optuna (TPE); thesis values are the first trial."""
    from ballplate_cli.config import load_config, load_raw_config

    def body():
        from ballplate_cli.study import tune as T

        cfg = load_config(config, set_)
        raw = load_raw_config(config, set_)
        raw.setdefault("name", cfg.name_value)
        if objective not in T.OBJECTIVES:
            raise UsageFailure(f"--objective: unknown value {objective!r}; allowed: {', '.join(T.OBJECTIVES)}")
        if trials < 1 or jobs < 1:
            raise UsageFailure("--trials and --jobs must be >= 1")
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise UsageFailure(f"--effort-weight must be a finite number >= 0, got {effort_weight!r}")
        grid = _periods_option(periods)
        resolved = cfg.resolved()
        try:
            specs = [T.parse_param(p, resolved) for p in param]
        except ValueError as exc:
            raise UsageFailure(f"{config}: {exc}") from None
        from ballplate_cli.sweep_engine.guard import resolve_all
        from ballplate_cli.sweep_engine.periods import with_period

        first = T.apply_params(raw, specs, {n: v for s in specs for n, v in s.default_params().items()})
        resolve_all([with_period(first, p) for p in grid], str(config))  # the first trial's runs
        out_dir = Path(out) if out else Path(f"results/{cfg.name_value}_tune")
        warm_up(kinds=[cfg.controller.kind], methods=[cfg.integrator.method])
        try:
            st = T.run_tuning(raw, specs, grid, objective, trials, out_dir, jobs=jobs, seed=seed,
                              effort_weight=effort_weight)
        except ValueError as exc:
            raise UsageFailure(str(exc)) from None
        summary = T.write_outputs(st, raw, specs, out_dir)
        name = objective if not effort_weight else f"{objective} + {effort_weight:g} x mean torque_rms"
        typer.echo(f"{summary['n_trials']} trials; best {name} = {summary['best_value']:.6g} "
                   f"(trial {summary['best_trial']}; thesis values {summary['thesis_value']:.6g}) "
                   f"-> {out_dir / 'best_config.yaml'}")

    _guard(body)


@app.command()
def edge(
    config: Path = typer.Argument(..., help="Simulation config YAML (a rose setpoint)."),
    between: str = typer.Option("2:10", "--between", help="T_r range lo:hi [s]."),
    tol: float = typer.Option(0.01, "--tol", help="Final bracket width [s]."),
    step: float = typer.Option(0.25, "--step", help="Coarse grid step [s]."),
    scan_below: Optional[float] = typer.Option(None, "--scan-below", help="Also run every period below the edge at this step [s] and report the stable islands found there."),
    jobs: int = typer.Option(1, "--jobs", help="Parallel runs (joblib)."),
    set_: List[str] = typer.Option([], "--set", help="Override a config field."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
):
    """Bisect every stability change in T_r; report the stability edge (every period searched
    above it is stable) and the stable islands seen below it."""
    from ballplate_cli.config import load_config, load_raw_config

    def body():
        cfg = load_config(config, set_)
        _require_rose(cfg, config)
        lo, hi = _period_range(between, "--between")
        if not tol > 0 or not step > 0 or jobs < 1:
            raise UsageFailure("--tol and --step must be > 0 and --jobs >= 1")
        if scan_below is not None and not 0 < scan_below < float("inf"):
            raise UsageFailure(f"--scan-below: must be a step > 0 in seconds, got {scan_below:g}")
        from ballplate_cli.study.edge import coarse_grid, find_edges
        from ballplate_cli.sweep_engine.guard import resolve_all
        from ballplate_cli.sweep_engine.periods import with_period

        raw = load_raw_config(config, set_)
        # every run lies in [lo, hi], and a run's cost grows with its period
        resolve_all([with_period(raw, p) for p in coarse_grid(lo, hi, step)], str(config))
        warm_up(configs=[raw])
        res = find_edges(raw, lo, hi, tol=tol, step=step, jobs=jobs, scan_below=scan_below)
        if as_json:
            typer.echo(json.dumps(res.as_dict()))
            return
        typer.echo("\n".join(_edge_lines(res, lo, hi)))

    _guard(body)


def _edge_lines(res, lo: float, hi: float) -> list[str]:
    """Text report of ``ballplate edge`` (periods [s])."""
    import math

    lines = []
    for tr in res.transitions:
        a, b = ("stable", "unstable") if tr["stable_below"] else ("unstable", "stable")
        lines.append(f"  {a} -> {b} between T_r = {tr['lower']:.4f} and {tr['upper']:.4f} s "
                     f"({tr['status_below']} / {tr['status_above']})")
    slowest = res.runs[max(res.runs)]
    if math.isnan(res.edge):
        lines.append(f"no stability edge: the slowest period, {hi:.4f} s, is {slowest}")
    elif math.isnan(res.last_unstable):
        lines.append(f"stable at every period searched, {lo:.4f} to {hi:.4f} s; periods below "
                     f"{lo:.4f} s were not searched")
    else:
        lines.append(f"stability edge T_r = {res.edge:.4f} s: every period searched from "
                     f"{res.edge:.4f} to {hi:.4f} s is stable; the edge lies in "
                     f"({res.last_unstable:.4f}, {res.edge:.4f}] s")
    if not math.isnan(res.last_unstable):
        where = "below the edge" if not math.isnan(res.edge) else "in the range"
        if res.scan_step is None:
            lines.append(f"{where}: searched only on the {res.step:g} s grid and the bisections, "
                         "not exhaustively, so stable islands may exist there unseen "
                         "(scan them with --scan-below STEP)")
        else:
            top = hi if math.isnan(res.edge) else res.last_unstable
            lines.append(f"{where}: scanned every {res.scan_step:g} s from {lo:.4f} to "
                         f"{top:.4f} s; stable islands narrower than that may still be missed")
        if res.islands:
            found = ", ".join(f"{i['lower']:.4f}-{i['upper']:.4f} s ({i['runs']} stable)"
                              for i in res.islands)
            lines.append(f"stable islands {where}: {found}")
        else:
            lines.append(f"stable islands {where}: none found")
    if not math.isnan(res.fastest_stable_found):
        lines.append(f"fastest stable T_r found: {res.fastest_stable_found:.4f} s "
                     f"({len(res.runs)} runs)")
    else:
        lines.append(f"no stable run found ({len(res.runs)} runs)")
    return lines


# last, so `python -m ballplate_cli.cli` sees every command
if __name__ == "__main__":  # pragma: no cover
    main()
