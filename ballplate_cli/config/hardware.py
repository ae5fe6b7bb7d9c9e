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
from ballplate_cli.config.fields import NonNegFloat, PosFloat, _choice, _Section
from ballplate_cli.control.recovery import RECOVERY_LAWS

Recovery = _choice(Literal[RECOVERY_LAWS])
MotorDrive = _choice(Literal["continuous", "sampled"])
EstimatorKind = ("none", "finite_difference", "kalman")


def _section(v: Any, name: str) -> dict | None:
    if v is None:
        return None
    if not isinstance(v, dict):
        raise _fail(f"must be a mapping, got {type(v).__name__}", name)
    return v


class DCMotorConfig(_Section):
    """The ``actuator.dc_motor`` section: a brushed DC motor per axle (``actuator.model: dc_motor``).

    The firmware turns the controller's axle-torque command T into a voltage by the motor's
    static inverse V = R T / (eta N K_t) + K_e N w (w: the axle rate), the voltage saturates at
    ``voltage_max``, and the axle gets eta N K_t i with i = (V - K_e N w) / R. The current is
    quasi-static: the inductance is neglected (valid while L / R is far below the
    electromechanical time constant and the command's time scale; a motor with L / R above a
    quarter of the electromechanical time constant is refused). SI units.

    Parameters
    ----------
    resistance : float
        Armature resistance R [ohm], > 0. Required.
    inductance : float
        Armature inductance L [H], >= 0: not simulated (quasi-static current), only checked
        against the electromechanical time constant.
    torque_constant : float
        Torque constant K_t [N m/A], > 0. Required.
    back_emf_constant : float or None
        Back-EMF constant K_e [V s/rad], > 0; ``null``: equal to K_t (as for an ideal motor in SI units).
    gear_ratio : float
        Total ratio N from the armature to the plate axle [-], > 0 (the gearbox times the crank
        lever, about 2.21 near level). Required.
    voltage_max : float
        Supply voltage limit V_max [V], > 0: the saturation. Required.
    efficiency : float
        Gear efficiency eta [-], in (0, 1], the same in both directions.
    current_max : float or None
        Drive current limit [A], > 0; ``null``: none (only the voltage limits).
    drive : {'continuous', 'sampled'}
        When the firmware evaluates the inverse: ``continuous`` at the present axle rate (the
        axle gets the command exactly); ``sampled`` once per controller sample at the estimated
        rate, the voltage held until the next sample (a PWM drive set by the computer; needs
        ``controller.sample_rate``).
    """

    resistance: PosFloat
    inductance: NonNegFloat = 0.0
    torque_constant: PosFloat
    back_emf_constant: PosFloat | None = None
    gear_ratio: PosFloat
    voltage_max: PosFloat
    efficiency: Annotated[float, Field(gt=0.0, le=1.0, strict=True, allow_inf_nan=False)] = 1.0
    current_max: PosFloat | None = None
    drive: MotorDrive = "continuous"


def _check_dc_motor(section: Any) -> None:
    """Validate ``actuator.dc_motor`` against :class:`DCMotorConfig` (one line per error)."""
    from pydantic import ValidationError

    try:
        DCMotorConfig.model_validate(section)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        text = "required for model dc_motor" if err["type"] == "missing" else err["msg"]
        raise _fail(text, f"actuator.dc_motor.{where}" if where else "actuator.dc_motor") from None


def check_hardware(cfg) -> None:
    """Validate the hardware sections of a ``SimulationConfig`` by designing each component."""
    import numpy as np

    from ballplate_cli.hardware import actuators, disturbances, estimators, sensors
    from ballplate_cli.model.plant import linear_matrices

    c = cfg.controller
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
    # (the generator and the plant parameters only where a component needs them: this runs for
    # every config of a sweep, most of which have no hardware at all)
    try:
        if rate is not None and (not sensors.is_ideal(sens) or kind != "none"):
            sp = sensors.design_sensor(sens, rate, min(cfg.duration_value, 1.0), np.random.default_rng(0))
            A, B = linear_matrices(cfg.plant_parameters(), cfg.plant.axle_order)
            estimators.design_estimator(est, A, B, 1.0 / rate, sensors.measurement_std(sp),
                                        camera_rate=((sens or {}).get("position") or {}).get("rate"))
    except ValueError as exc:
        raise _fail(str(exc), "estimator" if "estimator" in str(exc) else "sensors") from None
    if cfg.actuator and _section(cfg.actuator, "actuator").get("model") == "dc_motor":
        _check_dc_motor(cfg.actuator.get("dc_motor"))
        if (cfg.actuator.get("dc_motor") or {}).get("drive") == "sampled" and rate is None:
            raise _fail("a sampled drive sets its voltages at the controller's samples: set "
                        "controller.sample_rate [Hz]", "actuator.dc_motor.drive")
    try:
        if cfg.actuator:
            actuators.design_actuator(_section(cfg.actuator, "actuator"), cfg.plant_parameters())
    except ValueError as exc:
        raise _fail(str(exc), "actuator") from None
    try:
        if cfg.disturbances:
            disturbances.design_disturbances(list(cfg.disturbances), cfg.duration_value,
                                             np.random.default_rng(0))
    except ValueError as exc:
        raise _fail(str(exc), "disturbances") from None
    if cfg.plant.randomize:
        names = cfg.plant_parameters().as_dict()
        unknown = sorted(set(cfg.plant.randomize) - set(names))
        if unknown:
            raise _fail(f"unknown parameter {unknown[0]!r}; allowed: {', '.join(names)}",
                        "plant.randomize")
    if any(not (isinstance(v, (int, float)) and v >= 0) for v in cfg.plant.randomize.values()):
        raise _fail("relative standard deviations must be numbers >= 0", "plant.randomize")


#: Field annotations used by the sections (kept here so the sections read as the issue names them).
Restitution = Annotated[float, Field(ge=0.0, le=1.0, strict=True)]
AngleLimit = Annotated[float, Field(gt=0.0, lt=1.5707963267948966, strict=True)]
Delay = Annotated[int, Field(ge=0, le=16, strict=True)]
Seed = Annotated[int, Field(ge=0, strict=True)]
