"""``ballplate`` command line: a thin Typer layer over the library.

Every user error (bad YAML, unknown names, impossible values, bad sweep specs) is reported as
one line naming the file and field, with exit status 2 and no traceback; nothing is written
before the inputs have been validated.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ballplate_cli.warmup import warm_up

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Study runner for ball-and-plate trajectory-tracking control (thesis reproduction).")


class UsageFailure(Exception):
    """A user error that the CLI reports in one line with exit status 2."""


def _fail(msg: str) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(2)


def _guard(fn):
    """Run ``fn`` turning user errors into one-line messages with exit status 2."""
    from ballplate_cli.config.schema import ConfigError

    try:
        return fn()
    except (ConfigError, UsageFailure) as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        typer.echo("interrupted; finished runs are kept - rerun the same command to resume", err=True)
        raise typer.Exit(130)


# ------------------------------------------------------------------------------------------
@app.command()
def model(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    axle_order: str = typer.Option("beta_outer", help="Which u-joint axle is fixed to the base: beta_outer | gamma_outer."),
    set_: List[str] = typer.Option([], "--set", help="Parameter override, e.g. --set m_b=0.3 (SI units)."),
):
    """Print the plant parameters, A and B of (1.20) and the open-loop eigenvalues."""
    import numpy as np

    from ballplate_cli.model.params import UNITS, PlantParameters
    from ballplate_cli.model.plant import AXLE_CODES, linear_matrices

    def body():
        if axle_order not in AXLE_CODES:
            raise UsageFailure(f"--axle-order: unknown value {axle_order!r}; allowed: beta_outer, gamma_outer")
        overrides = {}
        for item in set_:
            if "=" not in item:
                raise UsageFailure(f"--set: expected NAME=VALUE, got {item!r}")
            k, v = item.split("=", 1)
            try:
                overrides[k.strip()] = float(v)
            except ValueError:
                raise UsageFailure(f"--set {k}: expected a number, got {v!r}") from None
        try:
            params = PlantParameters(**overrides)
        except TypeError:
            bad = [k for k in overrides if k not in UNITS]
            raise UsageFailure(f"--set: unknown parameter {bad[0]!r}; allowed: {', '.join(UNITS)}") from None
        except ValueError as exc:
            raise UsageFailure(f"--set: {exc}") from None
        A, B = linear_matrices(params, axle_order)
        ev = np.linalg.eigvals(A)
        ev = ev[np.lexsort((ev.imag, ev.real))]
        if as_json:
            obj = {"params": params.as_dict(), "units": UNITS, "axle_order": axle_order,
                   "state_order": ["x", "x_dot", "beta", "beta_dot", "y", "y_dot", "gamma", "gamma_dot"],
                   "input_order": ["T_beta", "T_gamma"],
                   "A": A.tolist(), "B": B.tolist(), "eigenvalues": [[float(e.real), float(e.imag)] for e in ev]}
            typer.echo(json.dumps(obj, indent=2))
            return
        typer.echo(f"Plant parameters (axle order: {axle_order})")
        for k, v in params.as_dict().items():
            typer.echo(f"  {k:13s} {v:<10.6g} {UNITS.get(k, '')}")
        names = ["x", "x_dot", "beta", "beta_dot", "y", "y_dot", "gamma", "gamma_dot"]
        typer.echo("\nA (1.20), state order [" + ", ".join(names) + "]")
        for i, row in enumerate(A):
            typer.echo(f"  {names[i]:>9s} " + " ".join(f"{v:9.4f}" for v in row))
        typer.echo("\nB (1.20), inputs [T_beta, T_gamma]")
        for i, row in enumerate(B):
            typer.echo(f"  {names[i]:>9s} " + " ".join(f"{v:9.4f}" for v in row))
        typer.echo("\nOpen-loop eigenvalues [1/s]")
        for e in ev:
            typer.echo(f"  {e.real:+.4f} {e.imag:+.4f}j")

    _guard(body)


# ------------------------------------------------------------------------------------------
@app.command()
def simulate(
    config: Path = typer.Argument(..., help="Simulation config YAML."),
    set_: List[str] = typer.Option([], "--set", help="Override a config field, e.g. --set controller.tau=2."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default: output.dir or results/<name>)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object on stdout."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Write the figures."),
):
    """Run one closed-loop simulation; print a summary, write the trajectory and figures."""
    from ballplate_cli.config.schema import load_config
    from ballplate_cli.loop.scenario import scenario_from_config
    from ballplate_cli.runner import run_scenario

    def body():
        cfg = load_config(config, set_)
        scn = scenario_from_config(cfg)
        out_dir = Path(out) if out else Path(cfg.output.dir or f"results/{cfg.name}")
        warm_up()
        traj, m = run_scenario(scn, cfg.metrics.sample_rate, cfg.metrics.discard_periods, cfg.metrics.reference)
        summary = {
            "name": cfg.name, "status": m["status"], "failure_time": m["failure_time"],
            "lsed_normalized": _num(m["lsed_normalized"]), "lsed": _num(m["lsed"]),
            "max_error": _num(m["max_error"]), "peak_torque": m["peak_torque"],
            "saturated_fraction": m["saturated_fraction"], "wall_time": m["wall_time"],
            "controller": scn.kind, "plant": scn.model, "smoothing": scn.meta["smoothing"],
            "measurement": scn.meta["measurement"], "metrics_reference": cfg.metrics.reference,
            "integrator": scn.method, "dt": scn.dt, "out_dir": str(out_dir),
        }
        _write_outputs(out_dir, traj, summary, cfg, figures)
        if as_json:
            typer.echo(json.dumps(summary))
        else:
            ft = "" if m["failure_time"] is None else f" at t = {m['failure_time']:.3f} s"
            typer.echo(f"{cfg.name}: {scn.kind} on the {scn.model} plant -> {m['status']}{ft}")
            if _num(m["lsed_normalized"]) is None:
                typer.echo("  steady-state normalized LSED  n/a (the run is not stable)")
            else:
                typer.echo(f"  steady-state normalized LSED  {m['lsed_normalized']:.4e} m  "
                           f"(max error {m['max_error']:.4e} m)")
            typer.echo(f"  peak torque {m['peak_torque']:.3f} N m, saturated {100 * m['saturated_fraction']:.1f} % of the time")
            typer.echo(f"  smoothing {scn.meta['smoothing']} (tau = {scn.meta['tau']} s)"
                       + (f", output measurement {scn.meta['measurement']}" if scn.kind == "sliding_mode" else ""))
            typer.echo(f"  wall time {m['wall_time']:.3f} s; wrote {out_dir}/")

    _guard(body)


def _num(v):
    import math
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def _write_outputs(out_dir: Path, traj, summary: dict, cfg, figures: bool) -> None:
    import yaml

    out_dir.mkdir(parents=True, exist_ok=True)
    traj.save(out_dir / "trajectory.npz")
    _atomic_text(out_dir / "config.resolved.yaml", yaml.safe_dump(cfg.resolved(), sort_keys=False))
    _atomic_text(out_dir / "summary.json", json.dumps(summary, indent=2))
    if figures:
        from ballplate_cli.analysis import figures as F

        F.save_figure(F.time_series_figure(traj), out_dir / "time_series.png")
        F.save_figure(F.ball_path_figure(traj), out_dir / "ball_path.png")
        if traj.meta.get("controller") == "sliding_mode":
            F.save_figure(F.sliding_figure(traj), out_dir / "sliding.png")


def _atomic_text(path: Path, text: str) -> None:
    from ballplate_cli.atomic import atomic_write_text

    atomic_write_text(path, text)


# ------------------------------------------------------------------------------------------
def _expand_validated(base_raw: dict, axes, source: str):
    """Expand a sweep, validate every run's config, return (resolved dicts, swept fields)."""
    from ballplate_cli.study.grid import expand

    try:
        configs = expand(base_raw, axes)
    except (ValueError, TypeError) as exc:
        raise UsageFailure(f"--grid: {exc}") from None
    return _resolve_all(configs, source), [a for a, _ in axes]


def _resolve_all(configs, source: str) -> list[dict]:
    """Validate every run's config (one-line error on the first bad one) and resolve it."""
    from ballplate_cli.config.schema import ConfigError, config_from_dict

    resolved = []
    for c in configs:
        try:
            resolved.append(config_from_dict(c, source=source).resolved())
        except ConfigError as exc:
            raise UsageFailure(str(exc)) from None
    return resolved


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
    backend: str = typer.Option("loky", "--backend", help="serial | loky (worker processes) | dask."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address for --backend dask, e.g. tcp://127.0.0.1:8786."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default results/<name>_sweep)."),
    run_timeout: Optional[float] = typer.Option(None, "--run-timeout", help="Stop a run after SECONDS and record it as timeout."),
    append: bool = typer.Option(False, "--append", help="Add these runs to a folder that holds a different sweep."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the number of runs, the varying fields and how many are done; write nothing."),
):
    """Run a parameter sweep in parallel; write runs.csv (resumable: rerun to continue).

    Exit status 0 when every run finished, 4 when some run ended error, crashed or timeout.
    """
    from ballplate_cli.study.commands import sweep_command

    _command(sweep_command, config, periods, grid, set_, jobs, backend, scheduler, out,
             run_timeout=run_timeout, append=append, dry_run=dry_run)


@app.command()
def study(
    study_file: Path = typer.Argument(..., help="Study YAML, e.g. studies/chapter4.yaml."),
    jobs: Optional[int] = typer.Option(None, "--jobs", help="Parallel workers (default: all cores)."),
    backend: str = typer.Option("loky", "--backend", help="serial | loky | dask."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default results/<study name>)."),
    run_timeout: Optional[float] = typer.Option(None, "--run-timeout", help="Stop a run after SECONDS (overrides the study file's run_timeout)."),
    append: bool = typer.Option(False, "--append", help="Add these runs to a folder that holds a different sweep or study."),
):
    """Run a study (sweep + figures + summary tables + report); exit 4 if some run did not finish."""
    from ballplate_cli.study.commands import study_command

    _command(study_command, study_file, jobs, backend, scheduler, out, run_timeout=run_timeout,
             append=append)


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


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
