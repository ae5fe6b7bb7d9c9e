"""Simulation configuration: YAML schema, validation and ``--set`` overrides (thesis Chapter 3).

Public API: :func:`load_config`, :func:`config_from_dict`, :func:`load_raw_config`,
:func:`parse_override`, :func:`apply_overrides`, :class:`ConfigError` and
:class:`SimulationConfig`.
"""

from ballplate_cli.config.schema import (
    ConfigError,
    SimulationConfig,
    apply_overrides,
    config_from_dict,
    load_config,
    load_raw_config,
    parse_override,
)

__all__ = ["ConfigError", "SimulationConfig", "apply_overrides", "config_from_dict", "load_config",
           "load_raw_config", "parse_override"]
