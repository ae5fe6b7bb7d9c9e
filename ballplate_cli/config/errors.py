"""Configuration errors: :class:`ConfigError`, "did you mean" suggestions, pydantic conversion.

Every problem with a configuration is raised as a :class:`ConfigError` whose ``str()`` is one
line ``"{file}: {field}: {message}"``. Validators raise :func:`_fail` (a pydantic custom error
carrying our message and a sub-path), and :func:`_convert` turns pydantic's
``ValidationError`` into a :class:`ConfigError` naming the dotted field path.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from typing import Any, get_args, get_origin

from pydantic import BaseModel, ValidationError
from pydantic_core import PydanticCustomError

_ROOT = "<root>"
_CLI = "<command line>"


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


def _fail(message: str, subpath: str = "") -> PydanticCustomError:
    """A validation error with our own message; ``subpath`` is appended to pydantic's location."""
    return PydanticCustomError("ballplate", "{message}", {"message": message, "subpath": subpath})


def _num(v: Any) -> str:
    """Short text for a value in a message: ``-1`` rather than ``-1.0``, strings quoted."""
    if isinstance(v, bool) or v is None:
        return {True: "true", False: "false", None: "null"}[v]
    if isinstance(v, float) and math.isfinite(v) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (dict, list, tuple)):
        text = repr(v)
        return text if len(text) <= 60 else text[:57] + "..."
    return repr(v)


def _suggest(word: Any, allowed: Sequence[str]) -> str:
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(allowed), n=1, cutoff=0.7)
    return f" (did you mean '{close[0]}'?)" if close else ""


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
        if cls is None or not isinstance(part, str) or part not in cls.model_fields:
            return None
        cls = _model_class(cls.model_fields[part].annotation)
    return cls


def _join(parts: Sequence[Any]) -> str:
    out = ""
    for p in parts:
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
        field = _join(loc + ([ctx["subpath"]] if ctx.get("subpath") else []))
        return ConfigError(source, field or _ROOT, ctx.get("message", err.get("msg", "")))
    if etype == "extra_forbidden":
        key = loc[-1] if loc else "?"
        parent = _model_at(root, loc[:-1])
        allowed = list(parent.model_fields) if parent is not None else []
        msg = f"unknown field {_num(key)}"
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
