"""Parameter sweeps: resilient, resumable parallel execution of many runs (:func:`run_sweep`).

A sweep is a list of fully resolved configs (usually from
:func:`ballplate_cli.sweep_engine.grid.expand`). Every run is identified by
:func:`ballplate_cli.sweep_engine.grid.run_id`, a hash of its config, so a sweep can be interrupted
(Ctrl-C, ``kill -9``, a crashed machine) and restarted with the same arguments: runs already
recorded in ``out_dir/records.jsonl`` are skipped.

Output files in ``out_dir``: ``records.jsonl`` and ``runs.csv``
(:mod:`ballplate_cli.sweep_engine.records`); ``sweep.json`` and ``configs.jsonl``
(:mod:`ballplate_cli.sweep_engine.folder`); ``provenance.json`` (:mod:`ballplate_cli.provenance`);
``.sweep.lock`` (:mod:`ballplate_cli.sweep_engine.lock`), which stops two sweeps writing into the same
directory at the same time.

Run statuses (:data:`ballplate_cli.sweep_engine.records.RUN_STATUSES`): the simulator's ``stable``,
``diverged``, ``off_plate``, ``solver_failed``; ``error`` (``run_fn`` raised), ``crashed`` (the
run killed its worker process twice) and ``timeout`` (stopped at ``run_timeout``).
:data:`UNFINISHED` lists the last three. A rerun
runs ``crashed`` and ``timeout`` runs again (:data:`RETRIED`: faults of the machine, such as a
worker killed by the OOM killer or a run slowed by load, not of the run); ``error`` runs only
with ``retry_errors``.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ballplate_cli.errors import Terminated, mark_interrupt_reported
from ballplate_cli.sweep_engine import BACKENDS
from ballplate_cli.sweep_engine.backends import iter_results
from ballplate_cli.sweep_engine.dotted import get_dotted
from ballplate_cli.sweep_engine.folder import (
    OutputFolderError,
    check_identity,
    folder_fields,
    prepare_out_dir,
    read_configs,
    record_identity,
    write_configs,
)
from ballplate_cli.sweep_engine.grid import canonical_json, run_id_of_text, varying_fields
from ballplate_cli.sweep_engine.lock import SweepLock
from ballplate_cli.sweep_engine.progress import Progress
from ballplate_cli.sweep_engine.records import (
    RECORDS_FILE,
    RETRIED,
    RUNS_FILE,
    UNFINISHED,
    RecordLog,
    build_table,
    json_value,
    read_records,
    storage_message,
    write_csv_atomic,
)

if TYPE_CHECKING:  # the table is built by records.build_table: importing the sweep needs no pandas
    import pandas as pd

__all__ = ["RETRIED", "UNFINISHED", "SweepPlan", "plan_sweep", "run_sweep", "table_value"]


def _to_retry(records: Mapping[str, Mapping], wanted: set[str],
              retry_errors: bool) -> dict[str, int]:
    """``status -> count`` of the recorded runs among ``wanted`` that a rerun runs again."""
    statuses = RETRIED + (("error",) if retry_errors else ())
    counts = dict.fromkeys(statuses, 0)
    for rid, rec in records.items():
        status = rec.get("status")
        if rid in wanted and status in counts:
            counts[status] += 1
    return {status: n for status, n in counts.items() if n}


def _unique_runs(configs: Sequence[dict], texts: dict[str, str] | None = None) -> list[tuple[int, str, dict]]:
    """(index, run id, config) of each distinct run, in order; ``texts``, when given, is filled
    with each run's canonical JSON (run id -> text), which ``configs.jsonl`` stores."""
    runs: list[tuple[int, str, dict]] = []
    seen: set[str] = set()
    for index, cfg in enumerate(configs):
        text = canonical_json(cfg)
        rid = run_id_of_text(text)
        if rid not in seen:
            seen.add(rid)
            runs.append((index, rid, cfg))
            if texts is not None:
                texts[rid] = text
    return runs


def _table_fields(configs: Sequence[dict], swept_fields: Sequence[str] | None) -> list[str]:
    """The swept fields, then every other field that varies among the runs."""
    given = list(swept_fields) if swept_fields is not None else []
    return list(dict.fromkeys([*given, *varying_fields(configs)]))


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep would do: ``total`` unique runs, ``done`` already recorded, ``fields``
    (the ``runs.csv`` columns that identify a run)."""

    total: int
    done: int
    fields: list[str]


_ABSENT = object()


def table_value(cfg: Mapping, field: str) -> Any:
    """A run's value of a table field: from its resolved config, or, where the resolved config
    leaves the field out because it is at its default (``controller.delay: 0``), that default
    (:func:`~ballplate_cli.config.config_field_value`), so a swept default is not an empty
    cell. ``None`` for a field the run does not have."""
    value = get_dotted(cfg, field, _ABSENT)
    if value is not _ABSENT:
        return value
    from ballplate_cli.config import config_field_value

    return config_field_value(cfg, field)


def loky_workers(jobs: int | None) -> int:
    """Worker processes of a ``loky`` sweep for ``jobs`` (``None`` or -1: one per core)."""
    return jobs if jobs not in (None, -1) else (os.cpu_count() or 1)


def plan_sweep(configs: Iterable[Mapping], out_dir: str | os.PathLike,
               swept_fields: Sequence[str] | None = None,
               retry_errors: bool = False) -> SweepPlan:
    """Count the runs of a sweep and those already recorded in ``out_dir`` that a run would
    skip (not those it runs again, see :data:`RETRIED`); write nothing."""
    configs = [dict(c) for c in configs]
    runs = _unique_runs(configs)
    again = RETRIED + (("error",) if retry_errors else ())
    status = {rec["run_id"]: rec.get("status")
              for rec in read_records(Path(out_dir) / RECORDS_FILE)}
    done = sum(1 for _, rid, _ in runs if rid in status and status[rid] not in again)
    return SweepPlan(total=len(runs), done=done, fields=_table_fields(configs, swept_fields))


def run_sweep(
    configs: Iterable[Mapping],
    run_fn: Callable[[dict], Mapping],
    out_dir: str | os.PathLike,
    jobs: int | None = None,
    backend: str = "loky",
    scheduler: Any = None,
    swept_fields: Sequence[str] | None = None,
    progress: bool | str = "auto",
    csv_interval: float = 10.0,
    retry_errors: bool = False,
    run_timeout: float | None = None,
    identity: Mapping | None = None,
    append: bool = False,
    provenance_config: dict | None = None,
) -> pd.DataFrame:
    """Run one simulation per config, in parallel, recording results incrementally.

    Parameters
    ----------
    configs : iterable of Mapping
        Fully resolved configs, usually from :func:`expand`. Their order is the row order of the
        table. Configs with the same :func:`run_id` are run once and give one row.
    run_fn : callable
        ``run_fn(config) -> dict`` of flat results (``status``, ``failure_time``,
        ``lsed_normalized``, ..., ``wall_time``). For the ``loky`` and ``dask`` backends it must
        be picklable by reference, i.e. a module-level function importable in the workers.
        An ``Exception`` it raises becomes a row with ``status="error"`` and
        ``error="<Type>: <message>"``; the sweep continues. A missing ``status`` defaults to
        ``"ok"``, a missing ``wall_time`` is measured around the call [s]. Non-finite floats are
        stored as null (NaN in the table).
    out_dir : path-like
        Output directory, created if needed; see the module docstring for its files.
    jobs : int, optional
        Parallel workers. Default: ``os.cpu_count()`` for ``loky``; all worker threads of the
        cluster for ``dask`` (and as many single-threaded local workers when no ``scheduler``
        is given). Ignored by ``serial``.
    backend : {"loky", "serial", "dask"}
        ``serial`` runs in this process; ``loky`` uses our own pool of worker processes
        (started with loky's process context); ``dask`` submits one future per run to a
        ``dask.distributed`` cluster. See :mod:`ballplate_cli.sweep_engine.backends` for what each
        does when a worker dies.
    scheduler : str or dask.distributed.Client, optional
        For ``dask``: scheduler address such as ``"tcp://127.0.0.1:8786"``, or an existing
        client (left open). ``None`` starts a temporary local cluster.
    swept_fields : sequence of str, optional
        Dotted fields copied into every record and table row after ``run_id``, followed by
        every other field that varies among the runs (:func:`varying_fields`), so the table
        always tells its runs apart.
    progress : bool or {"auto", "rich", "log", "off"}
        ``True``/``"auto"``: a rich progress bar when stderr is a terminal, else plain
        ``sweep: 12/40 runs done, 3.2 s elapsed, ~7.4 s remaining`` lines on stderr (every 10 %
        and at least every minute, and at the end). ``False``/``"off"``: no progress output.
    csv_interval : float, optional
        Minimum time between intermediate rewrites of ``runs.csv`` [s]; it is always written at
        the end and on interruption.
    retry_errors : bool, optional
        If true, runs recorded ``error`` are run again instead of skipped. Runs recorded
        ``crashed`` or ``timeout`` (:data:`RETRIED`) are always run again.
    run_timeout : float, optional
        Time limit of one run [s]; a run past it is stopped and recorded ``timeout``.
    identity : Mapping, optional
        What this sweep is (e.g. base config and axes). When given, a folder holding a
        different sweep is refused (:class:`~ballplate_cli.sweep_engine.folder.SweepMismatchError`)
        unless ``append``; the identity is recorded in ``sweep.json``.
    append : bool, optional
        Allow adding this sweep's runs to a folder that holds another sweep.
    provenance_config : dict, optional
        When given, ``provenance.json`` is written with this (base) config.

    Returns
    -------
    pandas.DataFrame
        This sweep's table: columns ``run_id``, the swept fields, ``status``,
        ``failure_time``, ``lsed_normalized``, the other result keys in order of first
        appearance (including ``error``), and ``wall_time``; one row per unique run, in
        expansion order. ``runs.csv`` holds these rows and those of every other sweep in the
        folder (``append``), with the fields of all of them; for a folder of one sweep the
        two are the same.

    Raises
    ------
    KeyboardInterrupt
        Re-raised after a clean stop: finished runs are kept in ``records.jsonl``, ``runs.csv``
        is written, in-flight runs are abandoned and a resume hint is printed. Calling again
        with the same arguments resumes.
    SweepLockedError
        If another process is running a sweep into ``out_dir``.
    SweepMismatchError
        If ``out_dir`` holds a different sweep and ``append`` is false.
    OutputFolderError
        One line naming the path and the cause: ``out_dir`` is not a folder, cannot be created
        or written, fills up or turns read-only (with how many runs are kept), or is deleted or
        moved during the sweep.
    ValueError
        On an unknown backend or progress mode, or a non-positive ``run_timeout``.

    Notes
    -----
    Resume: records already in ``records.jsonl`` whose ``run_id`` belongs to ``configs`` are
    not run again; for duplicated ids the last record wins. Records of other configs are kept
    in the log and shown in ``runs.csv``, not in the returned table. A lost worker costs only its run (retried once, then
    ``crashed``); a lost Dask scheduler stops the sweep like an interruption; rerun to resume.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if jobs is not None and (not isinstance(jobs, int) or jobs == 0 or jobs < -1):
        raise ValueError(f"jobs must be a positive integer or -1, got {jobs!r}")
    if run_timeout is not None and not (isinstance(run_timeout, (int, float))
                                        and 0 < run_timeout < float("inf")):
        raise ValueError(f"run_timeout must be a positive number of seconds, got {run_timeout!r}")
    configs = [dict(c) for c in configs]
    out_dir = prepare_out_dir(out_dir)
    fields = _table_fields(configs, swept_fields)
    texts: dict[str, str] = {}
    runs = _unique_runs(configs, texts)

    if backend == "serial":
        n_jobs, jobs_label = 1, "1"
    elif backend == "loky":
        n_jobs = loky_workers(jobs)
        jobs_label = str(n_jobs)
    else:
        n_jobs = jobs if jobs is not None else -1
        jobs_label = "all cluster threads" if n_jobs == -1 else str(n_jobs)

    records_path = out_dir / RECORDS_FILE
    runs_path = out_dir / RUNS_FILE
    lock = SweepLock(out_dir)
    try:
        lock.__enter__()
    except OSError as exc:
        raise OutputFolderError(storage_message(exc, out_dir)) from None
    try:
        try:
            if identity is not None:
                check_identity(out_dir, identity, append)
                record_identity(out_dir, identity, fields)
            if provenance_config is not None:
                from ballplate_cli.provenance import write_provenance

                write_provenance(out_dir, provenance_config)
            write_configs(out_dir, runs, texts)
            records: dict[str, dict] = {}
            for rec in read_records(records_path, repair=True):
                records[rec["run_id"]] = rec
            view = _FolderView(out_dir, runs, fields, records)
            log = RecordLog(records_path)
        except OSError as exc:  # nothing run yet: the folder cannot take the sweep's files
            where = exc.filename if isinstance(exc.filename, str) else out_dir
            raise OutputFolderError(storage_message(exc, where)) from None
        retried = _to_retry(records, {rid for _, rid, _ in runs}, retry_errors)
        records = {k: v for k, v in records.items() if v.get("status") not in RETRIED
                   and not (retry_errors and v.get("status") == "error")}
        todo = [run for run in runs if run[1] not in records]
        kept_errors = sum(1 for _, rid, _ in runs
                          if records.get(rid, {}).get("status") == "error")
        reporter = Progress(progress, total=len(runs), done=len(runs) - len(todo))
        reporter.start(len(todo), backend, jobs_label, workers=n_jobs if n_jobs > 0 else 1,
                       retried=retried, kept_errors=kept_errors)
        last_csv = time.monotonic()
        results = iter_results(todo, run_fn, backend, n_jobs, scheduler, run_timeout,
                               notify=reporter.note)
        try:
            for _index, rid, result in results:
                cfg = configs[_index]
                record = {"run_id": rid}
                for field in fields:
                    record[field] = json_value(table_value(cfg, field))
                for key, value in result.items():
                    if key not in record:
                        record[key] = value
                _stored(records_path, log.append, record)
                records[rid] = view.logged[rid] = record
                reporter.advance(record.get("status"), record.get("wall_time"))
                if time.monotonic() - last_csv >= csv_interval:
                    _stored(runs_path, write_csv_atomic, view.table(), runs_path)
                    last_csv = time.monotonic()
            results.close()
            log.close()
            table = build_table(runs, records, fields)
            _stored(runs_path, write_csv_atomic, view.table(), runs_path)
        except BaseException as exc:
            reporter.stop()
            results.close()
            log.close()
            storage = isinstance(exc, OutputFolderError)
            if storage and not out_dir.is_dir():  # the folder is lost: nothing to write into
                raise
            for rec in read_records(records_path):
                records.setdefault(rec["run_id"], rec)
                view.logged[rec["run_id"]] = rec
            try:
                write_csv_atomic(view.table(), runs_path)
            except OSError:
                if not storage:  # a full disk may refuse the table too: the log is kept
                    raise
            n_done = sum(1 for _, rid, _ in runs if rid in records)
            if storage:  # one line, said by the CLI: the cause, what was kept, how to go on
                raise OutputFolderError(
                    f"{exc}; {n_done}/{len(runs)} runs are recorded and kept; run the same "
                    "command again to resume once the cause is fixed") from None
            what = ("terminated" if isinstance(exc, Terminated) else "interrupted"
                    if isinstance(exc, KeyboardInterrupt) else "aborted")
            mark_interrupt_reported()  # the CLI prints no second line for this interrupt
            print(
                f"sweep {what}: {n_done}/{len(runs)} runs recorded in {records_path}. "
                "Run the same command again to resume; recorded runs are skipped.",
                file=sys.stderr,
                flush=True,
            )
            raise
        reporter.finish(out_dir)
    finally:
        lock.__exit__(None, None, None)
    return table


class _FolderView:
    """``runs.csv``: every run recorded in the folder, also those of the other sweeps appended
    to it (``--append``), in the order their configs were first written; columns: the fields of
    every sweep in the folder (this one's first).

    ``logged`` holds the last record of each run in ``records.jsonl``; the sweep adds to it.
    """

    def __init__(self, out_dir: Path, runs: Sequence[tuple[int, str, dict]],
                 fields: Sequence[str], logged: Mapping[str, dict]):
        self.configs = read_configs(out_dir)
        for _, rid, cfg in runs:
            self.configs.setdefault(rid, cfg)
        self.fields = list(dict.fromkeys([*fields, *folder_fields(out_dir)]))
        self.logged = dict(logged)

    def table(self) -> pd.DataFrame:
        runs = [(i, rid, cfg) for i, (rid, cfg) in enumerate(self.configs.items())]
        # runs recorded without a config (a folder of an older version): at the end
        runs += [(len(runs) + i, rid, {}) for i, rid in
                 enumerate(r for r in self.logged if r not in self.configs)]
        dotted = (k for rec in self.logged.values() for k in rec if "." in k)
        return build_table(runs, self.logged, list(dict.fromkeys([*self.fields, *dotted])))


def _stored(path: Path, write: Callable, *args: Any) -> None:
    """``write(*args)``, a writer of the sweep file ``path``; an ``OSError`` (full disk,
    read-only folder) becomes :class:`OutputFolderError` naming the path and the cause."""
    try:
        write(*args)
    except OSError as exc:
        raise OutputFolderError(storage_message(exc, path)) from None
