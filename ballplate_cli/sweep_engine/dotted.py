"""Dotted access to nested configs: ``get_dotted``, ``set_dotted`` and ``deep_merge``.

A config is a nested dict (as loaded from YAML); a *dotted path* such as
``"controller.gains.kp"`` names one leaf. A component that is a whole number indexes an existing
list: ``"disturbances.0.velocity.1"`` is the y velocity of the first disturbance.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping
from typing import Any

__all__ = ["deep_merge", "get_dotted", "set_dotted", "split_path"]

_MISSING = object()


def split_path(path: str) -> list[str]:
    """Split a dotted path into its keys; raise ValueError on an empty path or component."""
    if not isinstance(path, str) or not path:
        raise ValueError(f"field path must be a non-empty string, got {path!r}")
    return list(_split(path))


@functools.lru_cache(maxsize=4096)
def _split(path: str) -> tuple[str, ...]:
    # a sweep reads the same few paths of every run's config: split each once
    if not isinstance(path, str) or not path:
        raise ValueError(f"field path must be a non-empty string, got {path!r}")
    parts = path.split(".")
    if any(not p.strip() for p in parts):
        raise ValueError(f"invalid field path {path!r}: empty component")
    return tuple(parts)


def get_dotted(cfg: Mapping, path: str, default: Any = _MISSING) -> Any:
    """Read a nested value by dotted path.

    Parameters
    ----------
    cfg : Mapping
        Nested config.
    path : str
        Dotted path, e.g. ``"controller.gains.kp"`` or ``"disturbances.0.time"`` (a whole
        number indexes a list).
    default : object, optional
        Returned when the path does not exist. Without it a missing path raises.

    Returns
    -------
    object
        The value at ``path`` (not copied).

    Raises
    ------
    KeyError
        If the path does not exist and no ``default`` is given.
    """
    node: Any = cfg
    parts = _split(path) if isinstance(path, str) and path else split_path(path)
    for i, key in enumerate(parts):
        if isinstance(node, Mapping) and key in node:
            node = node[key]
        elif _is_index(node, key):
            node = node[int(key)]
        else:
            if default is not _MISSING:
                return default
            where = ".".join(parts[:i]) or "<root>"
            raise KeyError(f"config has no field {path!r} (no key {key!r} under {where})")
    return node


def _is_index(node: Any, key: str) -> bool:
    """True when ``key`` is a whole number indexing an element of the list ``node``."""
    return isinstance(node, list) and key.isdigit() and int(key) < len(node)


def set_dotted(cfg: Mapping, path: str, value: Any) -> dict:
    """Return a deep copy of ``cfg`` with the value at a dotted path replaced.

    Missing intermediate mappings are created; a whole-number component replaces an element of
    an existing list (it does not grow the list). ``cfg`` itself is never modified.

    Parameters
    ----------
    cfg : Mapping
        Nested config.
    path : str
        Dotted path, e.g. ``"setpoint.period"``.
    value : object
        New value (deep-copied into the result).

    Returns
    -------
    dict
        The modified copy.

    Raises
    ------
    TypeError
        If an intermediate component exists but is not a mapping (or a list indexed within its
        length).
    """
    parts = split_path(path)
    out = copy.deepcopy(dict(cfg))
    node = out
    for i, key in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not _is_index(node, key):
                raise TypeError(f"cannot set {path!r}: {'.'.join(parts[:i]) or '<root>'!r} is a "
                                f"list of {len(node)}; {key!r} is not an index in it")
            node = node[int(key)]
            continue
        child = node.get(key, _MISSING)
        if child is _MISSING:
            child = node[key] = {}
        elif not isinstance(child, (dict, list)):
            if isinstance(child, Mapping):
                child = node[key] = dict(child)
            else:
                where = ".".join(parts[: i + 1])
                raise TypeError(
                    f"cannot set {path!r}: {where!r} is a {type(child).__name__}, not a mapping"
                )
        node = child
    if isinstance(node, list):
        if not _is_index(node, parts[-1]):
            raise TypeError(f"cannot set {path!r}: {'.'.join(parts[:-1])!r} is a list of "
                            f"{len(node)}; {parts[-1]!r} is not an index in it")
        node[int(parts[-1])] = copy.deepcopy(value)
    else:
        node[parts[-1]] = copy.deepcopy(value)
    return out



def deep_merge(base: Mapping, over: Mapping) -> dict:
    """Recursive merge: mappings merge key by key, anything else in ``over`` replaces.

    Parameters
    ----------
    base, over : Mapping
        Nested configs; neither is modified.

    Returns
    -------
    dict
        A deep copy of ``base`` with ``over`` merged in.
    """
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out
