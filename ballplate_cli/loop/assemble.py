"""Assemble the closed loop: compile each component once, the loop once, and wire them.

The loop (:mod:`ballplate_cli.loop.kernel`) takes its components as first-class function
arguments, one per slot of :data:`ballplate_cli.loop.slots.SLOTS`. So compile cost grows with
the number of components, not with the number of their combinations:

* **a component** (``"module:function"``; a controller by its module's ``law`` and
  ``state_rate``, called in turn by one slot function) compiles once per machine, with its
  slot's signature, into a small generated
  module in the kernel cache (``$BALLPLATE_CACHE_DIR/kernels``, default
  ``~/.cache/ballplate/kernels``);
* **the loop** compiles once per machine into a copy of :mod:`ballplate_cli.loop.kernel` in the
  same folder, whatever fills its slots;
* a new combination of compiled components only loads what is cached.

Each generated file is named by a hash of the sources it depends on (its module and the
package modules that module imports, followed transitively), so an edited component never runs
stale compiled code and an edit elsewhere recompiles nothing. Numba caches the machine code
beside each file. A compilation holds a per-machine file lock, so parallel processes (sweep
workers, test processes) compile a thing once: the others wait, then load it.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import os
import re
import sys
import warnings
from pathlib import Path
from types import ModuleType

from numba.core.errors import NumbaExperimentalFeatureWarning

from ballplate_cli.control.base import law_is_stateless
from ballplate_cli.loop.slots import (
    CONTROLLER_FUNCTIONS,
    NO_DISTURBANCE,
    SLOT_BY_NAME,
    SLOTS,
    LoopInputs,
    Slots,
)
from ballplate_cli.paths import cache_dir

__all__ = ["Loop", "LoopInputs", "Slots", "assemble", "cache_dir", "first_call_lock"]

PACKAGE = "ballplate_cli"
PACKAGE_DIR = Path(__file__).resolve().parents[1]
KERNEL_MODULE = "ballplate_cli.loop.kernel"
#: Name prefixes of the generated modules: a component in a slot, the loop.
SLOT_MODULE_PREFIX = "ballplate_slot_"
LOOP_MODULE_PREFIX = "ballplate_loop_"



def _kernel_folder() -> Path:
    folder = cache_dir() / "kernels"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


# --- which sources a generated file depends on -------------------------------------------------

def _package_file(name: str) -> Path | None:
    """The source file of package module ``name`` (``ballplate_cli....``), or None."""
    parts = name.split(".")[1:]
    if not parts:
        return PACKAGE_DIR / "__init__.py"
    rel = Path(*parts)
    for cand in (PACKAGE_DIR / rel.with_suffix(".py"), PACKAGE_DIR / rel / "__init__.py"):
        if cand.is_file():
            return cand
    return None


def _module_file(name: str) -> Path:
    if name == PACKAGE or name.startswith(PACKAGE + "."):
        path = _package_file(name)
        if path is not None:
            return path
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin or not os.path.exists(spec.origin):
        raise ValueError(f"component module {name!r} cannot be found")
    return Path(spec.origin)


_IMPORT_RE = re.compile(r"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]*)"
                        r"|import[ \t]+([^\n#]*))", re.M)


def _imported_package_modules(name: str, path: Path) -> set[str]:
    """Package modules that ``path`` (module ``name``) imports anywhere in its source (import
    statements at any indentation, so imports inside functions count too)."""
    out: set[str] = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for m in _IMPORT_RE.finditer(path.read_text()):
        if m.group(3) is not None:
            targets = [part.split()[0] for part in m.group(3).split(",") if part.strip()]
        else:
            mod = m.group(1)
            level = len(mod) - len(mod.lstrip("."))
            if level:
                base = package.split(".")
                base = base[: len(base) - level + 1]
                mod = ".".join(base + ([mod.lstrip(".")] if mod.lstrip(".") else []))
            names = m.group(2).strip("() \t\n").replace("\n", " ").split(",")
            targets = [mod] + [f"{mod}.{n.split()[0]}" for n in names if n.strip()]
        for t in targets:
            if (t == PACKAGE or t.startswith(PACKAGE + ".")) and _package_file(t) is not None:
                out.add(t)
    return out


@functools.lru_cache(maxsize=None)
def source_closure(name: str) -> tuple[Path, ...]:
    """The source files module ``name`` depends on: itself and every package module it imports,
    followed transitively (sorted)."""
    seen: dict[str, Path] = {}
    todo = [name]
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        seen[mod] = path = _module_file(mod)
        todo.extend(_imported_package_modules(mod, path) - seen.keys())
    return tuple(sorted(set(seen.values())))


def _digest(names: tuple[str, ...], text: str) -> str:
    h = hashlib.sha256(text.encode())
    files = sorted({p for n in names for p in source_closure(n)})
    for p in files:
        h.update(str(p.relative_to(PACKAGE_DIR) if p.is_relative_to(PACKAGE_DIR) else p.name).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:20]


def _import_generated(name: str, src: str) -> ModuleType:
    """Write ``src`` as ``<kernel folder>/<name>.py`` (unless it is there) and import it."""
    if name in sys.modules:
        return sys.modules[name]
    folder = _kernel_folder()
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


def _is_cached(dispatcher) -> bool:
    """True when numba's on-disk cache holds compiled code of ``dispatcher`` (its index file
    exists), so its first compilation loads instead of compiling; False when it does not or
    when that cannot be told."""
    cache = getattr(dispatcher, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    return bool(index) and os.path.exists(index)


@contextlib.contextmanager
def _compile_lock(tag: str):
    """The per-machine lock of one compilation; once it is held, Ctrl-C and SIGTERM wait for
    the compilation (see :func:`_signals_deferred`). Waiting for the lock stays interruptible."""
    from filelock import FileLock

    with FileLock(str(_kernel_folder() / f".{tag}.lock")), _signals_deferred():
        yield


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT and SIGTERM until the block ends, then deliver them to the handlers that were
    there before (KeyboardInterrupt, the CLI's one-line report).

    Numba compiles through LLVM callbacks (ctypes): a KeyboardInterrupt raised inside one is
    printed as "Exception ignored" and dropped, so Ctrl-C during a compilation was lost and the
    command ran on. Only in the main thread (the only one that can set handlers)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        prev = signal.getsignal(sig)
        if prev is None:  # set outside Python: leave it alone
            continue
        old[sig] = prev
        signal.signal(sig, lambda signum, _frame: caught.append(signum))
    try:
        yield
    finally:
        for sig, prev in old.items():
            signal.signal(sig, prev)
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)


# --- components --------------------------------------------------------------------------------

_SOURCE_HEADER = '''"""{title} (generated by ballplate_cli.loop.assemble)."""

from numba import njit

from {module} import {imports}


def _compiled(dispatcher):
    # from its Python source here (not loaded from the component's own numba cache, which
    # knows nothing of this file's hash), then cached with this file
    options = {{k: v for k, v in dispatcher.targetoptions.items() if k not in ("cache", "nopython")}}
    return njit(**options)(dispatcher.py_func)
'''

_COMPONENT_BODY = '''

_component = _compiled(_dispatcher)


@njit(cache=True)
def {slot}({args}):
    return _component({args})
'''

_CONTROLLER_BODY = '''

_law = _compiled(_law_dispatcher)
_state_rate = _compiled(_state_rate_dispatcher)


@njit(cache=True)
def controller(t, z, ref, cp, u, aux, ws, dz):
    _law(t, z, ref, cp, u, aux, ws)
    _state_rate(t, z, ref, cp, dz)
'''


def _component_source(slot: str, module: str, function: str) -> str:
    """The generated module of ``module:function`` in ``slot``; the controller slot calls the
    module's law, then its state rate, in one call a stage."""
    if slot == "controller":
        if function != ",".join(CONTROLLER_FUNCTIONS):
            raise ValueError(f"slot controller: expected the functions "
                             f"{','.join(CONTROLLER_FUNCTIONS)!r}, got {function!r}")
        head = _SOURCE_HEADER.format(title=f"Slot ``controller`` filled by the law and state rate of ``{module}``",
                                     module=module,
                                     imports="law as _law_dispatcher, state_rate as _state_rate_dispatcher")
        return head + _CONTROLLER_BODY
    head = _SOURCE_HEADER.format(title=f"Slot ``{slot}`` filled by ``{module}:{function}``", module=module,
                                 imports=f"{function} as _dispatcher")
    return head + _COMPONENT_BODY.format(slot=slot, args=", ".join(SLOT_BY_NAME[slot].args))


class SlotFunction:
    """One component compiled with its slot's signature, passed to the loop by address.

    It follows numba's wrapper-address protocol (``__wrapper_address__``, ``signature``), and
    carries its numba type, so handing it to the loop costs a few microseconds a call.
    """

    def __init__(self, slot: str, module: str, function: str):
        spec = SLOT_BY_NAME[slot]
        self.slot, self.component = slot, f"{module}:{function}"
        src = _component_source(slot, module, function)
        name = f"{SLOT_MODULE_PREFIX}{slot}_{_digest((module, 'ballplate_cli.loop.slots'), src)}"
        self.module_name = name
        self.dispatcher = getattr(_import_generated(name, src), slot)
        self._sig = spec.signature
        self._addr = None
        self._jit_addr = None
        from numba.core import types

        self._numba_type_ = types.FunctionType(spec.signature)

    def is_cached(self) -> bool:
        return bool(self.dispatcher.signatures) or _is_cached(self.dispatcher)

    def compile(self) -> None:
        """Compile (or load from the cache) once; parallel processes wait for the first to
        compile (what the on-disk cache holds already loads without the lock)."""
        if self._addr is not None:
            return
        if not self.dispatcher.signatures:
            if _is_cached(self.dispatcher):
                self.dispatcher.compile(self._sig.args)
            else:
                with _compile_lock(self.module_name):
                    self.dispatcher.compile(self._sig.args)
        from numba.experimental.function_type import _get_jit_address, _get_wrapper_address

        self._addr = _get_wrapper_address(self.dispatcher, self._sig)
        self._jit_addr = _get_jit_address(self.dispatcher, self._sig)

    def __wrapper_address__(self) -> int:
        self.compile()
        return self._addr

    def signature(self):
        return self._sig

    def __call__(self, *args):
        """Call the compiled component from Python (tests, scripts)."""
        self.compile()
        return self.dispatcher(*args)

    def __repr__(self) -> str:
        return f"SlotFunction({self.slot}={self.component})"


@functools.lru_cache(maxsize=None)
def slot_function(slot: str, module: str, function: str) -> SlotFunction:
    """The compiled component ``module:function`` in ``slot`` (one per process)."""
    return SlotFunction(slot, module, function)


@functools.lru_cache(maxsize=1)
def kernel_module() -> ModuleType:
    """The compiled loop (a copy of :mod:`ballplate_cli.loop.kernel` named by its sources' hash)."""
    src = _module_file(KERNEL_MODULE).read_text()
    return _import_generated(f"{LOOP_MODULE_PREFIX}{_digest((KERNEL_MODULE,), src)}", src)


def _install_jit_address_lookup() -> None:
    """Let numba call a :class:`SlotFunction` by its compiled function's own address.

    Numba unboxes a first-class function into two addresses: its C wrapper's (which any object
    of the wrapper-address protocol gives) and, for its own dispatchers only, the compiled
    function's, which it then calls directly (numba's calling convention, about half the cost
    a call). This teaches its lookup (``_get_jit_address``) the second for slot functions; if
    numba ever drops that function, calls take the wrapper and stay correct.
    """
    from numba.experimental import function_type as ft

    original = getattr(ft, "_get_jit_address", None)
    if original is None or getattr(original, "_ballplate", False):
        return

    def _get_jit_address(func, sig):
        if isinstance(func, SlotFunction):
            func.compile()
            return func._jit_addr
        return original(func, sig)

    _get_jit_address._ballplate = True
    ft._get_jit_address = _get_jit_address


_install_jit_address_lookup()


def _is_package_function(py_func) -> bool:
    """True for a Python function of this package or of one of its generated modules."""
    module = getattr(py_func, "__module__", None) or ""
    return module == PACKAGE or module.startswith((PACKAGE + ".", SLOT_MODULE_PREFIX, LOOP_MODULE_PREFIX))


def _install_lean_cache_load() -> None:
    """Load compiled code from numba's on-disk cache without first loading numba's compiler.

    Before it loads a cached function, numba refreshes its compilation context: it imports
    every implementation numba has (array maths, linear algebra, random numbers, typed
    containers, ... and, through them, SciPy's linear algebra), about 0.17 s of every
    process on this machine. Loaded machine code needs none of it: only numba's runtime (the
    memory-management functions compiled code links against), which is initialised here. A
    compilation still refreshes the whole context first (numba's compiler does that itself),
    so a cache miss, or a new function compiled later in the same process, compiles as before.
    Only this package's functions (its modules and the generated ones) load this way; any other
    numba code in the process (a user's, with its own cache) takes numba's path, as does
    everything if numba's cache or runtime ever changes shape.
    """
    try:
        from numba.core.caching import Cache
        from numba.core.runtime import rtsys
    except ImportError:
        return
    original = getattr(Cache, "load_overload", None)
    if (original is None or getattr(original, "_ballplate", False) or not hasattr(Cache, "_load_overload")
            or not hasattr(Cache, "_guard_against_spurious_io_errors") or not hasattr(rtsys, "initialize")):
        return

    def load_overload(self, sig, target_context):
        if not _is_package_function(getattr(self, "_py_func", None)):
            return original(self, sig, target_context)
        rtsys.initialize(target_context)  # what loaded code needs of the context
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)
        # None returned if the ``with`` block swallows an exception (as numba's own)

    load_overload._ballplate = True
    load_overload.__doc__ = original.__doc__
    Cache.load_overload = load_overload


_install_lean_cache_load()


# --- the loop ----------------------------------------------------------------------------------

class Loop:
    """The closed loop with ``slots`` in its slots: call its entry points with the loop's data
    arguments (see :mod:`ballplate_cli.loop.kernel`); the slot functions are passed for you."""

    def __init__(self, slots: Slots):
        self.slots = slots
        self.functions = tuple(slot_function(name, mod, fn) for name, (mod, fn) in slots.components().items())
        self.kernel = kernel_module()
        #: the controller's law is stateless, so a recorded point reuses the evaluation there
        self.stateless = law_is_stateless(slots.controller)
        #: the disturbance slot adds torques (else the loop skips its call)
        self.disturbed = slots.disturbance != NO_DISTURBANCE

    def slot(self, name: str) -> SlotFunction:
        """The function in slot ``name`` (:data:`~ballplate_cli.loop.slots.SLOTS`), callable
        from Python with the slot's arguments."""
        return self.functions[[s.name for s in SLOTS].index(name)]

    @property
    def controller(self) -> SlotFunction:
        """The controller slot's function: ``control(t, z, ref, cp, u, aux, ws, dz)``."""
        return self.slot("controller")

    def cold_parts(self, entry: str) -> set[str]:
        """What calling the entry point ``entry`` would compile: the components and the entry
        point that neither this process nor the on-disk cache holds."""
        fn = getattr(self.kernel, entry)
        cold = {f.component for f in self.functions if not f.is_cached()}
        if not (fn.signatures or _is_cached(fn)):
            cold.add(f"{KERNEL_MODULE}:{entry}")
        return cold

    def _call(self, entry: str, args):
        for f in self.functions:
            f.compile()
        with first_call_lock(self.kernel, entry):
            return getattr(self.kernel, entry)(*self.functions, *args)

    def run_adaptive(self, z0, inputs: LoopInputs, t_end: float, rtol: float, atol: float, h_max: float,
                     max_steps: int, ts: float, n_delay: int):
        """Adaptive Dormand-Prince 5(4) from ``z0`` to ``t_end`` [s] (:func:`~ballplate_cli.loop.kernel.run_adaptive`)."""
        return self._call("run_adaptive", (z0, *inputs, float(t_end), float(rtol), float(atol), float(h_max),
                                           int(max_steps), float(ts), int(n_delay), self.stateless,
                                           self.disturbed))

    def run_fixed(self, z0, inputs: LoopInputs, dt: float, nsteps: int, method: int, ts: float, n_delay: int):
        """Fixed steps of ``dt`` [s] (:func:`~ballplate_cli.loop.kernel.run_fixed`)."""
        return self._call("run_fixed", (z0, *inputs, float(dt), int(nsteps), int(method), float(ts), int(n_delay),
                                        self.stateless, self.disturbed))

    def closed_loop_rhs(self, t: float, z, inputs: LoopInputs, dz):
        """The continuous-time closed loop's dz/dt at (t, z), into ``dz``."""
        i = inputs
        return self._call("closed_loop_rhs", (float(t), z, i.sp, i.pp, i.cp, i.ap, i.dp, dz, self.disturbed))

    def control_record(self, t: float, z, inputs: LoopInputs, U, CMD, FF, FB, S, n: int):
        """Torques and controller outputs of the continuous-time law at (t, z), into row ``n``."""
        i = inputs
        return self._call("control_record", (float(t), z, i.sp, i.cp, i.ap, U, CMD, FF, FB, S, int(n)))


@functools.lru_cache(maxsize=64)
def assemble(slots: Slots = Slots()) -> Loop:
    """The closed loop for ``slots``. Nothing compiles until an entry point is first called."""
    return Loop(slots)


@contextlib.contextmanager
def first_call_lock(module, name: str):
    """Hold a per-machine file lock around the first call in this process of the compiled loop
    function ``module.name`` (numba compiles it, or loads it from its cache, on that call).

    Parallel processes that need it (sweep workers, test processes) then compile it once: the
    others wait, and on their own first call load what the first one cached. Later calls,
    processes that have it already and a first call that the on-disk cache holds (it loads)
    take no lock.
    """
    fn = getattr(module, name)
    if fn.signatures:
        yield
        return
    # calls through first-class functions are what the loop is built on; numba labels the
    # feature experimental whenever it compiles one
    with contextlib.ExitStack() as stack:
        if not _is_cached(fn):
            stack.enter_context(_compile_lock(f"{module.__name__}.{name}"))
        stack.enter_context(warnings.catch_warnings())
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        yield
