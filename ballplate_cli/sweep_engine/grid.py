"""Sweep grids: ``--grid`` specs, cartesian expansion, canonical JSON, run ids, varying fields.

A sweep is a base config plus *axes*, each a ``(dotted_field, values)`` pair such as
``("setpoint.period", [3.0, 3.25, ...])`` or ``("controller.kind", ["integral",
"sliding_mode"])``. :func:`expand` takes the cartesian product of the axes. Every run is
identified by :func:`run_id`, a hash of its fully resolved config, which is what makes a sweep
resumable.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ballplate_cli.config.fields import is_label_field
from ballplate_cli.config.values import parse_value
from ballplate_cli.sweep_engine.dotted import set_dotted, split_path
from ballplate_cli.sweep_engine.periods import MAX_RANGE_VALUES

__all__ = ["MAX_RUNS", "canonical_json", "check_run_count", "expand", "flatten", "parse_grid",
           "run_id", "varying_fields"]

#: Most runs one sweep or study may expand to: the limit of a period range
#: (:data:`~ballplate_cli.sweep_engine.periods.MAX_RANGE_VALUES`), applied to the whole product.
MAX_RUNS = MAX_RANGE_VALUES


def check_run_count(lengths: Sequence[tuple[str, int]]) -> int:
    """The number of runs of a product of axes, refused beyond :data:`MAX_RUNS`.

    ``lengths`` are ``(name, number of values)`` pairs; the product is computed from them
    before anything is expanded. Raises ``ValueError`` naming the axes and the count.
    """
    total = math.prod(n for _, n in lengths)
    if total > MAX_RUNS:
        detail = " x ".join(f"{n} {name}" for name, n in lengths)
        count = str(total) if total < 10**15 else f"more than 10^{len(str(total)) - 1}"
        raise ValueError(f"{count} runs ({detail}) exceed the limit of {MAX_RUNS} runs per "
                         "sweep; use fewer values")
    return total

def _split_top_level(text: str, spec: str) -> list[str]:
    """Split on commas that are not inside quotes or ``[]``/``{}``."""
    items: list[str] = []
    buf: list[str] = []
    depth = 0
    quote: str | None = None
    for ch in text:
        if quote is not None:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
            if depth < 0:
                raise ValueError(f"invalid grid spec {spec!r}: unbalanced brackets")
        elif ch == "," and depth == 0:
            items.append("".join(buf))
            buf = []
            continue
        buf.append(ch)
    if quote is not None:
        raise ValueError(f"invalid grid spec {spec!r}: unterminated quote")
    if depth != 0:
        raise ValueError(f"invalid grid spec {spec!r}: unbalanced brackets")
    items.append("".join(buf))
    return items


def _parse_scalar(token: str, spec: str) -> Any:
    """One ``--grid`` value, read by :func:`~ballplate_cli.config.values.parse_value`."""
    if not token.strip():
        raise ValueError(f"invalid grid spec {spec!r}: empty value")
    try:
        return parse_value(token)
    except ValueError as exc:
        raise ValueError(f"invalid grid spec {spec!r}: {exc}") from None


def parse_grid(spec: str) -> tuple[str, list]:
    """Parse a ``--grid`` specification ``"dotted.field=v1,v2,..."``.

    Each value is read by :func:`ballplate_cli.config.values.parse_value`, exactly as ``--set``
    and a YAML file read it (YAML 1.2 core schema): integers (``10``, ``010`` is ten), floats
    (``0.5``, ``1e-3``, ``1e7``, ``.inf``, ``.nan``), booleans (``true``/``false``), null
    (``null``, ``~``), and strings otherwise (``yes``/``no``/``on``/``off`` stay strings). Quoted
    values (``'1'``, ``"a,b"``) are strings and may contain commas; flow collections
    (``[1e7, 1e8]``, ``{a: 1}``) may too, and their items follow the same rules.

    Parameters
    ----------
    spec : str
        The specification, e.g. ``"controller.kind=integral,sliding_mode"``.

    Returns
    -------
    tuple of (str, list)
        The dotted field name and its values in the given order.

    Raises
    ------
    ValueError
        If ``=`` is missing, the field name or a value is empty, or quotes/brackets are
        unbalanced.
    """
    if not isinstance(spec, str) or "=" not in spec:
        raise ValueError(f"invalid grid spec {spec!r}: expected field=value1,value2,...")
    field, _, rhs = spec.partition("=")
    field = field.strip()
    if not field or re.search(r"\s", field):
        raise ValueError(f"invalid grid spec {spec!r}: bad field name {field!r}")
    try:
        split_path(field)
    except ValueError:
        raise ValueError(f"invalid grid spec {spec!r}: bad field name {field!r}") from None
    if not rhs.strip():
        raise ValueError(f"invalid grid spec {spec!r}: no values after '='")
    values = [_parse_scalar(tok, spec) for tok in _split_top_level(rhs, spec)]
    return field, values



def expand(base: Mapping, axes: Sequence[tuple[str, Sequence]]) -> list[dict]:
    """Cartesian product of axes applied to a base config.

    The order is deterministic: the first axis varies slowest, the last fastest (like nested
    ``for`` loops in axis order), and values keep their given order.

    Parameters
    ----------
    base : Mapping
        Base config; not modified.
    axes : sequence of (str, sequence)
        ``(dotted_field, values)`` pairs; e.g. the periods axis is
        ``("setpoint.period", parse_periods("3:10"))``.

    Returns
    -------
    list of dict
        One independent deep copy per combination. With no axes, ``[deepcopy(base)]``.

    Raises
    ------
    ValueError
        If an axis has no values, a field appears in two axes or the product has more than
        :data:`MAX_RUNS` runs (checked before anything is expanded).
    """
    names = [name for name, _ in axes]
    for name in names:
        split_path(name)
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"field(s) swept by more than one axis: {sorted(dup)}")
    value_lists = []
    for name, values in axes:
        values = list(values)
        if not values:
            raise ValueError(f"axis {name!r} has no values")
        value_lists.append(values)
    check_run_count([(name, len(values)) for name, values in zip(names, value_lists)])
    configs = []
    for combo in itertools.product(*value_lists):
        cfg = copy.deepcopy(dict(base))
        for name, value in zip(names, combo):
            cfg = set_dotted(cfg, name, value)
        configs.append(cfg)
    return configs


def _canonical(obj: Any) -> Any:
    t = type(obj)  # the plain types of a parsed config first: abstract-class checks are slow
    if t is str or t is bool or obj is None:
        return obj
    if t is int:
        return obj
    if t is float:
        if math.isfinite(obj) and obj.is_integer() and abs(obj) < 2**53:
            return int(obj)
        return obj
    if t is list or t is tuple:
        return [_canonical(v) for v in obj]
    if t is dict or isinstance(obj, Mapping):
        out = {}
        for key, value in obj.items():
            skey = str(key)
            if skey in out:
                raise TypeError(f"config keys collide after conversion to str: {key!r}")
            out[skey] = _canonical(value)
        return out
    if isinstance(obj, np.ndarray):
        return _canonical(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        if math.isfinite(obj) and obj.is_integer() and abs(obj) < 2**53:
            return int(obj)
        return float(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"config value of type {type(obj).__name__} is not JSON-like: {obj!r}")


def canonical_json(cfg: Mapping) -> str:
    """Canonical JSON text of a config, the input of :func:`run_id`.

    Keys are sorted, separators are compact, output is ASCII. Values are normalized so that
    equal configs give equal text: tuples and numpy arrays become lists, numpy scalars become
    Python scalars, floats are written with ``repr`` (shortest round-trip form), and a float
    with an integral value equals the integer (``6.0`` and ``6`` hash the same, so a YAML
    ``period: 6`` matches the swept ``6.0``). Booleans are not numbers here.

    Parameters
    ----------
    cfg : Mapping
        Fully resolved config.

    Returns
    -------
    str
        The canonical text.

    Raises
    ------
    TypeError
        On values that are not JSON-like (other than path-like objects, written as strings).
    """
    return json.dumps(
        _canonical(cfg), sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True
    )


def run_id(resolved_cfg: Mapping) -> str:
    """Stable identifier of a run: the first 16 hex digits of SHA-256 of its canonical JSON.

    The id depends only on the config content (see :func:`canonical_json`), not on dict order,
    the process, ``PYTHONHASHSEED`` or the platform, so it can be used to resume a sweep.

    Parameters
    ----------
    resolved_cfg : Mapping
        The fully resolved config of the run (after sweep values are applied).

    Returns
    -------
    str
        16 lowercase hexadecimal characters.
    """
    return run_id_of_text(canonical_json(resolved_cfg))


def run_id_of_text(text: str) -> str:
    """:func:`run_id` of a config given its :func:`canonical_json` text."""
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:16]


def flatten(cfg: Mapping, prefix: str = "") -> dict[str, Any]:
    """Leaves of a nested config by dotted name (empty mappings and lists are leaves)."""
    out: dict[str, Any] = {}
    _flatten_into(cfg, prefix, out)
    return out


def _flatten_into(cfg: Mapping, prefix: str, out: dict[str, Any]) -> None:
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        t = type(value)  # the common types first: the Mapping check is slow
        if (t is dict or (t not in _NOT_MAPPINGS and isinstance(value, Mapping))) and value:
            _flatten_into(value, name + ".", out)
        else:
            out[name] = value


_NOT_MAPPINGS = frozenset((str, int, float, bool, type(None), list, tuple))


def varying_fields(configs: Sequence[Mapping]) -> list[str]:
    """Dotted names of the leaf fields whose value differs between configs.

    Used as the default ``swept_fields`` of :func:`run_sweep`. Order is first appearance in the
    configs. Lists are leaves. A field swept over a single value is not detected; pass
    ``swept_fields`` explicitly in that case. The fields that only name a run or its folder
    (:data:`~ballplate_cli.config.fields.LABEL_FIELDS`: ``name``, ``output.dir``) differ
    between every two runs of a study but are never an axis, so they are not reported.

    Parameters
    ----------
    configs : sequence of Mapping
        The expanded configs.

    Returns
    -------
    list of str
        The varying fields.
    """
    flats = [flatten(c) for c in configs]
    names: dict[str, None] = {}
    for flat in flats:
        names.update(dict.fromkeys(flat))
    varying = []
    for name in names:
        if is_label_field(name):
            continue
        v0 = flats[0].get(name, _MISSING)
        k0 = None
        for f in flats[1:]:
            v = f.get(name, _MISSING)
            # the same object, or an equal plain scalar of the same type, has the same key
            if v is v0 or (type(v) is type(v0) and type(v) in _PLAIN and v == v0):
                continue
            if k0 is None:
                k0 = _value_key(v0)
            if _value_key(v) != k0:
                varying.append(name)
                break
    return varying


#: Leaf types whose equal values of one type always have equal canonical JSON (a float's text
#: is its repr, or an integral float's integer; NaN is not equal to itself, so it takes the
#: general comparison).
_PLAIN = (str, int, float, bool)


_MISSING = "<missing>"


def _value_key(value: Any) -> Any:
    """Equal for two leaf values exactly when their canonical JSON texts are equal (the same
    normalization as :func:`canonical_json`: ``6.0`` equals ``6``, ``True`` does not equal
    ``1``, every NaN equals every NaN), without writing JSON for a plain scalar."""
    c = _canonical(value)
    if isinstance(c, (list, dict)):
        return json.dumps(c, sort_keys=True)
    if isinstance(c, float) and c != c:
        return (float, "nan")
    return (type(c), c)

