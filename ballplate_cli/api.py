"""The Python API: one run, a sweep, the linear model and a controller's gains.

Re-exported by :mod:`ballplate_cli` (``ballplate_cli.simulate``, ``ballplate_cli.sweep``,
``ballplate_cli.linear_model``, ``ballplate_cli.controller_gains``,
``ballplate_cli.state_space``); the documentation's "Python API" page (``docs/python-api.md``)
shows them in use (its examples run as tests).

Every function takes ``config`` as a path to a YAML file, a mapping in the config schema, or an
already loaded :class:`~ballplate_cli.config.SimulationConfig`; ``overrides`` are ``--set``
strings (``"controller.kind=integral"``). Invalid input, and a run over the resource limits of
:mod:`ballplate_cli.sweep_engine.guard`, raises :class:`~ballplate_cli.config.ConfigError` (one-line
message naming the field), before anything runs.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ballplate_cli.config import (
    ConfigError,
    SimulationConfig,
    apply_overrides,
    config_from_dict,
    ineffective_settings,
    load_config,
    load_raw_config,
)
from ballplate_cli.control.labelled import ControllerGains, LinearModel
from ballplate_cli.loop.trajectory import Trajectory
from ballplate_cli.model.params import PlantParameters


@dataclass
class RunResult:
    """The result of :func:`simulate`.

    Attributes
    ----------
    status : str
        ``stable``, ``diverged``, ``off_plate`` or ``solver_failed``.
    metrics : dict
        The keys of ``ballplate simulate --json`` (``lsed_normalized`` [m], the effort
        ``torque_rms`` [N m], ``torque_tv_per_s`` [N m/s] etc.; ``None`` for values that do not
        exist, e.g. the LSED of an unstable run; ``out_dir`` is ``None``).
    config : dict
        The fully resolved configuration.
    trajectory : Trajectory
        Time histories; at t_k = k / ``output.rate`` when that is set, else at the integrator's
        steps. ``trajectory.to_pandas()`` gives a labelled table.
    warnings : list of str
        Settings that were given but had no effect (one line each).
    """

    status: str
    metrics: dict
    config: dict
    trajectory: Trajectory
    warnings: list[str] = field(default_factory=list)


def load(config: Any, overrides: Sequence[str] = ()) -> SimulationConfig:
    """A validated configuration from a path, a mapping or a ``SimulationConfig``."""
    overrides = list(overrides)
    if isinstance(config, SimulationConfig):
        if not overrides:
            return config
        return config_from_dict(apply_overrides(config.resolved(), overrides, config.source),
                                config.source)
    if config is None:
        config = {}
    if isinstance(config, Mapping):
        return config_from_dict(apply_overrides(config, overrides, "<dict>"), "<dict>")
    if isinstance(config, (str, os.PathLike)):
        return load_config(config, overrides)
    raise ConfigError("<api>", "config", f"expected a path, a mapping or a SimulationConfig, got "
                      f"{type(config).__name__}")


def simulate(config: Any = None, overrides: Sequence[str] = ()) -> RunResult:
    """Run one closed-loop simulation, as ``ballplate simulate`` does, without writing files.

    Parameters
    ----------
    config : path, mapping, SimulationConfig or None
        The scenario (``None`` = all defaults: feed forward, quadrifolium, T_r = 6 s).
    overrides : sequence of str
        ``--set`` overrides, e.g. ``["controller.kind=integral"]``.

    Returns
    -------
    RunResult
    """
    from ballplate_cli.runner import run_simulation_config, run_summary
    from ballplate_cli.sweep_engine.guard import resolve_all

    cfg = load(config, overrides)
    resolve_all([cfg], cfg.source)  # refuse a run that would exhaust the machine
    scn, traj, metrics = run_simulation_config(cfg)
    if cfg.output.rate is not None:
        traj = traj.resample(cfg.output.rate, scn.setpoint.desired_xy)
    warnings = [f"{cfg.source}: {name} {why}" for name, why in ineffective_settings(cfg)]
    return RunResult(status=metrics["status"], metrics=run_summary(cfg, metrics),
                     config=cfg.resolved(), trajectory=traj, warnings=warnings)


def sweep(config: Any = None, periods: str | Sequence[float] | None = None,
          grid: Mapping[str, Sequence] | Sequence[str] | None = None,
          out: str | os.PathLike | None = None, jobs: int = 1, backend: str = "serial",
          scheduler: Any = None, overrides: Sequence[str] = ()) -> pd.DataFrame:
    """Run a parameter sweep, as ``ballplate sweep`` does; the table of runs.

    Parameters
    ----------
    config : path, mapping, SimulationConfig or None
        The base configuration.
    periods : str or sequence of float, optional
        Setpoint periods [s]: ``"3:6"`` (inclusive, step 0.25), ``"3:6:0.5"``, ``"3,4"`` or a
        list of numbers.
    grid : mapping or sequence of str, optional
        More axes: ``{"controller.kind": ["integral", "feedforward"]}`` or
        ``["controller.kind=integral,feedforward"]``.
    out : path, optional
        Folder for ``records.jsonl`` and ``runs.csv`` (resumable); ``None`` = in memory only
        (a temporary folder that is removed).
    jobs : int
        Parallel workers (``loky``, ``dask``).
    backend : {'serial', 'loky', 'dask'}
    scheduler : str or dask.distributed.Client, optional
        For ``dask``.
    overrides : sequence of str
        ``--set`` overrides of the base configuration.

    Returns
    -------
    pandas.DataFrame
        One row per run: ``run_id``, the swept fields, ``status``, ``failure_time``,
        ``lsed_normalized``, ... (the columns of ``runs.csv``).
    """
    from ballplate_cli.runner import run_config
    from ballplate_cli.sweep_engine import BACKENDS
    from ballplate_cli.sweep_engine.grid import expand, parse_grid
    from ballplate_cli.sweep_engine.guard import resolve_all
    from ballplate_cli.sweep_engine.periods import parse_periods
    from ballplate_cli.sweep_engine.sweep import run_sweep

    if backend not in BACKENDS:
        raise ValueError(f"backend: unknown value {backend!r}; allowed: {', '.join(BACKENDS)}")
    # expand the raw mapping (not the resolved one) so per-kind defaults such as tau follow
    # the grid; a loaded SimulationConfig only has its resolved form
    base = load(config, overrides)
    if isinstance(config, (str, os.PathLike)):
        raw, source = load_raw_config(config, overrides), str(config)
    elif isinstance(config, Mapping) or config is None:
        raw, source = apply_overrides(config or {}, overrides, "<dict>"), "<dict>"
    else:
        raw, source = base.resolved(), base.source
    raw.setdefault("name", base.name_value)
    axes: list[tuple[str, list]] = []
    if isinstance(grid, Mapping):
        axes += [(str(k), list(v)) for k, v in grid.items()]
    elif grid is not None:
        axes += [parse_grid(g) for g in ([grid] if isinstance(grid, str) else grid)]
    if periods is not None:
        values = parse_periods(periods) if isinstance(periods, str) else [float(p) for p in periods]
        axes.append(("setpoint.period", values))
    resolved = resolve_all(expand(raw, axes), source)
    fields = [a for a, _ in axes]
    if out is not None:
        return run_sweep(resolved, run_config, Path(out), jobs=jobs, backend=backend,
                         scheduler=scheduler, swept_fields=fields, progress=False)
    with tempfile.TemporaryDirectory(prefix="ballplate-sweep-") as tmp:
        return run_sweep(resolved, run_config, Path(tmp), jobs=jobs, backend=backend,
                         scheduler=scheduler, swept_fields=fields, progress=False)


def _plant(config_or_params: Any) -> tuple[PlantParameters, str]:
    if isinstance(config_or_params, PlantParameters):
        return config_or_params, "beta_outer"
    cfg = load(config_or_params)
    return cfg.plant_parameters(), cfg.plant.axle_order


def linear_model(config_or_params: Any = None) -> LinearModel:
    """The linear plant (1.20) with labelled A, B (pandas DataFrames) and its eigenvalues.

    ``config_or_params``: a config (path, mapping, SimulationConfig), ``PlantParameters`` or
    ``None`` (Table 1.1).
    """
    from ballplate_cli.control.labelled import linear_model as _linear_model

    params, axle = _plant(config_or_params)
    return _linear_model(params, axle)


def controller_gains(config: Any = None, overrides: Sequence[str] = ()) -> ControllerGains:
    """The configured linear-gain controller's rows K1, K2 (labelled Series) and closed-loop poles.

    Raises ``ValueError`` for a controller without gain rows (``sliding_mode``); the rows are
    those its registry entry computes (``gain_rows``).
    """
    from ballplate_cli.control import registry

    cfg = load(config, overrides)
    kind = cfg.controller.kind
    rows = registry.get(kind).gain_rows
    if rows is None:
        raise ValueError(f"{kind!r} has no gain rows; linear-gain controllers: "
                         f"{', '.join(registry.linear_gain_kinds())}")
    g = cfg.controller.gains
    return rows.gains(cfg.plant_parameters(), Q=np.array(g.Q_matrix()), R=g.R_value, K1=g.K1,
                      K2=g.K2, axle_order=cfg.plant.axle_order)


def state_space(config_or_params: Any = None):
    """The linear plant (1.20) as a python-control ``StateSpace`` (outputs = the 8 states).

    States ``x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot``, inputs ``T_beta, T_gamma``.
    """
    return linear_model(config_or_params).to_state_space()
