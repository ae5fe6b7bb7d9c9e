"""Config fields for the lab's hardware: sensors, estimator, actuator, disturbances,
edges and model mismatch. Every default is the thesis's ideal setting.

The sections are passed as plain mappings to the components' design functions
(:mod:`ballplate_cli.hardware`, whose README lists every field with units and allowed values);
:func:`check_hardware` runs those design functions once at load time so a bad value is a
one-line config error naming the field, not a failure mid-sweep.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from ballplate_cli.config.errors import _fail, _suggest
from ballplate_cli.config.fields import _choice

Recovery = _choice(Literal["none", "resmooth"])
EstimatorKind = ("none", "finite_difference", "kalman")


def _section(v: Any, name: str) -> dict | None:
    if v is None:
        return None
    if not isinstance(v, dict):
        raise _fail(f"must be a mapping, got {type(v).__name__}", name)
    return v


def check_hardware(cfg) -> None:
    """Validate the hardware sections of a ``SimulationConfig`` by designing each component."""
    import numpy as np

    from ballplate_cli.hardware import actuators, disturbances, estimators, sensors
    from ballplate_cli.model.plant import linear_matrices

    c = cfg.controller
    params = cfg.plant_parameters()
    rate = c.sample_rate
    sens = _section(cfg.sensors, "sensors")
    est = _section(cfg.estimator, "estimator")
    kind = (est or {}).get("kind", "none")
    if kind not in EstimatorKind:
        raise _fail(f"unknown value {kind!r}; allowed: {', '.join(EstimatorKind)}"
                    + _suggest(kind, EstimatorKind), "estimator.kind")
    if (not sensors.is_ideal(sens) or kind != "none") and rate is None:
        raise _fail("a sensor model or an estimator needs a discrete-time controller: set "
                    "controller.sample_rate [Hz]", "sensors" if not sensors.is_ideal(sens) else "estimator.kind")
    if c.delay and rate is None:
        raise _fail("a computation delay needs controller.sample_rate [Hz]", "controller.delay")
    rng = np.random.default_rng(0)
    try:
        if rate is not None and (not sensors.is_ideal(sens) or kind != "none"):
            sp = sensors.design_sensor(sens, rate, min(cfg.duration_value, 1.0), rng)
            A, B = linear_matrices(params, cfg.plant.axle_order)
            estimators.design_estimator(est, A, B, 1.0 / rate, sensors.measurement_std(sp),
                                        camera_rate=((sens or {}).get("position") or {}).get("rate"))
    except ValueError as exc:
        raise _fail(str(exc), "estimator" if "estimator" in str(exc) else "sensors") from None
    try:
        if cfg.actuator:
            actuators.design_actuator(_section(cfg.actuator, "actuator"), params)
    except ValueError as exc:
        raise _fail(str(exc), "actuator") from None
    try:
        disturbances.design_disturbances(list(cfg.disturbances or []), cfg.duration_value, rng)
    except ValueError as exc:
        raise _fail(str(exc), "disturbances") from None
    unknown = sorted(set(cfg.plant.randomize) - set(params.as_dict()))
    if unknown:
        raise _fail(f"unknown parameter {unknown[0]!r}; allowed: {', '.join(params.as_dict())}",
                    "plant.randomize")
    if any(not (isinstance(v, (int, float)) and v >= 0) for v in cfg.plant.randomize.values()):
        raise _fail("relative standard deviations must be numbers >= 0", "plant.randomize")


#: Field annotations used by the sections (kept here so the sections read as the issue names them).
Restitution = Annotated[float, Field(ge=0.0, le=1.0, strict=True)]
AngleLimit = Annotated[float, Field(gt=0.0, lt=1.5707963267948966, strict=True)]
Delay = Annotated[int, Field(ge=0, le=16, strict=True)]
Seed = Annotated[int, Field(ge=0, strict=True)]
