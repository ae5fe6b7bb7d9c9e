"""Configuration errors: :class:`ConfigError`, "did you mean" suggestions, pydantic conversion.

Every problem with a configuration is raised as a :class:`ConfigError` whose ``str()`` is one
line ``"{file}: {field}: {message}"``. Validators raise :func:`_fail` (a pydantic custom error
carrying our message and a sub-path), and :func:`_convert` turns pydantic's
``ValidationError`` into a :class:`ConfigError` naming the dotted field path.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any, get_args, get_origin

from pydantic import BaseModel, ValidationError

# the message helpers live below the config layer, so a controller's own settings use them too
from ballplate_cli.fieldtypes import (  # noqa: F401 (re-exported)
    MAX_QUOTED,
    SUGGEST_CUTOFF,
    _fail,
    _num,
    _suggest,
    close_match,
    short_repr,
)

_ROOT = "<root>"
_CLI = "<command line>"

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,%d}$" % (MAX_QUOTED - 1))


def shown_name(key: Any) -> str | None:
    """``'key'`` when ``key`` looks like a field name (letters, digits, ``_``; short), else ``None``.

    A key that is no name at all (a line of some other file read as YAML) is not echoed.
    """
    if isinstance(key, str) and _NAME_RE.match(key):
        return repr(key)
    return None


class ConfigError(Exception):
    """Invalid or unreadable configuration.

    Parameters
    ----------
    file : str
        The configuration file (or ``"<dict>"``, ``"<command line>"``) the error is in.
    field : str
        Dotted path of the offending field, e.g. ``"controller.kind"`` or
        ``"controller.gains.K1[2]"``; ``"<root>"`` for the document as a whole, ``"<yaml>"``
        for syntax errors, ``"<file>"`` for I/O problems and ``"--set"`` for malformed
        overrides.
    message : str
        What is wrong and what is allowed, e.g. ``"must be > 0, got -1"``.
    line : int or None
        1-based line number, for YAML syntax errors.

    Notes
    -----
    ``str(error)`` is always a single line ``"{file}: {field}: {message}"``.
    """

    def __init__(self, file: str, field: str, message: str, line: int | None = None) -> None:
        self.file = str(file)
        self.field = str(field)
        self.message = " ".join(str(message).split())
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.message}"

    def __reduce__(self) -> tuple[Any, ...]:
        # keep the error picklable (parallel sweeps ship exceptions between processes)
        return (type(self), (self.file, self.field, self.message, self.line))

    def with_file(self, file: str) -> "ConfigError":
        """Return a copy of this error attributed to ``file``."""
        return ConfigError(file, self.field, self.message, self.line)


def unknown_name(word: Any, allowed: Sequence[str], what: str = "key",
                 suggestion: str | None = None) -> str:
    """Message for a name that is not allowed, as study files word it.

    ``"unknown key; did you mean 'periods'? (allowed: base, claims, ...)"``; ``what`` replaces
    ``key`` (e.g. ``"controller kind 'pid'"``), ``suggestion`` replaces the closest allowed
    name (e.g. by a dotted path built from it).
    """
    close = close_match(word, allowed)
    if close is not None and suggestion is None:
        suggestion = close
    hint = f"; did you mean '{suggestion}'?" if close is not None else ""
    return f"unknown {what}{hint} (allowed: {', '.join(str(a) for a in allowed)})"


def first_unknown_key(data: Any, root: type[BaseModel],
                      prefix: Sequence[str] = ()) -> tuple[list[str], list[str]] | None:
    """The first key of the nested mapping ``data`` that the config model ``root`` lacks.

    Walks the keys only (values are not validated), section by section, into every field that
    is itself a config section; fields of other types (mappings such as ``sensors``, lists) are
    not entered. Returns ``(path, allowed)``: the dotted path of the key as a list of parts and
    the field names allowed where it stands; ``None`` if every key is known.
    """
    if not isinstance(data, dict):
        return None
    fields = section_fields(root)
    for key, value in data.items():
        if key not in fields:
            return [*prefix, str(key)], list(fields)
        section = fields[key]
        if section is not None:
            found = first_unknown_key(value, section, [*prefix, key])
            if found is not None:
                return found
    return None


def unknown_dotted_field(name: str, root: type[BaseModel]) -> tuple[int, list[str]] | None:
    """Check a dotted config field name such as ``controller.sample_rate`` against ``root``.

    Returns ``(i, allowed)`` when part ``i`` of the name is not a field of the section that the
    parts before it name (``allowed``: that section's fields); ``None`` when the name is known
    or leads into a field that is not a section (e.g. ``sensors.position.noise``). A
    whole-number part indexes a list (``disturbances.0.time``).
    """
    cls: type[BaseModel] | None = root
    in_list = False
    for i, part in enumerate(name.split(".")):
        if part.isdigit() and in_list:  # a list index: the element's section (if any) follows
            in_list = False
            continue
        if cls is None:
            return None
        fields = section_fields(cls)
        if part not in fields:
            return i, list(fields)
        in_list = part in cls.model_fields and _is_list(cls.model_fields[part].annotation)
        cls = fields[part]
    return None


def _is_list(annotation: Any) -> bool:
    """True for ``list[...]`` / ``tuple[...]`` annotations (also inside ``Optional``/unions)."""
    origin = get_origin(annotation)
    if origin in (list, tuple):
        return True
    return origin is not None and any(_is_list(a) for a in get_args(annotation))


def section_fields(cls: type[BaseModel]) -> dict[str, type[BaseModel] | None]:
    """Field name -> the config section model it holds (None for any other field), in order.

    A field marked as a controller's own section (:class:`~ballplate_cli.config.controller.
    OwnSection`) holds the model its controller's entry declares, and a model with
    ``extra_sections()`` (the ``controller`` section) also accepts the sections that registered
    controllers declare beyond its own fields.
    """
    out: dict[str, type[BaseModel] | None] = {}
    for name, info in cls.model_fields.items():
        found = _model_class(info.annotation)
        for meta in info.metadata:
            if found is None and hasattr(meta, "section_model"):
                found = meta.section_model()
        out[name] = found
    extra = getattr(cls, "extra_sections", None)
    if extra is not None:
        out.update(extra())
    return out


def _model_class(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation) if get_origin(annotation) is not None else ():
        found = _model_class(arg)
        if found is not None:
            return found
    return None


def _model_at(root: type[BaseModel], loc: Sequence[Any]) -> type[BaseModel] | None:
    """The section model at ``loc`` below ``root`` (for the allowed fields of an unknown one)."""
    cls: type[BaseModel] | None = root
    for part in loc:
        if cls is None or not isinstance(part, str):
            return None
        cls = section_fields(cls).get(part)
    return cls


_PATH_PART_RE = re.compile(r"^[A-Za-z0-9_.\[\]-]{1,80}$")


def _join(parts: Sequence[Any]) -> str:
    out = ""
    for p in parts:
        if isinstance(p, str) and not _PATH_PART_RE.match(p):
            p = "<key>"  # a key that is no name is not echoed (it may be another file's line)
        if isinstance(p, int):
            out += f"[{p}]"
        elif out and not str(p).startswith("["):
            out += f".{p}"
        else:
            out += str(p)
    return out


_MESSAGES = {
    "greater_than": lambda e: f"must be > {_num(e['ctx']['gt'])}, got {_num(e['input'])}",
    "greater_than_equal": lambda e: f"must be >= {_num(e['ctx']['ge'])}, got {_num(e['input'])}",
    "less_than": lambda e: f"must be < {_num(e['ctx']['lt'])}, got {_num(e['input'])}",
    "less_than_equal": lambda e: f"must be <= {_num(e['ctx']['le'])}, got {_num(e['input'])}",
    "float_type": lambda e: f"must be a number, got {_num(e['input'])}",
    "float_parsing": lambda e: f"must be a number, got {_num(e['input'])}",
    "finite_number": lambda e: f"must be a finite number, got {_num(e['input'])}",
    "int_type": lambda e: f"must be an integer, got {_num(e['input'])}",
    "int_parsing": lambda e: f"must be an integer, got {_num(e['input'])}",
    "int_from_float": lambda e: f"must be an integer, got {_num(e['input'])}",
    "bool_type": lambda e: f"must be true or false, got {_num(e['input'])}",
    "bool_parsing": lambda e: f"must be true or false, got {_num(e['input'])}",
    "string_type": lambda e: f"must be a text, got {_num(e['input'])}",
    "string_too_short": lambda e: "must not be empty",
    "model_type": lambda e: f"must be a mapping, got {_num(e['input'])}",
    "dict_type": lambda e: f"must be a mapping, got {_num(e['input'])}",
    "list_type": lambda e: f"must be a list, got {_num(e['input'])}",
}


def _convert(exc: ValidationError, source: str, root: type[BaseModel]) -> ConfigError:
    """The first error of ``exc`` (raised validating the model ``root``) as a ConfigError."""
    err = exc.errors(include_url=False)[0]
    loc = list(err.get("loc", ()))
    etype = err.get("type", "")
    ctx = err.get("ctx") or {}
    if etype == "ballplate":
        sub = ctx.get("subpath")
        field = _join(loc + ([sub] if sub not in (None, "") else []))
        return ConfigError(source, field or _ROOT, ctx.get("message", err.get("msg", "")))
    if etype == "extra_forbidden":
        key = loc[-1] if loc else "?"
        parent = _model_at(root, loc[:-1])
        allowed = list(section_fields(parent)) if parent is not None else []
        name = shown_name(key)
        if name is None:  # not a field name at all: do not echo it (it may be another file's line)
            msg = "unknown field: a key that is not a field name"
            if allowed:
                msg += f"; allowed: {', '.join(allowed)}"
            return ConfigError(source, _join(loc) or _ROOT, msg)
        msg = f"unknown field {name}"
        if allowed:
            msg += f"; allowed: {', '.join(allowed)}" + _suggest(key, allowed)
        return ConfigError(source, _join(loc) or _ROOT, msg)
    if etype == "value_error":
        msg = str(err.get("msg", "")).removeprefix("Value error, ")
    elif etype in _MESSAGES:
        try:
            msg = _MESSAGES[etype](err)
        except (KeyError, TypeError):
            msg = str(err.get("msg", ""))
    else:
        msg = str(err.get("msg", ""))
    return ConfigError(source, _join(loc) or _ROOT, msg)
