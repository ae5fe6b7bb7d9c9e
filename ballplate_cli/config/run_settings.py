"""The ``integrator``, ``metrics`` and ``output`` sections: how a run is computed and measured."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BeforeValidator, Field

from ballplate_cli.config.errors import _fail, _suggest
from ballplate_cli.config.fields import Method, PosFloat, Reference, _Section
from ballplate_cli.config.measures import DEFAULT_THRESHOLD
from ballplate_cli.config.measures import MEASURE_NAMES as MEASURES

#: Accepted-step budget of the adaptive integrator (``dopri5``): a run that needs more ends
#: ``solver_failed``. Not a config field; the loop applies it and the resource guard of the
#: sweeps (:mod:`ballplate_cli.sweep_engine.guard`) counts with it.
ADAPTIVE_MAX_STEPS = 2_000_000


class IntegratorConfig(_Section):
    """Fixed-step integration of the closed loop.

    Parameters
    ----------
    method : {'rk4', 'rk2', 'euler', 'dopri5'}
        Fixed-step scheme, or ``dopri5``: adaptive Dormand-Prince 5(4) with error control.
    dt : float
        Step size of the fixed-step schemes [s], 0 < dt <= 0.05.
    rtol, atol : float
        Relative and absolute error tolerances of ``dopri5``.
    max_step : float
        Largest step ``dopri5`` may take [s].
    """

    method: Method = "dopri5"
    dt: Annotated[float, Field(gt=0, le=0.05, strict=True, allow_inf_nan=False)] = 0.002
    rtol: Annotated[float, Field(gt=0, lt=1, strict=True, allow_inf_nan=False)] = 1e-5
    atol: Annotated[float, Field(gt=0, lt=1, strict=True, allow_inf_nan=False)] = 1e-8
    max_step: Annotated[float, Field(gt=0, le=1, strict=True, allow_inf_nan=False)] = 0.05


def _check_measures(v: Any) -> Any:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v:
        raise _fail(f"must be a non-empty list of measure names; allowed: {', '.join(MEASURES)}")
    for i, name in enumerate(v):
        if name not in MEASURES:
            raise _fail(f"unknown measure {name!r}; allowed: {', '.join(MEASURES)}"
                        + _suggest(name, list(MEASURES)), f"[{i}]")
    return v


class MetricsConfig(_Section):
    """Tracking metrics (lock-step Euclidean distance, Section 2.2).

    Parameters
    ----------
    sample_rate : float
        Rate at which the response is sampled for metrics [Hz].
    discard_periods : int
        Setpoint periods discarded at the start of a rose run (transient) before measuring;
        ignored for step and regulation runs.
    measures : list of str
        Measures of the steady state reported per run, beyond the standard columns
        (``lsed_normalized``, ``lsed``, ``max_error``, torque; always computed): the similarity
        measures (Table 1.2) ``lsed`` (always), ``dtw``, ``frechet``, ``lcss``, ``edr`` (with
        ``threshold`` [m], default 0.005), ``max_error``, columns ``dtw_normalized``,
        ``frechet``, ``lcss``, ``edr``; and ``smoothness`` (periodic setpoints: the plate's RMS
        angular jerk and off-band energy share, columns ``rms_jerk_beta``, ``rms_jerk_gamma``,
        ``offband_energy_beta``, ``offband_energy_gamma``, ``offband_energy``). A measure not
        listed is not computed and its columns are absent.
    threshold : float
        Matching threshold [m] of the LCSS and EDR measures (default 0.005).
    reference : {'desired', 'smoothed'}
        Compare against the un-smoothed desired setpoint or the smoothed one (3.3).
    """

    sample_rate: PosFloat = 30.0
    discard_periods: Annotated[int, Field(ge=0, strict=True)] = 2
    reference: Reference = "desired"
    measures: Annotated[list[str], BeforeValidator(_check_measures)] = Field(default_factory=lambda: ["lsed"])
    threshold: PosFloat = DEFAULT_THRESHOLD


class OutputConfig(_Section):
    """Where results go.

    Parameters
    ----------
    dir : str or None
        Output directory (relative paths are relative to the working directory);
        ``None`` = ``results/<name>``.
    rate : float or None
        Fixed output rate of the written trajectory [Hz]: ``simulate`` resamples the recorded
        samples (which fall at the integrator's steps) at t_k = k / rate by cubic Hermite
        dense output (see :meth:`ballplate_cli.loop.trajectory.Trajectory.resample`), so runs
        overlay sample by sample; ``None`` = the integrator's own samples. Metrics are not
        affected (they always use their own 30 Hz resampling).
    """

    dir: Annotated[str, Field(strict=True, min_length=1)] | None = None
    rate: PosFloat | None = None
