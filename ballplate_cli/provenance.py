"""Provenance of an output folder: what produced it, when, with which code and environment.

:func:`build_provenance` returns a plain JSON-serialisable dict; :func:`write_provenance` writes
it as ``provenance.json`` into an output folder (atomically). ``simulate`` writes one per run
folder and sweeps/studies one per sweep folder, so a folder can be traced back (and re-created)
months later: the command line, the package version, the git commit of the checkout the code
was run from, the UTC creation time, the Python and package versions, the machine, and the
resolved configuration.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

#: Distributions whose versions are recorded (those installed; missing ones are omitted).
PACKAGES = ("numpy", "scipy", "numba", "pandas", "sympy", "pydantic", "pyyaml", "typer",
            "matplotlib", "joblib", "dask", "distributed", "control", "pyarrow")

#: File name written by :func:`write_provenance`.
PROVENANCE_FILE = "provenance.json"

_PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    """Installed versions of ``names`` (distribution names), skipping missing ones.

    Read from the names of the ``*.dist-info`` folders on ``sys.path`` (``name-version``, the
    first path entry holding the name wins, as for :func:`importlib.metadata.version`): one
    directory listing instead of a metadata lookup per name, which cost every command writing
    provenance 35-40 ms. A distribution found only as an ``*.egg-info`` folder without its
    version in the name is asked from :mod:`importlib.metadata`.
    """
    found = _installed_versions()
    out = {}
    for name in names:
        version = found.get(_normalized(name))
        if version == "":
            try:
                version = metadata.version(name)
            except Exception:  # noqa: BLE001 - not found, or a folder without its metadata file: left out
                continue
        if version:
            out[name] = version
    return out


def _normalized(name: str) -> str:
    """A distribution name as PEP 503 compares them (``PyYAML``, ``pyyaml``, ``py_yaml``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _installed_versions() -> dict[str, str]:
    """Normalized distribution name -> version ("" when the folder name does not say)."""
    out: dict[str, str] = {}
    for entry in sys.path:
        try:
            listing = os.listdir(entry or ".")
        except OSError:
            continue
        for folder in listing:
            if folder.endswith(".dist-info"):
                stem = folder[:-len(".dist-info")]
            elif folder.endswith(".egg-info"):
                stem = folder[:-len(".egg-info")]
            else:
                continue
            name, _, rest = stem.partition("-")
            out.setdefault(_normalized(name), rest.split("-")[0])
    return out


def git_commit(root: str | os.PathLike = _PACKAGE_ROOT) -> dict[str, Any] | None:
    """The git commit of the checkout holding the code, or ``None`` outside a checkout.

    Returns
    -------
    dict or None
        ``{"commit": <40 hex digits>, "dirty": bool}``; ``dirty`` is true when tracked files
        differ from the commit (the results may then not be reproducible from the commit alone).
    """
    root = Path(root)
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                 "--untracked-files=no"], capture_output=True, text=True,
                                timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(),
            "dirty": bool(status.stdout.strip()) if status.returncode == 0 else None}


def machine_info() -> dict[str, Any]:
    """Operating system, architecture, processor, logical CPU count and host name."""
    return {"system": platform.system(), "release": platform.release(),
            "platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor() or None, "cpu_count": os.cpu_count(),
            "hostname": platform.node() or None}


def build_provenance(config: dict, command: list[str] | None = None) -> dict:
    """Provenance record of an output folder.

    Parameters
    ----------
    config : dict
        The resolved configuration (for a sweep: the resolved base config), stored as is.
    command : list of str or None
        The command line; ``None`` = ``sys.argv`` with the program name reduced to
        ``ballplate`` when it is the installed script or ``python -m ballplate_cli.cli``.

    Returns
    -------
    dict
        ``command`` (list of str), ``version`` (of ballplate), ``git_commit`` (40 hex digits or
        ``None`` when not run from a git checkout), ``git_dirty`` (bool or None), ``created``
        (UTC, ISO 8601 with ``Z``), ``python`` (version), ``python_executable``, ``packages``
        (name -> version), ``machine`` (dict) and ``config``.
    """
    from ballplate_cli._version import __version__

    if command is None:
        command = _argv()
    git = git_commit()
    return {
        "command": [str(c) for c in command],
        "version": __version__,
        "git_commit": None if git is None else git["commit"],
        "git_dirty": None if git is None else git["dirty"],
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z"),
        "python": platform.python_version(),
        "python_executable": sys.executable,
        "packages": package_versions(),
        "machine": machine_info(),
        "config": config,
    }


def write_provenance(out_dir: str | os.PathLike, config: dict,
                     command: list[str] | None = None) -> Path:
    """Write :func:`build_provenance` as ``out_dir/provenance.json`` atomically; return its path."""
    from ballplate_cli.atomic import atomic_write_text

    path = Path(out_dir) / PROVENANCE_FILE
    atomic_write_text(path, json.dumps(build_provenance(config, command), indent=2) + "\n")
    return path


def _argv() -> list[str]:
    argv = list(sys.argv)
    if not argv:
        return []
    prog = Path(argv[0]).name
    if prog in ("ballplate", "cli.py", "__main__.py") or prog.endswith("ballplate_cli/cli.py"):
        argv[0] = "ballplate"
    return argv
