"""The ``plant`` section: model, u-joint axle order and Table 1.1 parameter overrides."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BeforeValidator, Field, field_validator

from ballplate_cli.config.errors import _fail
from ballplate_cli.config.fields import (
    AxleOrder,
    NonNegFloat,
    PlantModel,
    PosFloat,
    _as_number,
    _Section,
)
from ballplate_cli.config.hardware import AngleLimit, Restitution
from ballplate_cli.model.params import (
    DEFAULT_AXLE_SMOOTHING,
    DEFAULT_ROLLING_SMOOTHING,
    PARAM_BOUNDS,
    FrictionParameters,
    param_range_error,
)


class PlantParamsConfig(_Section):
    """Overrides of :class:`~ballplate_cli.model.params.PlantParameters` (only given fields are used).

    Each must lie in its physical range (:data:`~ballplate_cli.model.params.PARAM_BOUNDS`:
    masses 1e-6..1e3 kg, lengths 1e-6..100 m, inertias 1e-12..1e7 kg m^2, g 1e-3..1e3 m/s^2,
    torques 1e-6..1e6 N m).

    Parameters
    ----------
    r_b : float, optional
        Ball radius [m].
    m_b : float, optional
        Ball mass [kg].
    z_b : float, optional
        U-joint centre to ball centre along the plate normal [m].
    z_p : float, optional
        U-joint centre to plate centre of gravity [m].
    m_p : float, optional
        Plate mass [kg].
    I_p : float, optional
        Plate inertia about its x and y axes [kg m^2].
    I_pzz : float or None, optional
        Plate inertia about its normal [kg m^2]; ``null`` = thin plate, 2 I_p (ERRATA item 7).
    g : float, optional
        Gravitational acceleration [m/s^2].
    torque_max : float, optional
        Saturation of each u-joint torque [N m] (1.33 by default, ERRATA item 5).
    motor_torque : float, optional
        Continuous motor torque [N m].
    crank_length : float, optional
        Crank arm length [m].
    half_width : float, optional
        Half the plate width [m]; the ball is off the plate beyond it.
    """

    r_b: PosFloat | None = None
    m_b: PosFloat | None = None
    z_b: PosFloat | None = None
    z_p: PosFloat | None = None
    m_p: PosFloat | None = None
    I_p: PosFloat | None = None
    I_pzz: PosFloat | None = None
    g: PosFloat | None = None
    torque_max: PosFloat | None = None
    motor_torque: PosFloat | None = None
    crank_length: PosFloat | None = None
    half_width: PosFloat | None = None

    @field_validator(
        "r_b", "m_b", "z_b", "z_p", "m_p", "I_p", "g", "torque_max", "motor_torque",
        "crank_length", "half_width", mode="before",
    )
    @classmethod
    def _not_null(cls, v: Any) -> Any:
        if v is None:
            raise _fail("must be a positive number, got null (only I_pzz may be null)")
        return v

    @field_validator(*PARAM_BOUNDS, mode="after")
    @classmethod
    def _physical(cls, v: Any, info: Any) -> Any:
        bad = None if v is None else param_range_error(info.field_name, v)
        if bad:
            raise _fail(bad)
        return v

    def overrides(self) -> dict[str, float | None]:
        """The parameters given explicitly, by name."""
        return {k: getattr(self, k) for k in type(self).model_fields if k in self.model_fields_set}


def _axle_pair(v: Any) -> Any:
    """A number (both axles) or ``[beta, gamma]``, each a finite number >= 0."""
    vals = v if isinstance(v, (list, tuple)) else [v]
    if len(vals) not in (1, 2):
        raise _fail(f"must be a number or a list of two numbers [beta, gamma], got {len(vals)} entries")
    try:
        out = [_as_number(e, "a finite number >= 0") for e in vals]
    except ValueError as exc:
        raise _fail(str(exc)) from None
    if min(out) < 0:
        raise _fail(f"must be >= 0 (a friction cannot drive), got {v!r}")
    return out * 2 if len(out) == 1 else out


AxlePair = Annotated[list[float], BeforeValidator(_axle_pair)]


class FrictionConfig(_Section):
    """Friction the thesis's model leaves out: at the u-joint axles and the ball's rolling resistance.

    Each axle resists its rate w [rad/s] with ``viscous * w + coulomb * tanh(w / axle_smoothing)``
    [N m]; the ball resists its plate-frame velocity v with the force
    ``rolling * m_b * g * tanh(|v| / rolling_smoothing)`` along -v. All zero (the default):
    the thesis's frictionless plant, bit for bit.

    Parameters
    ----------
    viscous : float or list of float
        Viscous friction b of each axle [N m s/rad], >= 0: one number for both axles or
        ``[beta, gamma]``.
    coulomb : float or list of float
        Coulomb (dry) friction torque T_c of each axle [N m], >= 0: one number or ``[beta, gamma]``.
    axle_smoothing : float
        Smoothing rate w_s of the Coulomb torque [rad/s], > 0: below it the friction acts as a
        viscous T_c / w_s (keep J w_s / T_c, J about 0.11 kg m^2, well above a fixed integrator step).
    rolling : float
        Rolling-resistance coefficient c_rr of the ball [-] (resisting force / m_b g), >= 0;
        typically 0.001-0.01 for a steel ball on a hard plate.
    rolling_smoothing : float
        Smoothing speed v_s of the rolling resistance [m/s], > 0 (time constant 1.4 v_s / (c_rr g)).
    """

    viscous: AxlePair = Field(default_factory=lambda: [0.0, 0.0])
    coulomb: AxlePair = Field(default_factory=lambda: [0.0, 0.0])
    axle_smoothing: PosFloat = DEFAULT_AXLE_SMOOTHING
    rolling: NonNegFloat = 0.0
    rolling_smoothing: PosFloat = DEFAULT_ROLLING_SMOOTHING

    def parameters(self) -> FrictionParameters:
        """The model's :class:`~ballplate_cli.model.params.FrictionParameters`."""
        return FrictionParameters(viscous=tuple(self.viscous), coulomb=tuple(self.coulomb),
                                  axle_smoothing=self.axle_smoothing, rolling=self.rolling,
                                  rolling_smoothing=self.rolling_smoothing)


def _check_edge(v: Any) -> Any:
    if v is True or v is False or v == "barrier":
        return v
    raise _fail(f"unknown value {v!r}; allowed: true (stop the run off the plate), false, barrier")


class PlantConfig(_Section):
    """Plant model (Chapter 1).

    Parameters
    ----------
    model : {'coupled', 'decoupled', 'linear'}
        Coupled nonlinear (1.1)/(1.4), decoupled nonlinear (1.15)-(1.16) or linear (1.19) model.
    axle_order : {'beta_outer', 'gamma_outer'}
        Which u-joint axle is fixed to the base (the coupled model's geometry).
    params : PlantParamsConfig
        Overrides of the Table 1.1 parameters.
    plate_edge : bool or 'barrier'
        ``true``: classify the run as ``off_plate`` when |x| or |y| exceeds ``half_width`` [m];
        ``false``: ignore the edge; ``barrier``: the ball bounces off the edge with
        ``restitution`` and the run goes on.
    restitution : float
        Coefficient of restitution of the edge barrier, 0..1 (0.5).
    angle_limit : float or None
        U-joint stop [rad] on both plate angles (None: no stop).
    angle_restitution : float
        Coefficient of restitution at the ``angle_limit`` stop, 0..1: 0 zeroes the rate at the
        stop, > 0 bounces it.
    randomize : dict
        Per-run relative standard deviations of named plant parameters, e.g. ``{m_b: 0.1}``:
        the simulated plant is drawn (seeded by ``seed`` and the run) around ``params`` while the
        controller keeps designing on ``controller.model_params`` (default: ``params``).
    allow_offplate_setpoint : bool
        Accept a desired path that leaves the plate (a rose with ``setpoint.r`` > ``half_width``);
        by default such a config is an error naming ``setpoint.r``.
    friction : FrictionConfig
        Axle friction and rolling resistance of the simulated plant (default, ``null`` or all
        coefficients zero: none, the thesis's model); the controller still designs on the
        frictionless model.
    """

    model: PlantModel = "coupled"
    axle_order: AxleOrder = "beta_outer"
    params: PlantParamsConfig = Field(default_factory=PlantParamsConfig)
    plate_edge: Annotated[Any, BeforeValidator(_check_edge)] = True
    allow_offplate_setpoint: Annotated[bool, Field(strict=True)] = False
    restitution: Restitution = 0.5
    angle_limit: AngleLimit | None = None
    angle_restitution: Restitution = 0.0
    randomize: dict[str, float] = Field(default_factory=dict)
    friction: FrictionConfig = Field(default_factory=FrictionConfig)

    def friction_parameters(self) -> FrictionParameters | None:
        """The simulated plant's friction, None when there is none (all coefficients zero)."""
        fp = self.friction.parameters()
        return fp if fp.active else None

    def resolved_friction(self) -> dict[str, Any]:
        """``{"friction": {...}}`` when the plant has friction, else ``{}`` (so the resolved config
        and run id of a frictionless plant stay as they were)."""
        if self.friction_parameters() is None:
            return {}
        return {"friction": {k: (list(v) if isinstance(v, list) else float(v))
                             for k, v in self.friction.model_dump().items()}}

    @property
    def edge_mode(self) -> str:
        """``stop`` (true, the thesis), ``off`` (false) or ``barrier``."""
        if self.plate_edge == "barrier":
            return "barrier"
        return "stop" if self.plate_edge else "off"
