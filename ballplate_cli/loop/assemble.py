"""Assemble the compiled closed loop from its components (one specialized module per combination).

The loop's source is :mod:`ballplate_cli.loop.kernel_template`. :func:`assemble` writes a copy of
it whose ``# SLOT:`` import lines name the chosen components, into the kernel cache
(``$BALLPLATE_CACHE_DIR/kernels``, default ``~/.cache/ballplate/kernels``), and imports it;
numba caches the compiled machine code beside it, so a combination compiles once per machine.
The file name is a hash of the template, the slot choices and the source of every module the
loop can call (so an edited component never runs stale compiled code).

A component is named ``"module:function"``; a controller by its module, which must define
``law`` and ``state_rate`` (see :mod:`ballplate_cli.control.base`).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import importlib.util
import os
import re
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from types import ModuleType

PACKAGE_DIR = Path(__file__).resolve().parents[1]
TEMPLATE = Path(__file__).with_name("kernel_template.py")
#: Package folders whose code the loop calls; their sources enter the kernel's hash.
_HASHED_DIRS = ("loop", "control", "model", "setpoints", "hardware")

_SLOT_RE = re.compile(r"^from (\S+) import (\w+) as (\w+)  # SLOT:(\w+)$", re.M)


@dataclass(frozen=True)
class Slots:
    """The components of one closed loop, each ``"module:function"`` (controller: a module)."""

    plant: str = "ballplate_cli.model.plant:thesis_plant"
    controller: str = "ballplate_cli.control.feedforward"
    sensor: str = "ballplate_cli.loop.components:measure_ideal"
    estimator: str = "ballplate_cli.loop.components:estimate_none"
    actuator: str = "ballplate_cli.loop.components:saturate"
    disturbance: str = "ballplate_cli.loop.components:no_disturbance"
    event: str = "ballplate_cli.loop.components:apply_no_event"
    contact: str = "ballplate_cli.loop.components:edge_stop"

    def imports(self) -> dict[str, tuple[str, str]]:
        """Template slot tag -> (module, function)."""
        out = {}
        for f in fields(self):
            spec = getattr(self, f.name)
            if f.name == "controller":
                out["controller_law"] = (spec, "law")
                out["controller_state"] = (spec, "state_rate")
                continue
            mod, sep, fn = spec.partition(":")
            if not sep or not fn:
                raise ValueError(f"slot {f.name}: expected 'module:function', got {spec!r}")
            out[f.name] = (mod, fn)
        return out


def cache_dir() -> Path:
    """Root of ballplate's on-disk caches (``BALLPLATE_CACHE_DIR`` or ``~/.cache/ballplate``)."""
    env = os.environ.get("BALLPLATE_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "ballplate"


@functools.lru_cache(maxsize=1)
def _package_digest() -> str:
    h = hashlib.sha256()
    for d in _HASHED_DIRS:
        for p in sorted((PACKAGE_DIR / d).rglob("*.py")):
            h.update(str(p.relative_to(PACKAGE_DIR)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _module_source(name: str) -> bytes:
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin or not os.path.exists(spec.origin):
        raise ValueError(f"component module {name!r} cannot be found")
    return Path(spec.origin).read_bytes()


def kernel_source(slots: Slots) -> str:
    """The template's source with its slot imports replaced by ``slots``."""
    chosen = slots.imports()
    text = TEMPLATE.read_text()

    def repl(m: re.Match) -> str:
        tag, alias = m.group(4), m.group(3)
        mod, fn = chosen[tag]
        return f"from {mod} import {fn} as {alias}  # SLOT:{tag}"

    out, n = _SLOT_RE.subn(repl, text)
    if n != len(chosen):
        raise RuntimeError(f"kernel template has {n} slot lines, expected {len(chosen)}")
    return out


@functools.lru_cache(maxsize=64)
def assemble(slots: Slots = Slots()) -> ModuleType:
    """The compiled loop module for ``slots`` (``run_adaptive``, ``run_fixed``, ...)."""
    src = kernel_source(slots)
    h = hashlib.sha256(src.encode())
    h.update(_package_digest().encode())
    for mod, _ in sorted(set(slots.imports().values())):
        if not mod.startswith("ballplate_cli."):
            h.update(_module_source(mod))
    digest = h.hexdigest()[:20]
    name = f"ballplate_loop_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    folder = cache_dir() / "kernels"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(src)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


@contextlib.contextmanager
def first_call_lock(module: ModuleType, name: str):
    """Hold a per-machine file lock around the first call in this process of the compiled loop
    function ``module.name`` (numba compiles it, or loads it from its cache, on that call).

    Parallel processes that need the same loop (sweep workers, test processes) then compile it
    once: the others wait, and on their own first call load what the first one cached. Later
    calls, and processes that have it already, take no lock.
    """
    if getattr(module, name).signatures:
        yield
        return
    from filelock import FileLock

    folder = cache_dir() / "kernels"
    folder.mkdir(parents=True, exist_ok=True)
    with FileLock(str(folder / f".{module.__name__}.{name}.lock")):
        yield


def loop_is_cached(module: ModuleType, name: str) -> bool:
    """True when numba's on-disk cache holds compiled code of ``module.name`` for this
    interpreter (its index file exists), so the first call loads instead of compiling; False
    when it does not or when that cannot be told."""
    cache = getattr(getattr(module, name, None), "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    return bool(index) and os.path.exists(index)

