"""Tuning numeric config fields with Optuna (``ballplate tune``).

Every trial sets the tuned fields in the base config, runs it at every period of ``--periods``
through :func:`ballplate_cli.runner.run_config` (the periods of one trial in parallel with
joblib), and reduces the runs to one objective (minimized):

``mean_lsed``
    Mean steady-state normalized LSED (2.4) over the periods [m]; an unstable run counts as
    ``UNSTABLE_LSED`` (1 m, far above any stable run).
``max_lsed``
    The largest of those [m].
``fastest_stable_period``
    The stability edge over the period grid: the smallest T_r such that every period >= it is
    stable [s] (``max(periods) + 1`` when the slowest period is unstable).

Effort can be weighed against it (``--effort-weight W``, default 0): the trial minimizes
``objective + W * mean_torque_rms``, where ``mean_torque_rms`` is the mean over the periods of
each run's ``torque_rms`` [N m] (RMS applied torque over the whole run, both axes pooled;
:func:`ballplate_cli.runner.effort_metrics`); a run that is not stable counts its
``peak_torque`` instead, so failing early never looks cheap. ``W`` is in the objective's unit
per N m: with ``mean_lsed`` [m], ``W = 0.01`` makes 0.1 N m of RMS torque worth 1 mm of
normalized LSED. With ``W = 0`` the objective is exactly the unweighted one (the effort is
recorded in ``trials.csv`` either way).

Search space: a scalar field is sampled in ``[lo, hi]`` (``--param FIELD=lo:hi``) or, without
bounds, in ``[default / 100, default * 100]``; on a log scale when both bounds are > 0 and
``hi / lo >= 10``, otherwise uniformly (an int default samples integers). A list field (the LQR
weight ``controller.gains.Q``, 5 diagonal entries) is tuned as one log10 factor *per entry*
applied to the default entry, factor 10^f with f in [log10 lo, log10 hi] (default
[-2, 2]): entries differ by eight orders of magnitude in (3.14), so their bounds are relative.
Bounds are widened to contain the default, because the default (the thesis's values) is
enqueued as the first trial: the best result is never worse than the thesis.

Trials run one after another with a seeded TPE sampler, so a given seed gives the same trials
whatever ``--jobs`` is. The study lives in ``OUT/study.db`` (Optuna RDB storage, SQLite); rerunning
the same command continues it up to ``--trials`` (a resumed study is not bit-identical to an
uninterrupted one: the sampler restarts from its seed).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ballplate_cli.sweep_engine.dotted import get_dotted, set_dotted
from ballplate_cli.sweep_engine.periods import with_period

OBJECTIVES = ("mean_lsed", "max_lsed", "fastest_stable_period")
#: LSED [m] an unstable run counts as in mean_lsed / max_lsed.
UNSTABLE_LSED = 1.0
STUDY_NAME = "tune"


@dataclass(frozen=True)
class ParamSpec:
    """One tuned field: dotted path, bounds, scale, and its default value."""

    path: str
    lo: float
    hi: float
    log: bool
    default: float | list[float]
    integer: bool = False

    @property
    def vector(self) -> bool:
        return isinstance(self.default, list)

    def names(self) -> list[str]:
        """Optuna parameter names (``path[i]`` per entry of a list field, as log10 factors)."""
        if self.vector:
            return [f"{self.path}[{i}]:log10_factor" for i in range(len(self.default))]
        return [self.path]

    def default_params(self) -> dict[str, float]:
        if self.vector:
            return {n: 0.0 for n in self.names()}
        return {self.path: self.default}

    def suggest(self, trial) -> float | list[float]:
        if self.vector:
            lo, hi = math.log10(self.lo), math.log10(self.hi)
            f = [trial.suggest_float(n, lo, hi) for n in self.names()]
            return [d * 10.0**fi for d, fi in zip(self.default, f)]
        if self.integer:
            return trial.suggest_int(self.path, int(self.lo), int(self.hi), log=self.log)
        return trial.suggest_float(self.path, self.lo, self.hi, log=self.log)

    def value_from(self, params: dict) -> float | list[float]:
        if self.vector:
            return [d * 10.0 ** params[n] for d, n in zip(self.default, self.names())]
        return params[self.path]


def parse_param(spec: str, resolved: dict) -> ParamSpec:
    """``FIELD`` or ``FIELD=lo:hi`` -> :class:`ParamSpec` (defaults from the resolved config)."""
    path, _, bounds = spec.partition("=")
    path = path.strip()
    try:
        default = get_dotted(resolved, path)
    except (KeyError, TypeError):
        raise ValueError(f"--param {spec}: unknown config field {path!r}") from None
    vector = isinstance(default, list)
    if vector:
        if not default or not all(isinstance(v, (int, float)) and v > 0 for v in default):
            raise ValueError(f"--param {spec}: a list field must hold positive numbers "
                             "(tuned as log factors per entry)")
        default = [float(v) for v in default]
    elif isinstance(default, bool) or not isinstance(default, (int, float)):
        raise ValueError(f"--param {spec}: field {path!r} is not numeric (value {default!r})")
    if bounds:
        try:
            lo, hi = (float(v) for v in bounds.split(":"))
        except ValueError:
            raise ValueError(f"--param {spec}: bounds must be lo:hi numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"--param {spec}: need finite lo < hi, got {lo}:{hi}")
    elif vector:
        lo, hi = 0.01, 100.0
    elif default > 0:
        lo, hi = default / 100.0, default * 100.0
    else:
        raise ValueError(f"--param {spec}: default {default!r} is not > 0, give bounds lo:hi")
    if vector:
        if lo <= 0:
            raise ValueError(f"--param {spec}: factor bounds of a list field must be > 0")
        lo, hi = min(lo, 1.0), max(hi, 1.0)
        return ParamSpec(path, lo, hi, True, default)
    lo, hi = min(lo, default), max(hi, default)
    integer = isinstance(default, int)
    log = lo > 0 and hi / lo >= 10
    return ParamSpec(path, lo, hi, log, default, integer)


def apply_params(raw: dict, specs: Sequence[ParamSpec], params: dict) -> dict:
    """The base config with every tuned field set from Optuna ``params``."""
    cfg = copy.deepcopy(raw)
    for s in specs:
        cfg = set_dotted(cfg, s.path, s.value_from(params))
    return cfg


def evaluate(cfg: dict, periods: Sequence[float], run: Callable[[dict], dict] | None = None,
             parallel=None) -> dict:
    """Run ``cfg`` at every period; return mean/max LSED (penalized), the stability edge, the
    number of unstable runs and ``mean_torque_rms`` [N m] (NaN when a run did not report it)."""
    if run is None:
        from ballplate_cli.runner import run_config as run
    cfgs = [with_period(cfg, T) for T in periods]  # one trial's runs
    if parallel is None:
        metrics = [run(c) for c in cfgs]
    else:
        from joblib import delayed

        metrics = parallel(delayed(run)(c) for c in cfgs)
    stable = np.array([m["status"] == "stable" for m in metrics])
    lsed = np.array([m["lsed_normalized"] if s else UNSTABLE_LSED for m, s in zip(metrics, stable)],
                    dtype=float)
    p = np.asarray(periods, dtype=float)
    if not stable[np.argmax(p)]:
        edge = float(p.max() + 1.0)
    elif stable.all():
        edge = float(p.min())
    else:
        edge = float(p[p > p[~stable].max()].min())
    effort = np.array([m.get("torque_rms" if s else "peak_torque", math.nan) for m, s in zip(metrics, stable)],
                      dtype=float)
    return {"mean_lsed": float(lsed.mean()), "max_lsed": float(lsed.max()),
            "fastest_stable_period": edge, "n_unstable": int((~stable).sum()),
            "mean_torque_rms": float(effort.mean())}


def objective_value(ev: dict, objective: str, effort_weight: float = 0.0) -> float:
    """The minimized value of one trial: ``ev[objective]``, plus ``effort_weight`` times
    ``ev["mean_torque_rms"]`` when the weight is not 0 (see the module docstring)."""
    if not effort_weight:
        return ev[objective]
    effort = ev.get("mean_torque_rms", math.nan)
    if not math.isfinite(effort):
        raise ValueError("--effort-weight needs the runs' torque_rms, which they did not report")
    return ev[objective] + effort_weight * effort


def run_tuning(raw: dict, specs: Sequence[ParamSpec], periods: Sequence[float], objective: str,
               n_trials: int, out_dir: str | Path, jobs: int = 1, seed: int = 0,
               run: Callable[[dict], dict] | None = None, effort_weight: float = 0.0):
    """Create or resume the study in ``out_dir`` and run it up to ``n_trials`` trials.

    ``effort_weight`` >= 0 adds that multiple of the trial's ``mean_torque_rms`` to the
    objective (:func:`objective_value`). Returns the Optuna study. Writes nothing but
    ``study.db``; see :func:`write_outputs`.
    """
    import optuna

    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; allowed: {', '.join(OBJECTIVES)}")
    if not (math.isfinite(effort_weight) and effort_weight >= 0):
        raise ValueError(f"--effort-weight must be a finite number >= 0, got {effort_weight!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=STUDY_NAME, storage=f"sqlite:///{(out / 'study.db').resolve()}",
        direction="minimize", load_if_exists=True,
        sampler=optuna.samplers.TPESampler(seed=seed))
    signature = {"objective": objective, "periods": [float(p) for p in periods],
                 "params": [[sp.path, sp.lo, sp.hi, sp.log] for sp in specs]}
    if effort_weight:  # absent at 0, so a study made before the weight existed resumes
        signature["effort_weight"] = float(effort_weight)
    previous = study.user_attrs.get("signature")
    if previous is None:
        study.set_user_attr("signature", signature)
    elif previous != signature:
        raise ValueError(f"{out / 'study.db'} holds a study with other settings ({previous}); "
                         "use another --out or the same --objective, --periods, --param and "
                         "--effort-weight")
    if not study.trials:
        params = {}
        for s in specs:
            params.update(s.default_params())
        study.enqueue_trial(params, user_attrs={"thesis": True})
    done = sum(t.state.is_finished() for t in study.trials)
    remaining = max(0, n_trials - done)
    if remaining == 0:
        return study

    def run_trials(parallel):
        def objective_fn(trial):
            for s in specs:
                s.suggest(trial)
            ev = evaluate(apply_params(raw, specs, trial.params), periods, run, parallel)
            for k, v in ev.items():
                trial.set_user_attr(k, v)
            return objective_value(ev, objective, effort_weight)

        study.optimize(objective_fn, n_trials=remaining)

    if jobs > 1:
        from joblib import Parallel

        with Parallel(n_jobs=jobs) as parallel:
            run_trials(parallel)
    else:
        run_trials(None)
    return study


def trial_table(study) -> pd.DataFrame:
    """One row per finished trial: number, tuned parameters, objective, all three measures and
    ``mean_torque_rms`` [N m]."""
    rows = []
    for t in study.trials:
        if not t.state.is_finished() or t.value is None:
            continue
        rows.append({"trial": t.number, **t.params, "objective": t.value,
                     **{k: t.user_attrs.get(k) for k in ("mean_lsed", "max_lsed",
                                                          "fastest_stable_period", "n_unstable",
                                                          "mean_torque_rms")},
                     "thesis": bool(t.user_attrs.get("thesis", False))})
    return pd.DataFrame(rows)


def pareto_mask(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """True where (a_i, b_i) is not dominated (both minimized)."""
    keep = np.ones(a.size, bool)
    for i in range(a.size):
        dominated = (a <= a[i]) & (b <= b[i]) & ((a < a[i]) | (b < b[i]))
        keep[i] = not dominated.any()
    return keep


def tradeoff_figure(df: pd.DataFrame):
    """Mean LSED vs fastest stable T_r of every trial, Pareto front marked, thesis trial ringed."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    a = df["fastest_stable_period"].to_numpy(float)
    b = df["mean_lsed"].to_numpy(float)
    ax.scatter(a, b * 1e3, s=12, c="0.6", label="trials")
    front = pareto_mask(a, b)
    order = np.argsort(a[front])
    ax.plot(a[front][order], b[front][order] * 1e3, "o-", color="C3", label="Pareto front")
    th = df["thesis"].to_numpy(bool)
    ax.scatter(a[th], b[th] * 1e3, s=80, facecolors="none", edgecolors="k", label="thesis values")
    ax.set_xlabel("fastest stable T_r over the period grid [s]")
    ax.set_ylabel("mean normalized LSED [mm] (unstable runs count 1 m)")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    return fig


def write_outputs(study, raw: dict, specs: Sequence[ParamSpec], out_dir: str | Path) -> dict:
    """Write ``best_config.yaml``, ``trials.csv`` and ``tradeoff.png``; return a summary."""
    import yaml

    from ballplate_cli.analysis.figures import save_figure
    from ballplate_cli.atomic import atomic_write_text

    out = Path(out_dir)
    best = study.best_trial
    cfg = apply_params(raw, specs, best.params)
    atomic_write_text(out / "best_config.yaml", yaml.safe_dump(cfg, sort_keys=False))
    df = trial_table(study)
    atomic_write_text(out / "trials.csv", df.to_csv(index=False))
    save_figure(tradeoff_figure(df), out / "tradeoff.png")
    thesis = df[df["thesis"]]
    return {"best_trial": best.number, "best_value": best.value,
            "thesis_value": float(thesis["objective"].iloc[0]) if len(thesis) else None,
            "n_trials": int(len(df)), "best_params": {s.path: s.value_from(best.params) for s in specs}}
