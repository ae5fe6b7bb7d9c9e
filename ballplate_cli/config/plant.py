"""The ``plant`` section: model, u-joint axle order and Table 1.1 parameter overrides."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, field_validator

from ballplate_cli.config.errors import _fail
from ballplate_cli.config.fields import AxleOrder, PlantModel, PosFloat, _Section


class PlantParamsConfig(_Section):
    """Overrides of :class:`~ballplate_cli.model.params.PlantParameters` (only given fields are used).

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

    def overrides(self) -> dict[str, float | None]:
        """The parameters given explicitly, by name."""
        return {k: getattr(self, k) for k in type(self).model_fields if k in self.model_fields_set}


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
    plate_edge : bool
        Classify the run as ``off_plate`` when |x| or |y| exceeds ``half_width`` [m].
    allow_offplate_setpoint : bool
        Accept a desired path that leaves the plate (a rose with ``setpoint.r`` > ``half_width``);
        by default such a config is an error naming ``setpoint.r``.
    """

    model: PlantModel = "coupled"
    axle_order: AxleOrder = "beta_outer"
    params: PlantParamsConfig = Field(default_factory=PlantParamsConfig)
    plate_edge: Annotated[bool, Field(strict=True)] = True
    allow_offplate_setpoint: Annotated[bool, Field(strict=True)] = False
