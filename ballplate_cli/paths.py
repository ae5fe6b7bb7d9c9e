"""Safe file names for run and study names, a check that a path stays inside a folder, and the
root of the on-disk caches.

A config's ``name`` is free text (``name: ../../../somewhere`` is valid YAML); it becomes part
of a default output path only through :func:`safe_name`, which keeps ASCII letters, digits,
``_``, ``-`` and inner dots, so the result is always one plain path component.
"""

from __future__ import annotations

import os
import re
import unicodedata
from pathlib import Path

__all__ = ["CACHE_ENV", "MAX_NAME_LENGTH", "cache_dir", "inside", "safe_name"]

#: Longest name kept [characters]; file systems allow 255 bytes per component.
MAX_NAME_LENGTH = 100
#: Environment variable naming the root of the on-disk caches (default ``~/.cache/ballplate``).
CACHE_ENV = "BALLPLATE_CACHE_DIR"


def safe_name(text: object, default: str = "unnamed") -> str:
    """One safe path component from free text: ``'../../x y'`` -> ``'x_y'``.

    Parameters
    ----------
    text : object
        The name (converted with ``str``).
    default : str, optional
        Returned when nothing usable is left.

    Returns
    -------
    str
        Matches ``[A-Za-z0-9_][A-Za-z0-9_.-]*``, at most :data:`MAX_NAME_LENGTH` characters, and
        is never ``.`` or ``..``.
    """
    s = unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode("ascii")
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", s)
    s = re.sub(r"\.{2,}", ".", s)
    s = s.strip("._-")[:MAX_NAME_LENGTH].strip("._-")
    return s or default


def inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    """True when ``path`` (resolved, symlinks followed) lies in ``folder`` or is ``folder``."""
    p = Path(path).resolve()
    f = Path(folder).resolve()
    return p == f or f in p.parents


def cache_dir() -> Path:
    """Root of ballplate's on-disk caches: ``$BALLPLATE_CACHE_DIR``, else ``~/.cache/ballplate``.

    Each cache is a subfolder of it: ``kernels`` (the compiled loop and components,
    :mod:`ballplate_cli.loop.assemble`) and ``optimal`` (the optimal-control solutions,
    :mod:`ballplate_cli.control.optimal_tracking.solver`).
    """
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "ballplate"
