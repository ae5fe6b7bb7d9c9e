"""Sweeps and LSED studies: the public API of ``ballplate_cli.study``.

Sweeps (any base config over any axes):
:func:`parse_periods`, :func:`parse_grid`, :func:`expand`, :func:`run_id`, :func:`run_sweep`,
:func:`read_records`. Studies (thesis Chapter 4 and Appendix A): :func:`load_study`,
:func:`study_configs`, :func:`refinement_configs`, :func:`summarize`, :func:`evaluate_claims`,
:func:`write_study_outputs`.

Modules, one concept each: ``dotted`` (nested field access), ``periods`` (the period parser),
``grid`` (expansion and run identity), ``records`` (``records.jsonl`` and ``runs.csv``),
``lock`` (one sweep per folder), ``backends`` (serial/loky/dask execution), ``progress``,
``sweep`` (:func:`run_sweep`), ``curves`` (rose names), ``spec`` (study files), ``expansion``
(study -> runs), ``summary``, ``claims``, ``report`` (study outputs).
"""

#: Accepted values of ``run_sweep(backend=...)`` and ``--backend`` (the execution is in
#: ``backends``). Defined here, in the package's light module, so that the command line names
#: them in its help without importing the sweep machinery.
BACKENDS = ("serial", "loky", "dask")

#: Where each public name lives (imported on first access, PEP 562, so that a worker
#: process importing one submodule does not pay for pandas/matplotlib of the others).
_WHERE = {
    "Curve": "spec",
    "EDGE_TOLERANCE": "claims",
    "RECORDS_FILE": "records",
    "REFERENCE_PERIOD": "summary",
    "ROSE_NAMES": "curves",
    "RUNS_FILE": "records",
    "SWEPT_FIELDS": "expansion",
    "Study": "spec",
    "SweepLockedError": "lock",
    "canonical_json": "grid",
    "curve_name": "curves",
    "deep_merge": "dotted",
    "evaluate_claims": "claims",
    "expand": "grid",
    "get_dotted": "dotted",
    "load_study": "spec",
    "parse_grid": "grid",
    "parse_periods": "periods",
    "read_records": "records",
    "refinement_configs": "expansion",
    "run_id": "grid",
    "run_sweep": "sweep",
    "set_dotted": "dotted",
    "slugify": "curves",
    "stability_edges": "summary",
    "study_configs": "expansion",
    "study_from_dict": "spec",
    "summarize": "summary",
    "swept_fields": "expansion",
    "varying_fields": "grid",
    "write_study_outputs": "report",
}

__all__ = sorted([*_WHERE, "BACKENDS"])


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        value = getattr(importlib.import_module(f"ballplate_cli.study.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ballplate_cli.study' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
