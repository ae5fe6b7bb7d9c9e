"""Field types and validation messages shared by the config schema and the components' own
settings (a controller's section of ``controller``, say ``controller.sliding``).

The config package (:mod:`ballplate_cli.config`) builds its sections from these; a controller
module, which sits below the config layer, declares its own settings section with the same
types, so its messages read exactly like every other field's: ``must be > 0, got -1``,
``unknown value 'x'; allowed: global, plate (did you mean 'plate'?)``. No domain knowledge here.
"""

from __future__ import annotations

import difflib
import math
import reprlib
from collections.abc import Sequence
from typing import Annotated, Any, ClassVar, get_args

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

#: Longest excerpt of a value quoted in a message [characters].
MAX_QUOTED = 40

class _Short(reprlib.Repr):
    """reprlib with head-only strings (never the tail of a long line)."""

    def repr_str(self, x: str, level: int) -> str:
        return repr(x) if len(x) <= self.maxstring else repr(x[: self.maxstring]) + "..."


_SHORT = _Short()
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = MAX_QUOTED
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxset = 10
_SHORT.maxdict = 6
_SHORT.maxlevel = 3
#: Longest text of a value quoted in a message [characters].
_MAX_SHOWN = 60


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to a few dozen characters, without building the full text.

    Strings show their first :data:`MAX_QUOTED` characters only; nested or shared values (YAML
    anchors) are walked only as far as shown, so a value that would expand to gigabytes costs
    nothing here.
    """
    text = _SHORT.repr(value)
    return text if len(text) <= _MAX_SHOWN else text[: _MAX_SHOWN - 3] + "..."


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
        return repr(v) if isinstance(v, float) or v.bit_length() < 128 else "a very large integer"
    return short_repr(v)


#: Similarity (difflib ratio) a name must reach to be suggested; 0.6 still catches a swapped
#: pair of letters in a short name ('tua' -> 'tau').
SUGGEST_CUTOFF = 0.6


def close_match(word: Any, allowed: Sequence[str]) -> str | None:
    """The allowed name closest to a misspelt ``word`` (difflib), or ``None``.

    The one "did you mean" rule of the package: config files (:func:`_suggest`), study files
    (:func:`unknown_name`) and option values all use it.
    """
    if not isinstance(word, str):
        return None
    close = difflib.get_close_matches(word, [str(a) for a in allowed], n=1, cutoff=SUGGEST_CUTOFF)
    return close[0] if close else None


def _suggest(word: Any, allowed: Sequence[str]) -> str:
    """``" (did you mean 'x'?)"`` or ``""`` (the suffix of config-file messages)."""
    close = close_match(word, allowed)
    return f" (did you mean '{close}'?)" if close else ""


def _choice(lit: Any) -> Any:
    """Annotated Literal whose error says which values are allowed."""
    allowed = get_args(lit)

    def check(v: Any) -> Any:
        if not isinstance(v, str) or v not in allowed:
            raise _fail(f"unknown value {_num(v)}; allowed: {', '.join(allowed)}" + _suggest(v, allowed))
        return v

    return Annotated[lit, BeforeValidator(check)]


#: A positive finite number (ints accepted, bools and strings rejected).
PosFloat = Annotated[float, Field(gt=0, strict=True, allow_inf_nan=False)]
#: A non-negative finite number.
NonNegFloat = Annotated[float, Field(ge=0, strict=True, allow_inf_nan=False)]
#: A fraction in [0, 1) (a share of a limit that must leave something).
Fraction = Annotated[float, Field(ge=0, lt=1, strict=True, allow_inf_nan=False)]
#: A finite number.
FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
#: A positive integer.
PosInt = Annotated[int, Field(gt=0, strict=True)]


class Section(BaseModel):
    """Base of every config section: unknown fields are errors, ``null`` means all defaults.

    ``omit_at_default`` names fields left out of the resolved config (and so of the run id that
    seeds a run's random draws) while they hold their default: an option added to a section
    does not re-seed, and so does not change, the runs of configs that do not use it.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    omit_at_default: ClassVar[tuple[str, ...]] = ()

    @model_validator(mode="before")
    @classmethod
    def _null_is_empty(cls, data: Any) -> Any:
        return {} if data is None else data
