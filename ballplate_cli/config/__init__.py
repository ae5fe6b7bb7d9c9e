"""Simulation configuration: YAML schema, validation and ``--set`` overrides (thesis Chapter 3).

A configuration file describes one simulated scenario: plant model, controller, setpoint,
initial state, integration and metrics settings. Every field is optional; the defaults reproduce
the thesis set-up (quadrifolium, r = 0.15 m, T_r = 6 s, FSFB with feed forward on the coupled
plant, ball released at rest from x0 = y0 = 0.075 m). All quantities are SI.

Errors of any kind (missing file, YAML syntax, unknown field, bad value, inconsistent fields) are
raised as :class:`ConfigError`, whose ``str()`` is one line ``"{file}: {field}: {message}"``.

Modules
-------
errors
    :class:`ConfigError`, "did you mean" suggestions, pydantic error conversion.
fields
    Shared field types (from :mod:`ballplate_cli.fieldtypes`), thesis constants (Q (3.14),
    R (3.15); tau per controller is each registry entry's ``default_tau``) and the section base
    class.
plant, controller, setpoint, run_settings
    The sections (``run_settings``: integrator, metrics, output).
effect
    Which settings take effect (for ``summary.json``) and which are ignored (warnings).
model
    :class:`SimulationConfig`, the cross-field checks and :meth:`SimulationConfig.resolved`.
loading
    YAML loading, ``--set`` overrides, :func:`load_config`, :func:`config_from_dict`,
    :func:`load_raw_config`.
"""

from ballplate_cli.config.controller import ControllerConfig, GainsConfig
from ballplate_cli.config.effect import effective_settings, ineffective_settings
from ballplate_cli.config.errors import ConfigError
from ballplate_cli.config.fields import (
    PLANT_PARAM_NAMES,
    STATE_NAMES,
    THESIS_Q_DIAG,
    THESIS_R,
)
from ballplate_cli.config.loading import (
    apply_overrides,
    config_field_value,
    config_from_dict,
    load_config,
    load_raw_config,
    parse_override,
)
from ballplate_cli.config.model import SimulationConfig
from ballplate_cli.config.plant import PlantConfig, PlantParamsConfig
from ballplate_cli.config.run_settings import IntegratorConfig, MetricsConfig, OutputConfig
from ballplate_cli.config.setpoint import ROSE_CURVES, SetpointConfig

__all__ = [
    "ConfigError",
    "ControllerConfig",
    "GainsConfig",
    "IntegratorConfig",
    "LINEAR_GAIN_KINDS",
    "MetricsConfig",
    "OutputConfig",
    "PLANT_PARAM_NAMES",
    "PlantConfig",
    "PlantParamsConfig",
    "ROSE_CURVES",
    "STATE_NAMES",
    "SetpointConfig",
    "SimulationConfig",
    "SlidingConfig",
    "THESIS_Q_DIAG",
    "THESIS_R",
    "THESIS_TAU",
    "apply_overrides",
    "config_field_value",
    "config_from_dict",
    "effective_settings",
    "ineffective_settings",
    "load_config",
    "load_raw_config",
    "parse_override",
]


def __getattr__(name: str):
    # read from the controller registry on first use (importing the config loads no controller)
    if name in ("THESIS_TAU", "LINEAR_GAIN_KINDS"):
        from ballplate_cli.config import fields

        return getattr(fields, name)
    if name == "SlidingConfig":
        from ballplate_cli.control.sliding_mode import SlidingSettings

        return SlidingSettings
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
