"""The sweep engine: any base config over any axes, run in parallel, recorded, resumable.

It knows nothing of studies (:mod:`ballplate_cli.study` builds on it). Public API:
:func:`parse_periods`, :func:`parse_grid`, :func:`expand`, :func:`run_id`, :func:`run_sweep`,
:func:`read_records`.

Modules, one concept each: ``dotted`` (nested field access), ``periods`` (the period parser),
``grid`` (expansion and run identity), ``guard`` (validate, resolve and refuse over-limit runs),
``records`` (``records.jsonl`` and ``runs.csv``), ``folder`` (an output folder's identity and
contents), ``lock`` (one sweep per folder), ``pool`` and ``worker`` (the process pool),
``backends`` (serial/loky/dask execution), ``progress``, ``sweep`` (:func:`run_sweep`).
"""

from ballplate_cli.lazy_exports import lazy_exports

#: Accepted values of ``run_sweep(backend=...)`` and ``--backend`` (the execution is in
#: ``backends``). Defined here, in the package's light module, so that the command line names
#: them in its help without importing the sweep machinery.
BACKENDS = ("serial", "loky", "dask")

#: Where each public name lives (imported on first access, PEP 562, so that a worker
#: process importing one submodule does not pay for pandas of the others).
_WHERE = {
    "RECORDS_FILE": "records",
    "RUNS_FILE": "records",
    "SweepLockedError": "lock",
    "canonical_json": "grid",
    "deep_merge": "dotted",
    "expand": "grid",
    "get_dotted": "dotted",
    "parse_grid": "grid",
    "parse_periods": "periods",
    "read_records": "records",
    "run_id": "grid",
    "run_sweep": "sweep",
    "set_dotted": "dotted",
    "varying_fields": "grid",
}

__all__ = sorted([*_WHERE, "BACKENDS"])


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
