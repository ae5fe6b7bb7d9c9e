"""Public names of a package imported from its submodules on first access (PEP 562).

A package's ``__init__`` lists where each name lives and calls :func:`lazy_exports`, so that a
process importing one submodule (a sweep worker, a single run's figures) does not pay for the
imports of the others.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def lazy_exports(package: str, where: Mapping[str, str],
                 namespace: dict) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: name ``n`` is ``package.<where[n]>.n``,
    imported on first access and then kept in ``namespace`` (the package's globals)."""

    def __getattr__(name: str):
        if name in where:
            value = getattr(importlib.import_module(f"{package}.{where[name]}"), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
