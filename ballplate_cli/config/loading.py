"""Reading configurations: YAML files, ``--set`` overrides, validation.

YAML is read with :mod:`ballplate_cli.config.values` (YAML 1.2 core scalars, duplicate keys
rejected, limits on the file size, nodes and aliases), the same reader as study files and
``--grid`` values.

Public API
----------
load_config(path, overrides=())
    Read a YAML file, apply ``--set path=value`` overrides, validate.
load_raw_config(path, overrides=())
    The same without validating (sweeps expand the raw mapping).
config_from_dict(data, source="<dict>")
    Validate an already-parsed mapping.
parse_override(text)
    Split ``"controller.tau=2"`` into ``(("controller", "tau"), 2)``.
apply_overrides(data, overrides, source)
    Apply ``--set`` strings to a raw (unvalidated) mapping, returning a new mapping.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ballplate_cli.config.errors import _CLI, _ROOT, ConfigError, _convert, _num
from ballplate_cli.config.model import SimulationConfig
from ballplate_cli.config.values import load_yaml_file, parse_value

_PATH_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(?:\.(?:[A-Za-z_][A-Za-z0-9_]*|[0-9]+))*$")


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Parse one ``--set`` override.

    Parameters
    ----------
    text : str
        ``"dotted.path=value"``; the value is parsed by
        :func:`ballplate_cli.config.values.parse_value` (as a YAML file reads it), so
        ``controller.tau=2``, ``setpoint.kind=step``, ``initial_state=[0,0,0,0,0,0,0,0]``,
        ``initial_state={x: 0.1}`` and ``controller.tau=null`` all work; a whole-number
        component indexes an existing list (``disturbances.0.velocity=[0.3, 0]``).

    Returns
    -------
    path : tuple of str
        The keys, e.g. ``("controller", "tau")``.
    value : object
        The parsed value.

    Raises
    ------
    ConfigError
        With field ``"--set"`` when the text is not ``path=value`` or the value is not YAML.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ConfigError(_CLI, "--set", f"expected path=value (e.g. controller.tau=2), got {text!r}")
    path_text, value_text = text.split("=", 1)
    path_text = path_text.strip()
    if not _PATH_RE.match(path_text):
        raise ConfigError(_CLI, "--set", f"bad field path {path_text!r} in {text!r}; expected "
                          "dotted names like controller.gains.R")
    try:
        value = parse_value(value_text)
    except ValueError as exc:
        raise ConfigError(_CLI, "--set", f"{text!r}: {exc}") from None
    return tuple(path_text.split(".")), value


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str] = (),
                    source: str = "<dict>") -> dict[str, Any]:
    """Apply ``--set`` overrides to a raw configuration mapping.

    Parameters
    ----------
    data : mapping
        The raw (unvalidated) configuration; it is not modified.
    overrides : sequence of str
        ``"path=value"`` strings, applied in order (a later one wins). Missing or ``null``
        intermediate sections are created; a value replaces what was there (mappings are not
        merged).
    source : str
        The file name used in errors.

    Returns
    -------
    dict
        A deep copy of ``data`` with the overrides applied.

    Raises
    ------
    ConfigError
        For malformed overrides, or when a path goes through a value that is not a mapping.
    """
    out = copy.deepcopy(dict(data))
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for i, key in enumerate(path):
            where = ".".join(path[: i + 1])
            if isinstance(node, list):  # a whole number indexes an existing element
                if not (key.isdigit() and int(key) < len(node)):
                    raise ConfigError(source, where, f"cannot apply --set {text}: "
                                      f"{'.'.join(path[:i])} is a list of {len(node)}, "
                                      f"{key!r} is not an index in it (0..{len(node) - 1})")
                key = int(key)
            elif not isinstance(node, dict):
                raise ConfigError(source, ".".join(path[:i]), f"cannot apply --set {text}: "
                                  f"{'.'.join(path[:i])} is {_num(node)}, not a mapping")
            if i == len(path) - 1:
                node[key] = value
            else:
                if isinstance(node, dict) and node.get(key) is None:
                    node[key] = {}
                node = node[key]
    return out


def _default_name(source: str) -> str:
    if source.startswith("<"):
        return "unnamed"
    return Path(source).stem or "unnamed"


def config_from_dict(data: Any, source: str = "<dict>") -> SimulationConfig:
    """Validate a parsed configuration mapping.

    Parameters
    ----------
    data : mapping or None
        The configuration; ``None`` means all defaults.
    source : str
        File name used in error messages; its stem is the default ``name``.

    Returns
    -------
    SimulationConfig

    Raises
    ------
    ConfigError
        On the first problem found.
    """
    source = str(source)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(source, _ROOT, "the top level must be a mapping of sections "
                          f"(name, plant, controller, ...), got {type(data).__name__}")
    data = dict(data)
    if data.get("name") is None:
        data["name"] = _default_name(source)
    try:
        cfg = SimulationConfig.model_validate(data)
    except ValidationError as exc:
        raise _convert(exc, source, SimulationConfig) from None
    except ConfigError as exc:
        raise exc.with_file(source) from None
    cfg._source = source
    return cfg


def config_field_value(resolved: Mapping, dotted: str) -> Any:
    """The value a run takes for the dotted field ``dotted`` (``controller.delay``,
    ``disturbances.0.time``), read from the validated config.

    For a field that :meth:`SimulationConfig.resolved` leaves out while it is at its default
    (so that the run ids of configs written before the field existed stay the same), this is
    that default. ``None`` when ``resolved`` is not a valid simulation config or has no such
    field. A section comes back as its plain JSON form.
    """
    try:
        node: Any = config_from_dict(dict(resolved), source="<run>")
    except Exception:  # noqa: BLE001 - not a simulation config: it has no such field
        return None
    for part in dotted.split("."):
        if isinstance(node, (list, tuple)):
            if not part.isdigit() or int(part) >= len(node):
                return None
            node = node[int(part)]
        elif isinstance(node, BaseModel):
            if part not in type(node).model_fields:
                return None
            node = getattr(node, part)
        elif isinstance(node, Mapping):
            if part not in node:
                return None
            node = node[part]
        else:
            return None
    return node.model_dump(mode="json") if isinstance(node, BaseModel) else node


def load_raw_config(path: str | Path, overrides: Sequence[str] = ()) -> dict:
    """Read a YAML configuration file and apply ``--set`` overrides, without validating.

    A sweep expands this raw mapping (not the resolved one), so defaults that depend on other
    fields - such as the per-controller smoothing time constant - follow the swept values.
    Raises :class:`ConfigError` for unreadable files, YAML errors and malformed overrides.
    """
    source = str(path)
    data = load_yaml_file(path, source)  # a regular file within the size and node limits
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(source, _ROOT, "the top level must be a mapping of sections "
                          f"(name, plant, controller, ...), got {type(data).__name__}")
    data = apply_overrides(data, overrides, source)
    return data


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> SimulationConfig:
    """Read, override and validate a YAML configuration file.

    Parameters
    ----------
    path : str or path-like
        The YAML file. Its stem is the default ``name``.
    overrides : sequence of str
        ``--set`` overrides ``"dotted.path=value"`` (see :func:`parse_override`).

    Returns
    -------
    SimulationConfig

    Raises
    ------
    ConfigError
        When the file is missing or unreadable, is not valid YAML (the message gives the line),
        its top level is not a mapping, an override is malformed, or validation fails. An
        error in a field set by an override says so.
    """
    source = str(path)
    data = load_raw_config(path, overrides)
    try:
        return config_from_dict(data, source)
    except ConfigError as exc:
        for text in reversed(list(overrides)):
            opath = text.split("=", 1)[0].strip()
            if exc.field == opath or exc.field.startswith((opath + ".", opath + "[")) \
                    or opath.startswith(exc.field + "."):
                raise ConfigError(exc.file, exc.field, f"{exc.message} (from --set {text})",
                                  exc.line) from None
        raise
