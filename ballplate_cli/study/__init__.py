"""LSED studies (thesis Chapter 4 and Appendix A, and the studies beyond it), built on the sweep
engine (:mod:`ballplate_cli.sweep_engine`). Public API: :func:`load_study`, :func:`study_configs`,
:func:`refinement_configs`, :func:`summarize`, :func:`evaluate_claims`,
:func:`write_study_outputs`.

Modules, one concept each: ``curves`` (rose names), ``spec`` (study files), ``expansion``
(study -> runs), ``summary``, ``claims``, ``measures`` (per-run measures a claim needs),
``edge`` and ``tune`` (searches over sweeps), ``frontier``, ``grid_summary`` and
``grid_report`` (grid studies), ``report`` and ``report_html`` (study outputs), ``commands``
(the ``sweep`` and ``study`` commands).
"""

from ballplate_cli.lazy_exports import lazy_exports

#: Where each public name lives (imported on first access, PEP 562, so that importing one
#: submodule does not pay for pandas/matplotlib of the others).
_WHERE = {
    "Curve": "spec",
    "EDGE_TOLERANCE": "claims",
    "REFERENCE_PERIOD": "summary",
    "ROSE_NAMES": "curves",
    "SWEPT_FIELDS": "expansion",
    "Study": "spec",
    "curve_name": "curves",
    "evaluate_claims": "claims",
    "load_study": "spec",
    "refinement_configs": "expansion",
    "slugify": "curves",
    "stability_edges": "summary",
    "study_configs": "expansion",
    "study_from_dict": "spec",
    "summarize": "summary",
    "swept_fields": "expansion",
    "write_study_outputs": "report",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
