"""Per-run measures a study's claims need, measured for just the runs they use.

A sweep's runs compute the standard columns of ``runs.csv`` and what their configs'
``metrics.measures`` ask for (:mod:`ballplate_cli.config.measures`), nothing more. A claim
that needs more of a few runs says which (:func:`ballplate_cli.study.claims.measures_needed`:
the smoothness claim compares three runs, the quadrifolium at T_r = 6 s, one per controller);
:func:`claim_measures` runs just those runs again with the measures added to their configs'
``metrics.measures`` and returns the values for
:func:`ballplate_cli.study.claims.evaluate_claims`. The simulation is deterministic (the same
config gives the same trajectory), so these are the values the runs would have recorded had
their configs asked for them; a re-run whose status or normalized LSED is not the recorded one
(a folder written by another version) is reported and its values are not used.

The values go into the claims only: ``runs.csv`` keeps the columns the runs' configs asked for.
"""

from __future__ import annotations

import copy
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["claim_measures", "measures_claims_may_need", "serial_runs", "with_measures"]

#: ``todo -> results``: runs ``[(index, run_id, config), ...]``, yields ``(index, run_id, result)``.
RunMany = Callable[[Sequence[tuple[int, str, dict]]], Iterable[tuple[int, str, dict]]]

#: Largest relative difference of the normalized LSED between the recorded run and its re-run
#: (rounding differences between machines are ~2e-10 relative).
LSED_RTOL = 1e-6


def measures_claims_may_need(study) -> tuple[str, ...]:
    """The per-run measures ``study``'s claims may ask for once its runs are done, known before
    them (a superset of :func:`ballplate_cli.study.claims.measures_needed`): smoothness when it
    has claims and the quadrifolium, whose runs the smoothness claim compares. The sweep's
    workers get ready for them meanwhile."""
    from ballplate_cli.analysis.smoothness import CLAIM_CURVE
    from ballplate_cli.config.measures import SMOOTHNESS

    if not study.claims or not any((c.n, c.d) == CLAIM_CURVE for c in study.curves):
        return ()
    return (SMOOTHNESS,)


def with_measures(cfg: Mapping, names: Sequence[str]) -> dict:
    """A copy of the resolved config ``cfg`` whose ``metrics.measures`` also lists ``names``."""
    out = copy.deepcopy(dict(cfg))
    metrics = out.setdefault("metrics", {})
    have = list(metrics.get("measures") or ["lsed"])
    metrics["measures"] = have + [n for n in names if n not in have]
    return out


def serial_runs(todo: Sequence[tuple[int, str, dict]]) -> Iterable[tuple[int, str, dict]]:
    """Run ``todo`` in this process (:func:`ballplate_cli.runner.run_config`)."""
    from ballplate_cli.runner import run_config
    from ballplate_cli.sweep_engine.backends import iter_results

    return iter_results(todo, run_config, "serial", 1)


def _echo(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _same_run(row: pd.Series, result: Mapping) -> bool:
    """Does the re-run reproduce the recorded run (status, normalized LSED)?"""
    if result.get("status") != row.get("status"):
        return False
    a, b = result.get("lsed_normalized"), row.get("lsed_normalized")
    import pandas as pd

    a = math.nan if a is None else float(a)
    b = math.nan if b is None or pd.isna(b) else float(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=LSED_RTOL, abs_tol=0.0)


def claim_measures(df: pd.DataFrame, configs: Mapping[str, Mapping],
                   run_many: RunMany | None = None,
                   echo: Callable[[str], None] = _echo) -> dict[str, dict]:
    """The per-run measures the claims need of the runs of ``df`` that ``df`` lacks.

    Parameters
    ----------
    df : DataFrame
        The runs table the claims are evaluated on (with ``run_id``).
    configs : mapping
        ``run_id -> resolved config`` of (at least) the runs of ``df``; a run without one is
        not measured.
    run_many : callable, optional
        Runs ``[(index, run_id, config), ...]`` and yields ``(index, run_id, result)``; the
        study passes its sweep's backend (the workers of the sweep, kept for it, have the
        kernels loaded). Default: :func:`serial_runs`.
    echo : callable
        Receives one line per run whose re-run could not be used.

    Returns
    -------
    dict
        ``run_id -> {column: value}`` for :func:`ballplate_cli.study.claims.evaluate_claims`
        (``measured``); empty when nothing is needed.
    """
    from ballplate_cli.config.measures import result_keys
    from ballplate_cli.study.claims import measures_needed

    needs = measures_needed(df)
    todo = [(i, rid, with_measures(configs[rid], names))
            for i, (rid, names) in enumerate(needs.items()) if rid in configs]
    if not todo:
        return {}
    rows = {str(r["run_id"]): r for _, r in df[df["run_id"].astype(str).isin(needs)].iterrows()}
    out: dict[str, dict] = {}
    for _, rid, result in (run_many or serial_runs)(todo):
        keys = [k for name in needs[rid] for k in result_keys(name)]
        if not _same_run(rows[rid], result):
            echo(f"claims: run {rid} measured again for {', '.join(needs[rid])} gave "
                 f"status {result.get('status')} and normalized LSED "
                 f"{result.get('lsed_normalized')}, not the recorded {rows[rid].get('status')} "
                 f"and {rows[rid].get('lsed_normalized')}; its {', '.join(needs[rid])} is "
                 "left out of the claims")
            continue
        out[rid] = {k: result.get(k) for k in keys}
    return out
