"""Stability edges in T_r by a coarse grid and bisection (``ballplate edge``).

A run is *stable* when :func:`ballplate_cli.runner.run_config` reports ``status == "stable"``.
Stability need not be monotone in T_r (the trifolium's sliding-mode edge is not), so every
change of stability between neighbouring points of a coarse grid is bisected until its bracket
is shorter than ``tol``. All brackets are bisected together, their midpoints run in parallel.
Changes that a coarse interval hides (two changes inside one interval) are not seen: refine the
grid step to find them.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass
class EdgeResult:
    """Stability changes in T_r and the fastest stable period.

    Attributes
    ----------
    transitions : list of dict
        One per stability change: ``lower``/``upper`` [s] (the final bracket, ``upper - lower
        <= tol``), ``stable_below`` and ``stable_above`` (bool), ``status_below`` and
        ``status_above`` (the run statuses at the bracket ends).
    fastest_stable : float
        Smallest T_r found stable [s] (NaN when none is).
    edge : float
        Smallest X such that every evaluated run with T_r >= X is stable [s] (NaN when the
        slowest run is unstable).
    runs : dict
        Every evaluated period -> status.
    """

    transitions: list[dict]
    fastest_stable: float
    edge: float
    runs: dict[float, str] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"transitions": self.transitions, "fastest_stable": _nan_none(self.fastest_stable),
                "edge": _nan_none(self.edge),
                "runs": [{"period": p, "status": s} for p, s in sorted(self.runs.items())]}


def _nan_none(v: float):
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def with_period(raw: dict, period: float) -> dict:
    """A copy of ``raw`` at T_r = ``period`` [s] (``duration`` follows the period)."""
    cfg = copy.deepcopy(raw)
    cfg.setdefault("setpoint", {})["period"] = float(period)
    if cfg.get("duration") is not None:
        cfg["duration"] = None  # follow the period (4 periods), as the sweeps do
    return cfg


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
               max_rounds: int = 60) -> EdgeResult:
    """Locate every stability change of ``raw`` (a config dict) for T_r in [lo, hi].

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
    """
    if tol <= 0:
        raise ValueError(f"tol must be > 0, got {tol}")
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
    periods = np.array(sorted(runs))
    stable = np.array([runs[p] == "stable" for p in periods])
    fastest = float(periods[stable].min()) if stable.any() else math.nan
    if not stable[-1]:
        edge = math.nan
    elif stable.all():
        edge = float(periods[0])
    else:
        last_unstable = periods[~stable].max()
        edge = float(periods[periods > last_unstable].min())
    return EdgeResult(transitions, fastest, edge, runs)
