"""The ``sweep``, ``study``, ``show`` and ``rerun`` commands, without the Typer layer.

``ballplate_cli.cli`` declares the options and calls these functions. A usage error raises
:class:`CommandError` (the CLI prints it in one line, exit status 2); a bad config raises
:class:`~ballplate_cli.config.ConfigError` (the same). Each command returns its exit
status: 0 when every run finished, :data:`EXIT_UNFINISHED` when some run ended ``error``,
``crashed`` or ``timeout`` (the table and report are still written), 130 on Ctrl-C and 143 on
SIGTERM (after one line saying what was kept).
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import click

from ballplate_cli.errors import interrupt_reported, interrupt_status
from ballplate_cli.sweep_engine import BACKENDS
from ballplate_cli.sweep_engine.guard import resolve_all

__all__ = ["EXIT_UNFINISHED", "CommandError", "show_command", "study_command", "study_out_dir",
           "sweep_command"]

#: Exit status of a sweep or study in which some run did not finish.
EXIT_UNFINISHED = 4


class CommandError(Exception):
    """A usage error: one line, exit status 2."""


def _echo(text: str, err: bool = False) -> None:
    click.echo(text, err=err)


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"


def _check_common(backend: str, scheduler: str | None, jobs: int | None,
                  run_timeout: float | None, need_scheduler: bool = True) -> None:
    if backend not in BACKENDS:
        raise CommandError(f"--backend: unknown value {backend!r}; allowed: {', '.join(BACKENDS)}")
    if backend == "dask" and not scheduler and need_scheduler:
        raise CommandError("--backend dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    if jobs is not None and jobs < 1:
        raise CommandError(f"--jobs: must be >= 1, got {jobs}")
    if run_timeout is not None and not 0 < run_timeout < float("inf"):
        raise CommandError(f"--run-timeout: must be a positive number of seconds, got {run_timeout}")


def _axes(periods: str | None, grid: Sequence[str]) -> list[tuple[str, list]]:
    from ballplate_cli.sweep_engine.grid import parse_grid
    from ballplate_cli.sweep_engine.periods import parse_periods

    axes: list[tuple[str, list]] = []
    from ballplate_cli.study.spec import dotted_field_error

    for g in grid:
        try:
            axes.append(parse_grid(g))
        except ValueError as exc:
            raise CommandError(f"--grid: {exc}") from None
        bad = dotted_field_error(axes[-1][0])
        if bad:
            raise CommandError(f"--grid {axes[-1][0]}: {bad}")
    if periods is not None:
        try:
            axes.append(("setpoint.period", parse_periods(periods)))
        except ValueError as exc:
            raise CommandError(f"--periods: {exc}") from None
    names = [name for name, _ in axes]
    for name in dict.fromkeys(names):
        if names.count(name) > 1:
            also = " (--periods sweeps it too)" if name == "setpoint.period" and periods else ""
            raise CommandError(f"--grid {name}: this field is swept more than once{also}; "
                               "give each field one axis")
    return axes


def _finish(df: Any, out_dir: Path, what: str) -> int:
    from ballplate_cli.sweep_engine.sweep import UNFINISHED

    bad = df[df["status"].isin(UNFINISHED)] if len(df) else df
    if not len(bad):
        return 0
    counts = ", ".join(f"{n} {s}" for s, n in bad["status"].value_counts().items())
    _echo(f"{what}: {_runs(len(bad))} of {len(df)} did not finish ({counts}); see the status "
          f"and error columns of {out_dir / 'runs.csv'}", err=True)
    return EXIT_UNFINISHED


def _run(resolved, out_dir, fields, jobs, backend, scheduler, run_timeout, identity, append,
         provenance_config, retry_errors=False):
    from ballplate_cli.runner import run_config
    from ballplate_cli.sweep_engine.folder import OutputFolderError, SweepMismatchError
    from ballplate_cli.sweep_engine.lock import SweepLockedError
    from ballplate_cli.sweep_engine.sweep import run_sweep

    try:
        return run_sweep(resolved, run_config, out_dir, jobs=jobs, backend=backend,
                         scheduler=scheduler, swept_fields=fields, progress="auto",
                         run_timeout=run_timeout, identity=identity, append=append,
                         provenance_config=provenance_config, retry_errors=retry_errors)
    except (SweepLockedError, SweepMismatchError, OutputFolderError) as exc:
        raise CommandError(str(exc)) from None


def _check_out_dir(out_dir: Path) -> None:
    """Before any work: the output folder can be created and written (one line if not)."""
    from ballplate_cli.sweep_engine.folder import OutputFolderError, prepare_out_dir

    try:
        prepare_out_dir(out_dir)
    except OutputFolderError as exc:
        raise CommandError(str(exc)) from None


def sweep_command(config: Path, periods: str | None, grid: Sequence[str], set_: Sequence[str],
                  jobs: int | None, backend: str, scheduler: str | None, out: Path | None,
                  run_timeout: float | None = None, append: bool = False,
                  dry_run: bool = False, retry_errors: bool = False) -> int:
    """``ballplate sweep``: validate, check resources, run (or with ``dry_run`` only count)."""
    from ballplate_cli.config import load_config, load_raw_config
    from ballplate_cli.paths import safe_name
    from ballplate_cli.sweep_engine.grid import expand
    from ballplate_cli.warmup import warm_up

    with _workers_ahead(backend, jobs, not dry_run and Path(config).is_file()):
        base = load_config(config, set_)  # validates the base config (clear errors first)
        raw = load_raw_config(config, set_)
        raw.setdefault("name", base.name)
        axes = _axes(periods, grid)
        _check_common(backend, scheduler, jobs, run_timeout)
        try:
            configs = expand(raw, axes)
        except (ValueError, TypeError) as exc:
            raise CommandError(f"--grid: {exc}") from None
        resolved = resolve_all(configs, str(config))
        fields = [name for name, _ in axes]
        out_dir = Path(out) if out else Path("results") / f"{safe_name(base.name_value)}_sweep"
        base_resolved = base.resolved()
        identity = {"kind": "sweep", "base": base_resolved,
                    "axes": [[name, list(values)] for name, values in axes]}
        if dry_run:
            return _dry_run(resolved, out_dir, fields, identity, append, retry_errors)
        _check_out_dir(out_dir)
        if backend == "loky":
            _start_workers([(resolved, out_dir, fields)], jobs, retry_errors)
    warm_up(configs=resolved, load=backend == "serial")  # workers load their own loops
    try:
        with _importing_meanwhile(("pandas",) if backend != "serial" else ()):  # for the table
            df = _run(resolved, out_dir, fields, jobs, backend, scheduler, run_timeout, identity,
                      append, base_resolved, retry_errors)
    except KeyboardInterrupt as exc:  # also SIGTERM
        if not interrupt_reported():  # stopped before run_sweep could say what it kept
            raise
        return interrupt_status(exc)
    n_stable = int((df["status"] == "stable").sum())
    _echo(f"{_runs(len(df))} ({n_stable} stable) -> {out_dir / 'runs.csv'}")
    return _finish(df, out_dir, "sweep")


def _dry_run(resolved, out_dir: Path, fields, identity, append, retry_errors=False) -> int:
    from ballplate_cli.sweep_engine.folder import SweepMismatchError, check_identity
    from ballplate_cli.sweep_engine.sweep import plan_sweep

    plan = plan_sweep(resolved, out_dir, fields, retry_errors)
    line = (f"dry run: {_runs(plan.total)}; varying fields: {', '.join(plan.fields) or 'none'}; "
            f"{plan.done} already done in {out_dir}, {plan.total - plan.done} to run")
    try:
        check_identity(out_dir, identity, append)
    except SweepMismatchError as exc:
        line += f"; would stop: {exc}"
    _echo(line)
    return 0


#: The sweep's run function by name: workers can be started before this process imports it.
RUN_CONFIG = "ballplate_cli.runner:run_config"


def _start_workers_early(backend: str, jobs: int | None) -> None:
    """``loky``: start the sweep's workers before the inputs are even read, so that their
    start-up (seconds) runs while this process loads and checks them; :func:`_start_workers`
    then keeps as many as there are runs to do (none when every run is recorded, or when the
    inputs are refused) and tells them which kernels to load. A worker that was never given a
    run is stopped by a kill, at once, whenever it is not needed."""
    if backend != "loky" or (jobs is not None and jobs < 1 and jobs != -1):
        return
    from ballplate_cli.sweep_engine.pool import start_workers
    from ballplate_cli.sweep_engine.sweep import loky_workers

    start_workers(RUN_CONFIG, loky_workers(jobs))


@contextlib.contextmanager
def _workers_ahead(backend: str, jobs: int | None, start: bool) -> Iterator[None]:
    """Around the loading and checking of a command's inputs: with ``start``, the workers
    started early (:func:`_start_workers_early`), stopped at once when the inputs are refused."""
    if start:
        _start_workers_early(backend, jobs)
    try:
        yield
    except BaseException:
        if start and backend == "loky":
            from ballplate_cli.sweep_engine.pool import prepare_workers

            prepare_workers(RUN_CONFIG, (), 0)
        raise


def _start_workers(plans: Sequence[tuple[list, Path, list]], jobs: int | None,
                   retry_errors: bool, ahead: Sequence[dict] = ()) -> None:
    """``loky``: the workers the first sweep will use, started now (or kept from
    :func:`_start_workers_early`), with the runs' kernels to load, so that their start-up
    overlaps this process's own before the sweep begins. As many as the sweep would start
    (``jobs``, default the cores), never more than the runs the folders do not hold yet; none
    when every run is recorded. ``ahead``: configs of runs to come after the sweeps (a study's
    claims), whose needs the workers get ready for too."""
    from ballplate_cli.sweep_engine.pool import prepare_workers, start_workers
    from ballplate_cli.sweep_engine.sweep import loky_workers, plan_sweep
    from ballplate_cli.warmup import representative_configs

    todo = 0
    for resolved, out_dir, fields in plans:
        plan = plan_sweep(resolved, out_dir, fields, retry_errors)
        todo += plan.total - plan.done
    n = min(loky_workers(jobs), todo)
    configs = representative_configs(c for resolved, _, _ in plans for c in resolved) + list(ahead)
    kept = prepare_workers(RUN_CONFIG, configs, n)
    if kept < n:
        start_workers(RUN_CONFIG, n, configs)


def study_out_dir(st, out: Path | None, several: bool = False) -> Path:
    """The folder of study ``st``: ``out`` itself (default ``results/<study name>``), or, in a
    command of several study files, ``out/<study name>`` (default ``results/<study name>``)."""
    from ballplate_cli.paths import safe_name

    if several or not out:
        return (Path(out) if out else Path("results")) / safe_name(st.name)
    return Path(out)


def study_command(study_file: Path | Sequence[Path], jobs: int | None, backend: str,
                  scheduler: str | None, out: Path | None, run_timeout: float | None = None,
                  append: bool = False, retry_errors: bool = False) -> int:
    """``ballplate study``: sweep (+ edge refinement), figures, tables and ``report.md``.

    ``study_file`` is one study file or several: every file is checked before any run, and the
    studies then run one after the other on the same workers. ``out`` is the study's folder
    (default ``results/<study name>``); with several files, the folder that holds one folder
    per study, named by the study (default ``results``). Returns the worst exit status of the
    studies (an interruption stops at once).
    """
    from ballplate_cli.study.expansion import study_configs
    from ballplate_cli.study.spec import load_study

    files = [Path(study_file)] if isinstance(study_file, (str, Path)) else [Path(f) for f in study_file]
    if not files:
        raise CommandError("give at least one study file")
    with _workers_ahead(backend, jobs, all(f.is_file() for f in files)):
        studies = []
        for f in files:
            try:
                studies.append(load_study(f))
            except ValueError as exc:
                raise CommandError(str(exc)) from None
        several = len(files) > 1
        plans, folders = [], {}
        for f, st in zip(files, studies):
            timeout = run_timeout if run_timeout is not None else st.run_timeout
            _check_common(backend, scheduler, jobs, timeout, need_scheduler=False)  # local cluster ok
            out_dir = study_out_dir(st, out, several)
            if out_dir in folders:
                raise CommandError(f"{f}: study {st.name!r} would write to {out_dir}, as "
                                   f"{folders[out_dir]} does; give each study its own name")
            folders[out_dir] = f
            configs, fields = study_configs(st)
            plans.append((f, st, timeout, resolve_all(configs, str(f)), out_dir, fields))
        for *_, out_dir, _fields in plans:
            _check_out_dir(out_dir)
        if backend == "loky":
            from ballplate_cli.study.measures import measures_claims_may_need, with_measures

            ahead = [with_measures(r[0], needs) for _f, st, _t, r, _o, _fl in plans
                     if r and (needs := measures_claims_may_need(st))]
            _start_workers([(r, o, fl) for _f, _st, _t, r, o, fl in plans], jobs, retry_errors,
                           ahead)
    # imported once the study files are known to be good: a refused one does not load them
    from ballplate_cli.warmup import warm_up

    warm_up(configs=[c for p in plans for c in p[3]], load=backend == "serial")  # workers load their own loops
    code = 0
    for f, st, timeout, resolved, out_dir, fields in plans:
        code = _study(f, st, timeout, resolved, out_dir, fields, jobs, backend, scheduler,
                      append, retry_errors)
        if code not in (0, EXIT_UNFINISHED):  # interrupted
            return code
    return code


#: The libraries a study's tables and report use and its runs do not (about 0.8 s of imports):
#: imported while the runs go on (:func:`_importing_meanwhile`).
REPORT_LIBRARIES = ("pandas", "matplotlib.figure", "matplotlib.backends.backend_agg", "markdown_it")


@contextlib.contextmanager
def _importing_meanwhile(modules: Sequence[str]) -> Iterator[None]:
    """Import ``modules`` in a background thread while the body runs.

    The body is a sweep on workers (not ``serial``: this thread would take turns with the runs):
    this process mostly waits for their results then, so the imports the tables and report
    need next are done in that time instead of after it, when the workers would wait (and
    before the first run, when they did). Only third-party libraries, which import nothing of
    the package: the two threads may both import one of them (one waits for the other), but
    never wait on each other's half-done imports in a circle. The thread is joined when the
    body ends normally, before anything forks (a report's drawing copy must not inherit an
    import half done); after an error or an interruption it is left to end with the process. A library that fails to import here is imported again, and reports
    its error, where it is used."""
    import importlib
    import threading

    missing = [m for m in modules if m not in sys.modules]
    if not missing:
        yield
        return

    def load() -> None:
        for name in missing:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 - imported again where used, which reports it
                continue

    thread = threading.Thread(target=load, name="ballplate-report-imports", daemon=True)
    thread.start()
    yield
    thread.join()


def _study(study_file: Path, st, timeout, resolved, out_dir: Path, fields, jobs, backend,
           scheduler, append: bool, retry_errors: bool) -> int:
    """One study of :func:`study_command`, its runs resolved and its folder checked."""
    from ballplate_cli.study.expansion import refinement_configs

    identity = {"kind": "study", "base": st.base, "periods": st.periods,
                "controllers": st.controllers, "curves": [[c.n, c.d] for c in st.curves],
                "refine_edges": st.refine_edges}
    if st.grid:  # only then, so the identity of existing study folders is unchanged
        identity["grid"] = st.grid
    prov = {"study_file": str(study_file), "base": st.base}
    try:
        with _importing_meanwhile(REPORT_LIBRARIES if backend != "serial" else ()):
            df = _run(resolved, out_dir, fields, jobs, backend, scheduler, timeout, identity,
                      append, prov, retry_errors)
        extra = refinement_configs(st, df)
        if extra:
            _echo(f"refining stability edges: {len(extra)} more runs at {st.refine_edges:g} s "
                  "steps", err=True)
            resolved = resolved + resolve_all(extra, str(study_file))
            df = _run(resolved, out_dir, fields, jobs, backend, scheduler, timeout, identity,
                      append, prov, retry_errors)
    except KeyboardInterrupt as exc:  # also SIGTERM
        if not interrupt_reported():  # stopped before run_sweep could say what it kept
            raise
        return interrupt_status(exc)
    measured = _claim_measures(st, df, resolved, jobs, backend, scheduler, timeout)
    from ballplate_cli.study.report import write_study_outputs

    try:
        report = write_study_outputs(st, df, out_dir, measured=measured)
    except OSError as exc:  # a full disk or a folder made read-only after the runs
        from ballplate_cli.sweep_engine.records import os_cause

        where = exc.filename or out_dir
        raise CommandError(f"{where}: {os_cause(exc)}; every run is recorded in {out_dir}, "
                           "run the same command again to write the report") from None
    _echo(f"{_runs(len(df))} -> {out_dir / 'runs.csv'}; report: {report}")
    return _finish(df, out_dir, "study")


def _claim_measures(st, df, resolved, jobs, backend, scheduler, run_timeout) -> dict:
    """The per-run measures the study's claims need and its runs did not compute (the
    smoothness of the runs the smoothness claim compares), run on the sweep's backend: with
    ``loky`` on the workers the sweep kept (kernels loaded). Where there are none (every run
    was recorded already) or a Dask cluster would have to be started, in this process:
    cheaper for a few runs than starting workers."""
    if not st.claims or not len(df):
        return {}
    from ballplate_cli.control import registry
    from ballplate_cli.runner import run_config
    from ballplate_cli.study.measures import claim_measures
    from ballplate_cli.sweep_engine.backends import iter_results
    from ballplate_cli.sweep_engine.grid import run_id
    from ballplate_cli.sweep_engine.pool import idle_workers

    n_jobs = jobs if jobs is not None else -1
    if backend == "loky":
        n_jobs = idle_workers(run_config)
        if jobs not in (None, -1):
            n_jobs = min(n_jobs, jobs)
        if not n_jobs:
            backend = "serial"
    elif backend == "dask" and not scheduler:
        backend = "serial"

    def run_many(todo):
        return iter_results(todo, run_config, backend, n_jobs, scheduler, run_timeout)

    thesis = df[df["controller.kind"].isin(registry.thesis_kinds())]
    return claim_measures(thesis, {run_id(c): c for c in resolved}, run_many)


def show_command(run_dir: Path, run_id: str, as_json: bool = False) -> int:
    """``ballplate show``: the resolved config of one run (valid YAML) and its recorded result."""
    import yaml

    from ballplate_cli.sweep_engine.folder import find_run
    from ballplate_cli.sweep_engine.records import RECORDS_FILE, read_records

    try:
        rid, cfg = find_run(run_dir, run_id)
    except KeyError as exc:
        raise CommandError(exc.args[0]) from None
    result = None
    for rec in read_records(Path(run_dir) / RECORDS_FILE):
        if rec["run_id"] == rid:
            result = {k: v for k, v in rec.items() if k != "run_id" and "." not in k}
    if as_json:
        _echo(json.dumps({"run_id": rid, "config": cfg, "result": result}))
        return 0
    _echo(f"# run {rid} of {run_dir}: resolved config (use it with ballplate simulate)")
    _echo(yaml.safe_dump(cfg, sort_keys=False, allow_unicode=True).rstrip())
    if result is None:
        _echo("# result: not recorded yet")
    else:
        _echo("# result:")
        for k, v in result.items():
            _echo(f"#   {k}: {v}")
    return 0


def write_rerun_config(run_dir: Path, run_id: str, out: Path) -> Path:
    """Write the resolved config of a sweep run as ``out/rerun_config.yaml``; return its path."""
    import yaml

    from ballplate_cli.atomic import atomic_write_text
    from ballplate_cli.sweep_engine.folder import find_run

    try:
        rid, cfg = find_run(run_dir, run_id)
    except KeyError as exc:
        raise CommandError(exc.args[0]) from None
    cfg = dict(cfg)
    cfg["output"] = {"dir": str(out)}
    path = Path(out) / "rerun_config.yaml"
    text = f"# run {rid} of {run_dir}\n" + yaml.safe_dump(cfg, sort_keys=False, allow_unicode=True)
    atomic_write_text(path, text)
    print(f"rerun of {rid}: config in {path}", file=sys.stderr)
    return path
