"""Stability edges in T_r by a coarse grid and bisection (``ballplate edge``).

A run is *stable* when :func:`ballplate_cli.runner.run_config` reports ``status == "stable"``.
Stability need not be monotone in T_r (the trifolium's sliding-mode edge is not), so every
change of stability between neighbouring points of a coarse grid is bisected until its bracket
is shorter than ``tol``. All brackets are bisected together, their midpoints run in parallel.
Changes that a coarse interval hides (two changes inside one interval) are not seen, so the
result is the *stability edge* (every evaluated period above it is stable) and the stable runs
seen below it, not the fastest stable period: a stable island inside one coarse interval (the
trifolium's sliding-mode runs at 3.55-3.58 s, below an edge at 3.74 s) is missed unless the
periods below the edge are scanned at a finer step (``scan_below``, ``ballplate edge
--scan-below``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ballplate_cli.study.summary import stability_edges
from ballplate_cli.sweep_engine.periods import with_period


@dataclass
class EdgeResult:
    """What :func:`find_edges` found: the stability edge, the changes it bisected, and the
    stable islands it saw below the edge.

    The *stability edge* is the smallest evaluated T_r above which every evaluated run is
    stable; the true edge lies in ``(last_unstable, edge]``. Below ``last_unstable`` only the
    coarse grid, the bisections and (with ``scan_step``) a scan were run: stable periods between
    those points are not seen, so ``islands`` and ``fastest_stable_found`` are lower bounds on
    what is stable there, not an exhaustive search.

    Attributes
    ----------
    transitions : list of dict
        One per stability change seen on the coarse grid: ``lower``/``upper`` [s] (the final
        bracket, ``upper - lower <= tol``), ``stable_below`` and ``stable_above`` (bool),
        ``status_below`` and ``status_above`` (the run statuses at the bracket ends).
    edge : float
        Smallest evaluated X such that every evaluated run with T_r >= X is stable [s] (NaN when
        the slowest run is unstable; ``lo`` when every run is stable).
    last_unstable : float
        Largest evaluated unstable T_r [s] (NaN when every run is stable): the lower end of the
        edge's bracket.
    fastest_stable_found : float
        Smallest evaluated T_r whose run is stable [s] (NaN when none is). Faster stable
        periods may exist between the evaluated ones.
    islands : list of dict
        Stable runs below the edge, grouped where they are neighbours among the evaluated
        periods: ``lower``/``upper`` (smallest/largest stable period of the group [s]) and
        ``runs`` (how many).
    step : float
        Coarse grid step [s].
    scan_step : float or None
        Step of the scan of the periods below the edge [s] (``None``: no scan).
    runs : dict
        Every evaluated period [s] -> status.
    """

    transitions: list[dict]
    edge: float
    last_unstable: float
    fastest_stable_found: float
    islands: list[dict]
    step: float
    scan_step: float | None = None
    runs: dict[float, str] = field(default_factory=dict)

    @property
    def below_edge_search(self) -> str:
        """How the periods below the edge were searched: ``"scan"`` or ``"coarse_grid"``."""
        return "scan" if self.scan_step is not None else "coarse_grid"

    def as_dict(self) -> dict:
        """JSON-ready form (NaN -> ``None``; periods [s])."""
        edge = _nan_none(self.edge)
        bracket = None if edge is None else {"lower": _nan_none(self.last_unstable),
                                             "upper": edge}
        return {"edge": edge, "edge_bracket": bracket,
                "below_edge": {"search": self.below_edge_search,
                               "step": self.scan_step if self.scan_step is not None else self.step,
                               "exhaustive": False, "islands": self.islands},
                "fastest_stable_found": _nan_none(self.fastest_stable_found),
                "transitions": self.transitions,
                "runs": [{"period": p, "status": s} for p, s in sorted(self.runs.items())]}


def _nan_none(v: float):
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def stable_islands(runs: dict[float, str], below: float) -> list[dict]:
    """Groups of neighbouring stable runs among the evaluated periods below ``below``.

    Parameters
    ----------
    runs : dict
        Evaluated period [s] -> status.
    below : float
        Only periods strictly below it [s] are grouped (``math.inf``: all periods).

    Returns
    -------
    list of dict
        ``lower``, ``upper`` (smallest and largest stable period of the group [s]) and
        ``runs``, in increasing period.
    """
    islands: list[dict] = []
    current: list[float] = []
    for p in sorted(runs):
        if p >= below:
            break
        if runs[p] == "stable":
            current.append(p)
        elif current:
            islands.append(current)
            current = []
    if current:
        islands.append(current)
    return [{"lower": g[0], "upper": g[-1], "runs": len(g)} for g in islands]


def _evaluate(raw: dict, periods: Sequence[float], run: Callable[[dict], dict], jobs: int
              ) -> list[str]:
    cfgs = [with_period(raw, p) for p in periods]
    if jobs <= 1 or len(cfgs) <= 1:
        return [run(c)["status"] for c in cfgs]
    from joblib import Parallel, delayed

    out = Parallel(n_jobs=jobs)(delayed(run)(c) for c in cfgs)
    return [m["status"] for m in out]


def coarse_grid(lo: float, hi: float, step: float) -> list[float]:
    """lo, lo + step, ..., hi (hi always included) [s]."""
    if not (0 < lo < hi) or step <= 0:
        raise ValueError(f"need 0 < lo < hi and step > 0, got lo={lo}, hi={hi}, step={step}")
    k = int(math.floor((hi - lo) / step + 1e-9))
    grid = [round(lo + i * step, 12) for i in range(k + 1)]
    if hi - grid[-1] > 1e-9:
        grid.append(hi)
    return grid


def find_edges(raw: dict, lo: float, hi: float, tol: float = 0.01, step: float = 0.25,
               run: Callable[[dict], dict] | None = None, jobs: int = 1,
               max_rounds: int = 60, scan_below: float | None = None) -> EdgeResult:
    """Locate the stability changes of ``raw`` (a config dict) for T_r in [lo, hi].

    Parameters
    ----------
    raw : dict
        Simulation config (``setpoint.period`` is overwritten; ``duration`` follows it).
    lo, hi : float
        Period range [s].
    tol : float
        Final bracket width [s].
    step : float
        Coarse grid step [s].
    run : callable, optional
        Config dict -> metrics dict with ``status`` (default :func:`ballplate_cli.runner.run_config`).
    jobs : int
        Parallel runs (joblib processes).
    max_rounds : int
        Most bisection rounds.
    scan_below : float, optional
        When given, also run every period from ``lo`` up to the edge's bracket at this step
        [s] (the whole range when the slowest period is unstable), so that stable islands
        below the edge at least that wide are found.

    Returns
    -------
    EdgeResult
    """
    if tol <= 0:
        raise ValueError(f"tol must be > 0, got {tol}")
    if scan_below is not None and not scan_below > 0:
        raise ValueError(f"scan_below must be > 0, got {scan_below}")
    if run is None:
        from ballplate_cli.runner import run_config as run
    grid = coarse_grid(lo, hi, step)
    runs = dict(zip(grid, _evaluate(raw, grid, run, jobs)))
    brackets = [(a, b) for a, b in zip(grid[:-1], grid[1:])
                if (runs[a] == "stable") != (runs[b] == "stable")]
    for _ in range(max_rounds):
        open_ = [(a, b) for a, b in brackets if b - a > tol]
        if not open_:
            break
        mids = [round((a + b) / 2, 12) for a, b in open_]
        runs.update(zip(mids, _evaluate(raw, mids, run, jobs)))
        new = [br for br in brackets if br[1] - br[0] <= tol]
        for (a, b), m in zip(open_, mids):
            same_as_a = (runs[m] == "stable") == (runs[a] == "stable")
            new.append((m, b) if same_as_a else (a, m))
        brackets = sorted(new)
    transitions = [{"lower": a, "upper": b, "stable_below": runs[a] == "stable",
                    "stable_above": runs[b] == "stable", "status_below": runs[a],
                    "status_above": runs[b]} for a, b in brackets]
    e = _stability(runs)
    if scan_below is not None:
        top = hi if math.isnan(e["edge"]) else e["last_unstable"]
        if not math.isnan(top):
            scan = coarse_grid(lo, top, scan_below) if top > lo else [lo]
            todo = [p for p in scan if not any(abs(p - q) < 1e-9 for q in runs)]
            runs.update(zip(todo, _evaluate(raw, todo, run, jobs)))
            e = _stability(runs)  # the scan lies below the bracket: the edge is unchanged
    below = math.inf if math.isnan(e["edge"]) else e["edge"]
    return EdgeResult(transitions, e["edge"], e["last_unstable"], e["fastest_stable"],
                      stable_islands(runs, below), step, scan_below, runs)


def _stability(runs: dict[float, str]) -> dict[str, float]:
    periods = sorted(runs)
    return stability_edges(periods, [runs[p] == "stable" for p in periods])
