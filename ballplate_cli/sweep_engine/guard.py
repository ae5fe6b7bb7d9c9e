"""Resource guard: reject a run that would exhaust the machine before it starts.

:func:`check_resources` estimates, from a fully resolved config, how many integrator steps a
run takes and how much memory it holds at its peak, and raises
:class:`~ballplate_cli.config.ConfigError` (one line, exit status 2 in the CLI) naming
the fields and the estimate when a limit is exceeded. :func:`resolve_all` is the one
validate-resolve-check step of every command (``simulate``, ``sweep``, ``study``, ``tune``,
``edge``) and of the Python API: each checks every run before starting any.

Estimates (``T`` = ``duration`` [s])
------------------------------------
* fixed-step methods (``euler``, ``rk2``, ``rk4``): ``T / integrator.dt`` steps, every step
  recorded; about :data:`FIXED_BYTES_PER_STEP` bytes per step at the peak (the half-step
  setpoint table, the kernel's state/torque arrays and the trajectory's copies; measured
  800 B/step with ``rk4`` and rounded up);
* ``dopri5``: at least ``T / integrator.max_step`` accepted steps, and at least one per control
  sample (``T * controller.sample_rate``) when control is sampled; about
  :data:`ADAPTIVE_BYTES_PER_STEP` bytes per recorded step (measured 590 B/step, growth by
  doubling included). The solver gives up (``solver_failed``) after
  :data:`ADAPTIVE_MAX_STEPS` steps, so a run whose lower bound is beyond that is rejected too:
  it could only fail;
* metrics: ``metrics.sample_rate * T`` resampled points, about :data:`METRIC_BYTES_PER_SAMPLE`
  bytes each;
* the controller's design tables, from its registry entry's ``table_bytes`` (the orbit MPC's
  per-phase QP matrices: ``T_r / controller.mpc.step`` phases of ``(2 horizon)^2`` values).

Limits (defaults fit a 2-core, 24 GiB machine: two workers at the memory limit plus the parent
stay below half of it)
--------------------------------------------------------------------------------------------
* :data:`DEFAULT_MAX_STEPS` = 10 million integrator steps per run; environment variable
  ``BALLPLATE_MAX_STEPS``;
* :data:`DEFAULT_MAX_RUN_GIB` = 4 GiB estimated peak memory per run; environment variable
  ``BALLPLATE_MAX_RUN_GIB``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Mapping

from ballplate_cli.config import ConfigError, SimulationConfig
from ballplate_cli.config.run_settings import ADAPTIVE_MAX_STEPS
from ballplate_cli.sweep_engine.dotted import get_dotted

__all__ = [
    "ADAPTIVE_MAX_STEPS",
    "DEFAULT_MAX_RUN_GIB",
    "DEFAULT_MAX_STEPS",
    "ResourceEstimate",
    "ResourceLimits",
    "check_resources",
    "estimate_resources",
    "resolve_all",
]

#: Default limit on integrator steps per run.
DEFAULT_MAX_STEPS = 10_000_000
#: Default limit on the estimated peak memory of one run [GiB].
DEFAULT_MAX_RUN_GIB = 4.0
#: Peak bytes per step of a fixed-step run (measured ~800 with rk4, rounded up).
FIXED_BYTES_PER_STEP = 1000
#: Peak bytes per accepted step of a dopri5 run (measured ~590, rounded up).
ADAPTIVE_BYTES_PER_STEP = 800
#: Bytes per resampled metrics point (times, positions, velocities, reference).
METRIC_BYTES_PER_SAMPLE = 200

_GIB = 1024**3


@dataclass(frozen=True)
class ResourceLimits:
    """Per-run limits: integrator steps and estimated peak memory [GiB]."""

    max_steps: float = DEFAULT_MAX_STEPS
    max_run_gib: float = DEFAULT_MAX_RUN_GIB

    @classmethod
    def from_env(cls) -> "ResourceLimits":
        """Defaults overridden by ``BALLPLATE_MAX_STEPS`` and ``BALLPLATE_MAX_RUN_GIB``."""
        def read(name: str, default: float) -> float:
            text = os.environ.get(name, "").strip()
            if not text:
                return default
            try:
                value = float(text)
            except ValueError:
                raise ConfigError("<environment>", name, f"must be a number, got {text!r}") from None
            if not value > 0:
                raise ConfigError("<environment>", name, f"must be > 0, got {text!r}")
            return value

        return cls(read("BALLPLATE_MAX_STEPS", DEFAULT_MAX_STEPS),
                   read("BALLPLATE_MAX_RUN_GIB", DEFAULT_MAX_RUN_GIB))


@dataclass(frozen=True)
class ResourceEstimate:
    """Estimated cost of one run: ``steps`` (integrator steps), ``gib`` (peak memory [GiB]),
    ``fields`` (the ``field=value`` settings the estimate follows from)."""

    steps: float
    gib: float
    fields: tuple[str, ...]


def _get(cfg: Mapping, dotted: str, default: Any = None) -> Any:
    return get_dotted(cfg, dotted, default)


def _num(value: Any, default: float) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        return default
    return f if math.isfinite(f) else math.inf


def _g(value: float) -> str:
    return f"{value:.3g}"


def estimate_resources(resolved_config: Mapping) -> ResourceEstimate:
    """Estimate the integrator steps and peak memory of one run (see the module docstring).

    Parameters
    ----------
    resolved_config : Mapping
        A fully resolved config (``SimulationConfig.resolved()``): ``duration``, ``integrator``,
        ``controller.sample_rate`` and ``metrics.sample_rate`` are read.

    Returns
    -------
    ResourceEstimate
    """
    duration = _num(resolved_config.get("duration"), 0.0)
    method = _get(resolved_config, "integrator.method", "dopri5")
    fields = [f"duration={_g(duration)}"]
    if _get(resolved_config, "setpoint.kind") == "rose":
        fields.insert(0, f"setpoint.period={_g(_num(_get(resolved_config, 'setpoint.period'), 0))}")
    if method == "dopri5":
        max_step = _num(_get(resolved_config, "integrator.max_step"), 0.05)
        steps = duration / max_step if max_step > 0 else math.inf
        fields += ["integrator.method=dopri5", f"integrator.max_step={_g(max_step)}"]
        ctrl_rate = _get(resolved_config, "controller.sample_rate")
        if ctrl_rate is not None:
            by_rate = duration * _num(ctrl_rate, 0.0)
            if by_rate > steps:
                steps = by_rate
                fields.append(f"controller.sample_rate={_g(_num(ctrl_rate, 0.0))}")
        recorded = min(steps, ADAPTIVE_MAX_STEPS)
        nbytes = recorded * ADAPTIVE_BYTES_PER_STEP
    else:
        dt = _num(_get(resolved_config, "integrator.dt"), 0.002)
        steps = duration / dt if dt > 0 else math.inf
        fields += [f"integrator.method={method}", f"integrator.dt={_g(dt)}"]
        nbytes = steps * FIXED_BYTES_PER_STEP
    metric_rate = _num(_get(resolved_config, "metrics.sample_rate"), 30.0)
    samples = metric_rate * duration
    if samples * METRIC_BYTES_PER_SAMPLE > 0.1 * _GIB:
        fields.append(f"metrics.sample_rate={_g(metric_rate)}")
    nbytes += samples * METRIC_BYTES_PER_SAMPLE
    tables, table_fields = _controller_tables(resolved_config)
    if tables > 0.1 * _GIB:
        fields += table_fields
    nbytes += tables
    return ResourceEstimate(steps=steps, gib=nbytes / _GIB, fields=tuple(fields))


def _controller_tables(resolved_config: Mapping) -> tuple[float, tuple[str, ...]]:
    """The controller's design tables [bytes] and the settings that size them (its registry
    entry's ``table_bytes``; nothing for a controller without one)."""
    from ballplate_cli.control import registry

    entry = registry.find(str(_get(resolved_config, "controller.kind", "")))
    if entry is None or entry.table_bytes is None:
        return 0.0, ()
    return entry.table_bytes(resolved_config)


def check_resources(resolved_config: dict, *, source: str = "<config>",
                    limits: ResourceLimits | None = None) -> None:
    """Raise ``ConfigError`` if one run would exceed the step or memory limits.

    Parameters
    ----------
    resolved_config : dict
        A fully resolved config (``SimulationConfig.resolved()``).
    source : str, optional
        File name for the error message.
    limits : ResourceLimits, optional
        Default: :meth:`ResourceLimits.from_env`.

    Raises
    ------
    ConfigError
        One line ``"<source>: <field>: <settings>: about N steps and M GiB ..."`` when the run
        exceeds ``limits.max_steps``, ``limits.max_run_gib`` or, for ``dopri5``, the solver's
        own :data:`ADAPTIVE_MAX_STEPS`.
    """
    lim = limits or ResourceLimits.from_env()
    est = estimate_resources(resolved_config)
    method = _get(resolved_config, "integrator.method", "dopri5")
    step_limit = lim.max_steps
    why = f"the limits are {_g(lim.max_steps)} steps and {lim.max_run_gib:g} GiB per run"
    if method == "dopri5" and ADAPTIVE_MAX_STEPS < step_limit:
        step_limit = ADAPTIVE_MAX_STEPS
        why = (f"the adaptive solver stops after {ADAPTIVE_MAX_STEPS:,} steps and the memory limit "
               f"is {lim.max_run_gib:g} GiB per run")
    if est.steps <= step_limit and est.gib <= lim.max_run_gib:
        return
    names = [f.split("=")[0] for f in est.fields]
    if est.steps <= step_limit:  # memory only: the metrics sampling is the cause
        field = "metrics.sample_rate" if "metrics.sample_rate" in names else names[-1]
    elif method != "dopri5":
        field = "integrator.dt"
    else:
        field = "controller.sample_rate" if "controller.sample_rate" in names else "duration"
    about = "at least" if method == "dopri5" else "about"
    raise ConfigError(
        source, field,
        f"{' '.join(est.fields)}: {about} {_g(est.steps)} integrator steps and {_g(est.gib)} GiB "
        f"of memory; {why} (raise them with BALLPLATE_MAX_STEPS, BALLPLATE_MAX_RUN_GIB)")


def resolve_all(configs: Sequence[Mapping | SimulationConfig], source: str,
                limits: ResourceLimits | None = None) -> list[dict]:
    """Validate and resolve every run's config, then check its resources.

    The one validate-and-resolve step of every command and of the Python API: nothing runs
    before every config has passed.

    Parameters
    ----------
    configs : sequence of mapping or SimulationConfig
        Raw config mappings (validated here) or already validated configs.
    source : str
        File name for the error message.
    limits : ResourceLimits, optional
        Default: :meth:`ResourceLimits.from_env` (read once for all configs).

    Returns
    -------
    list of dict
        The fully resolved configs, in order.

    Raises
    ------
    ConfigError
        One line naming the file and field, for the first config that is invalid or exceeds
        the limits (see :func:`check_resources`).
    """
    from ballplate_cli.config import config_from_dict

    limits = limits or ResourceLimits.from_env()
    resolved = []
    for c in configs:
        cfg = c if isinstance(c, SimulationConfig) else config_from_dict(c, source=source)
        r = cfg.resolved()
        check_resources(r, source=source, limits=limits)
        resolved.append(r)
    return resolved
