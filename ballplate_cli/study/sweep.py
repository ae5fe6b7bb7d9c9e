"""Parameter sweeps: expansion of a base config over axes, and resilient parallel execution.

A *config* is a nested dict (as loaded from YAML). A sweep is a base config plus *axes*, each a
``(dotted_field, values)`` pair such as ``("setpoint.period", [3.0, 3.25, ...])`` or
``("controller.kind", ["integral", "sliding_mode"])``. :func:`expand` takes the cartesian
product of the axes and :func:`run_sweep` executes one run per resulting config.

Every run is identified by :func:`run_id`, a hash of its fully resolved config, so a sweep can be
interrupted (Ctrl-C, ``kill -9``, a crashed machine) and restarted with the same arguments: runs
already recorded in ``out_dir/records.jsonl`` are skipped.

Output files in ``out_dir``
---------------------------
``records.jsonl``
    Append-only log, one JSON object per finished run, written by the parent process only, each
    line flushed and fsync'ed as soon as the run finishes. It is the source of truth for resume.
    A truncated last line (crash during a write) is discarded on the next start.
``runs.csv``
    The table of all finished runs of the sweep, in expansion order, one row per run. It is
    regenerated from the records and replaced atomically (temp file + ``os.replace``)
    periodically and at the end, so a reader never sees a half-written file.
``.sweep.lock``
    Advisory lock (POSIX ``flock``) that stops two sweeps writing into the same directory at
    the same time. Released by the OS when the process dies.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

try:  # POSIX only; on other platforms the directory lock is skipped.
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

__all__ = [
    "BACKENDS",
    "RECORDS_FILE",
    "RUNS_FILE",
    "SweepLockedError",
    "canonical_json",
    "expand",
    "get_dotted",
    "parse_grid",
    "parse_periods",
    "read_records",
    "run_id",
    "run_sweep",
    "set_dotted",
    "varying_fields",
]

#: Name of the append-only record log inside ``out_dir``.
RECORDS_FILE = "records.jsonl"
#: Name of the results table inside ``out_dir``.
RUNS_FILE = "runs.csv"
#: Accepted values of ``run_sweep(backend=...)``.
BACKENDS = ("serial", "loky", "dask")

#: Default step of a ``start:stop`` period range [s].
DEFAULT_PERIOD_STEP = "0.25"
#: Upper bound on the number of values a period range may expand to (catches typos).
MAX_RANGE_VALUES = 100_000

#: Result columns placed right after the swept fields in ``runs.csv``; ``wall_time`` goes last.
_LEADING_RESULT_COLUMNS = ("status", "failure_time", "lsed_normalized")
_TRAILING_RESULT_COLUMNS = ("wall_time",)

_MISSING = object()


# --------------------------------------------------------------------------------------------
# Dotted access
# --------------------------------------------------------------------------------------------


def _split_path(path: str) -> list[str]:
    if not isinstance(path, str) or not path:
        raise ValueError(f"field path must be a non-empty string, got {path!r}")
    parts = path.split(".")
    if any(not p.strip() for p in parts):
        raise ValueError(f"invalid field path {path!r}: empty component")
    return parts


def get_dotted(cfg: Mapping, path: str, default: Any = _MISSING) -> Any:
    """Read a nested value by dotted path.

    Parameters
    ----------
    cfg : Mapping
        Nested config.
    path : str
        Dotted path, e.g. ``"controller.gains.kp"``. Only mappings are traversed (no list
        indices).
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
    parts = _split_path(path)
    for i, key in enumerate(parts):
        if not isinstance(node, Mapping) or key not in node:
            if default is not _MISSING:
                return default
            where = ".".join(parts[:i]) or "<root>"
            raise KeyError(f"config has no field {path!r} (no key {key!r} under {where})")
        node = node[key]
    return node


def set_dotted(cfg: Mapping, path: str, value: Any) -> dict:
    """Return a deep copy of ``cfg`` with the value at a dotted path replaced.

    Missing intermediate mappings are created. ``cfg`` itself is never modified.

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
        If an intermediate component exists but is not a mapping.
    """
    parts = _split_path(path)
    out = copy.deepcopy(dict(cfg))
    node = out
    for i, key in enumerate(parts[:-1]):
        child = node.get(key, _MISSING)
        if child is _MISSING:
            child = node[key] = {}
        elif not isinstance(child, dict):
            if isinstance(child, Mapping):
                child = node[key] = dict(child)
            else:
                where = ".".join(parts[: i + 1])
                raise TypeError(
                    f"cannot set {path!r}: {where!r} is a {type(child).__name__}, not a mapping"
                )
        node = child
    node[parts[-1]] = copy.deepcopy(value)
    return out


# --------------------------------------------------------------------------------------------
# Axis specs
# --------------------------------------------------------------------------------------------


def _decimal(text: str, what: str, spec: str) -> Decimal:
    token = text.strip()
    try:
        value = Decimal(token)
    except InvalidOperation:
        raise ValueError(
            f"invalid period spec {spec!r}: {what} {token!r} is not a number"
        ) from None
    if not value.is_finite():
        raise ValueError(f"invalid period spec {spec!r}: {what} {token!r} is not finite")
    return value


def parse_periods(spec: str) -> list[float]:
    """Parse a ``--periods`` specification into a list of periods [s].

    Accepted forms:

    * ``"start:stop"`` -- inclusive range with the default step of 0.25 s;
    * ``"start:stop:step"`` -- inclusive range with an explicit step;
    * ``"p1,p2,..."`` -- an explicit list (a single number is a one-element list).

    Ranges are computed in decimal arithmetic, ``start + k * step``, so ``"3:4:0.1"`` gives
    exactly ``3.0, 3.1, ..., 4.0`` (no accumulated float error) and ``stop`` is included when it
    lies on the grid. When it does not (``"3:4:0.3"``) the last value is the largest grid point
    below ``stop``.

    Parameters
    ----------
    spec : str
        The specification.

    Returns
    -------
    list of float
        Periods in the given order [s]. All are finite and > 0.

    Raises
    ------
    ValueError
        On empty specs, non-numbers, ``stop < start``, ``step <= 0``, non-positive periods, or
        ranges longer than ``MAX_RANGE_VALUES``.
    """
    if not isinstance(spec, str):
        raise ValueError(f"period spec must be a string, got {type(spec).__name__}")
    text = spec.strip()
    if not text:
        raise ValueError("empty period spec; use start:stop[:step] or a list like 3,3.5,4")
    if ":" in text and "," in text:
        raise ValueError(
            f"invalid period spec {spec!r}: use either start:stop[:step] or a comma-separated "
            "list, not both"
        )
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (2, 3):
            raise ValueError(
                f"invalid period spec {spec!r}: expected start:stop or start:stop:step"
            )
        start = _decimal(parts[0], "start", spec)
        stop = _decimal(parts[1], "stop", spec)
        step = _decimal(parts[2] if len(parts) == 3 else DEFAULT_PERIOD_STEP, "step", spec)
        if step <= 0:
            raise ValueError(f"invalid period spec {spec!r}: step must be > 0, got {parts[2]}")
        if stop < start:
            raise ValueError(
                f"invalid period spec {spec!r}: stop ({parts[1].strip()}) is less than "
                f"start ({parts[0].strip()})"
            )
        n_steps = int((stop - start) // step)
        if n_steps + 1 > MAX_RANGE_VALUES:
            raise ValueError(
                f"invalid period spec {spec!r}: {n_steps + 1} values exceed the limit of "
                f"{MAX_RANGE_VALUES}; check the step"
            )
        values = [start + k * step for k in range(n_steps + 1)]
    else:
        items = text.split(",")
        if any(not item.strip() for item in items):
            raise ValueError(f"invalid period spec {spec!r}: empty list item")
        values = [_decimal(item, "period", spec) for item in items]
    bad = [v for v in values if v <= 0]
    if bad:
        raise ValueError(f"invalid period spec {spec!r}: periods must be > 0, got {bad[0]}")
    return [float(v) for v in values]


_INT_RE = re.compile(r"[-+]?[0-9]+")
_FLOAT_RE = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")
_SPECIAL_FLOATS = {
    ".inf": math.inf, ".Inf": math.inf, ".INF": math.inf,
    "+.inf": math.inf, "+.Inf": math.inf, "+.INF": math.inf,
    "-.inf": -math.inf, "-.Inf": -math.inf, "-.INF": -math.inf,
    ".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan,
}  # fmt: skip
_BOOLS = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False}
_NULLS = {"null", "Null", "NULL", "~"}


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
    tok = token.strip()
    if not tok:
        raise ValueError(f"invalid grid spec {spec!r}: empty value")
    if tok[0] in "'\"[{":
        try:
            return yaml.safe_load(tok)
        except yaml.YAMLError as exc:
            raise ValueError(
                f"invalid grid spec {spec!r}: cannot parse value {tok!r}: {exc}"
            ) from None
    if _INT_RE.fullmatch(tok):
        return int(tok, 10)
    if _FLOAT_RE.fullmatch(tok):
        return float(tok)
    if tok in _SPECIAL_FLOATS:
        return _SPECIAL_FLOATS[tok]
    if tok in _BOOLS:
        return _BOOLS[tok]
    if tok in _NULLS:
        return None
    return tok


def parse_grid(spec: str) -> tuple[str, list]:
    """Parse a ``--grid`` specification ``"dotted.field=v1,v2,..."``.

    Values are YAML scalars resolved with the YAML 1.2 core schema: decimal integers
    (``10``, ``010`` is ten), floats (``0.5``, ``1e-3``, ``.inf``, ``.nan``), booleans
    (``true``/``false``), null (``null``, ``~``), and strings otherwise. Unlike YAML 1.1 (PyYAML),
    ``yes``/``no``/``on``/``off`` stay strings. Quoted values (``'1'``, ``"a,b"``) are strings and
    may contain commas; flow collections (``[1, 2]``, ``{a: 1}``) are parsed with YAML.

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
        _split_path(field)
    except ValueError:
        raise ValueError(f"invalid grid spec {spec!r}: bad field name {field!r}") from None
    if not rhs.strip():
        raise ValueError(f"invalid grid spec {spec!r}: no values after '='")
    values = [_parse_scalar(tok, spec) for tok in _split_top_level(rhs, spec)]
    return field, values


# --------------------------------------------------------------------------------------------
# Expansion and identity
# --------------------------------------------------------------------------------------------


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
        If an axis has no values or a field appears in two axes.
    """
    names = [name for name, _ in axes]
    for name in names:
        _split_path(name)
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"field(s) swept by more than one axis: {sorted(dup)}")
    value_lists = []
    for name, values in axes:
        values = list(values)
        if not values:
            raise ValueError(f"axis {name!r} has no values")
        value_lists.append(values)
    configs = []
    for combo in itertools.product(*value_lists):
        cfg = copy.deepcopy(dict(base))
        for name, value in zip(names, combo):
            cfg = set_dotted(cfg, name, value)
        configs.append(cfg)
    return configs


def _canonical(obj: Any) -> Any:
    if isinstance(obj, Mapping):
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
    return hashlib.sha256(canonical_json(resolved_cfg).encode("ascii")).hexdigest()[:16]


def _flatten(cfg: Mapping, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def varying_fields(configs: Sequence[Mapping]) -> list[str]:
    """Dotted names of the leaf fields whose value differs between configs.

    Used as the default ``swept_fields`` of :func:`run_sweep`. Order is first appearance in the
    configs. Lists are leaves. A field swept over a single value is not detected; pass
    ``swept_fields`` explicitly in that case.

    Parameters
    ----------
    configs : sequence of Mapping
        The expanded configs.

    Returns
    -------
    list of str
        The varying fields.
    """
    flats = [_flatten(c) for c in configs]
    names: dict[str, None] = {}
    for flat in flats:
        names.update(dict.fromkeys(flat))
    varying = []
    for name in names:
        seen = {json.dumps(_canonical(f.get(name, "<missing>")), sort_keys=True) for f in flats}
        if len(seen) > 1:
            varying.append(name)
    return varying


# --------------------------------------------------------------------------------------------
# Worker side
# --------------------------------------------------------------------------------------------


def _json_value(value: Any) -> Any:
    """Result value -> JSON-safe value (non-finite floats become ``None``)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    return str(value)


def _execute(run_fn: Callable[[dict], Mapping], cfg: dict) -> dict:
    """Call ``run_fn`` and turn its outcome into a JSON-safe result dict. Never raises Exception."""
    t0 = time.perf_counter()
    try:
        result = run_fn(cfg)
        if not isinstance(result, Mapping):
            raise TypeError(f"run_fn must return a dict, got {type(result).__name__}")
        out = {str(k): _json_value(v) for k, v in result.items()}
        out.setdefault("status", "ok")
    except Exception as exc:  # any failure of one run becomes an error row
        message = str(exc).strip() or "(no message)"
        out = {"status": "error", "error": f"{type(exc).__name__}: {message}"}
    out.setdefault("wall_time", time.perf_counter() - t0)
    return out


def _task(run_fn: Callable[[dict], Mapping], index: int, rid: str, cfg: dict) -> tuple:
    """Unit of work shipped to a worker; returns ``(index, run_id, result)``."""
    return index, rid, _execute(run_fn, cfg)


# --------------------------------------------------------------------------------------------
# Record log, lock, table
# --------------------------------------------------------------------------------------------


class SweepLockedError(RuntimeError):
    """Another live process is running a sweep into the same output directory."""


class _DirLock:
    def __init__(self, out_dir: Path):
        self.path = out_dir / ".sweep.lock"
        self.fd: int | None = None

    def __enter__(self):
        if fcntl is None:  # pragma: no cover
            return self
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            raise SweepLockedError(
                f"another sweep is writing to {self.path.parent}; wait for it or use another --out"
            ) from None
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)  # releases the flock
            self.fd = None


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def read_records(path: str | os.PathLike, repair: bool = False) -> list[dict]:
    """Read a ``records.jsonl`` log, tolerating a crash in the middle of a write.

    Parameters
    ----------
    path : path-like
        The log file. A missing file gives an empty list.
    repair : bool, optional
        If true and the file ends with an incomplete line (no trailing newline and not valid
        JSON), truncate the file to its last complete line so appends start on a fresh line. A
        complete JSON object that only lacks its newline is kept and the newline is added.

    Returns
    -------
    list of dict
        The records in file order. Unparseable lines and lines without a string ``run_id`` are
        skipped (with a warning on stderr for lines other than a truncated last one).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return []
    records: list[dict] = []
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" if the file ends with a newline
    bad = 0
    for raw in lines:
        rec = _parse_record(raw)
        if rec is None:
            if raw.strip():
                bad += 1
        else:
            records.append(rec)
    if bad:
        print(f"sweep: warning: skipped {bad} malformed line(s) in {path}", file=sys.stderr)
    if tail.strip():
        rec = _parse_record(tail)
        if rec is not None:
            records.append(rec)
            if repair:
                with open(path, "ab") as fh:
                    fh.write(b"\n")
                    fh.flush()
                    os.fsync(fh.fileno())
        elif repair:
            os.truncate(path, len(data) - len(tail))
    return records


def _parse_record(raw: bytes) -> dict | None:
    try:
        rec = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        return None
    if not isinstance(rec, dict) or not isinstance(rec.get("run_id"), str):
        return None
    return rec


class _RecordLog:
    """Append-only JSONL writer: one ``os.write`` per record, then fsync, under a lock."""

    def __init__(self, path: Path):
        self.path = path
        self._lock = threading.Lock()
        existed = path.exists()
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if not existed:
            _fsync_dir(path.parent)

    def append(self, record: Mapping) -> None:
        line = json.dumps(record, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
        data = (line + "\n").encode("utf-8")
        with self._lock:
            view = memoryview(data)
            while view:
                written = os.write(self._fd, view)
                view = view[written:]
            os.fsync(self._fd)

    def close(self) -> None:
        with self._lock:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None


def _build_table(
    runs: Sequence[tuple[int, str, dict]], records: Mapping[str, dict], swept_fields: Sequence[str]
) -> pd.DataFrame:
    rows = []
    extra: dict[str, None] = {}
    fixed = {"run_id", *swept_fields, *_LEADING_RESULT_COLUMNS, *_TRAILING_RESULT_COLUMNS}
    for _, rid, cfg in runs:
        rec = records.get(rid)
        if rec is None:
            continue
        row = {"run_id": rid}
        for field in swept_fields:
            row[field] = get_dotted(cfg, field, None)
        for key, value in rec.items():
            if key not in row:
                row[key] = value
                if key not in fixed:
                    extra[key] = None
        rows.append(row)
    columns = [
        "run_id",
        *swept_fields,
        *_LEADING_RESULT_COLUMNS,
        *extra,
        *_TRAILING_RESULT_COLUMNS,
    ]
    return pd.DataFrame(rows, columns=columns)


def _write_csv_atomic(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            df.to_csv(fh, index=False)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


def _fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, sec = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m{sec:02d}s" if hours else f"{minutes}m{sec:02d}s"


def _stderr_is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class _Progress:
    """Rich bar on a terminal, plain ``sweep: ...`` lines otherwise, or nothing."""

    LOG_EVERY_S = 60.0

    def __init__(self, progress: bool | str, total: int, done: int):
        if progress in (True, "auto"):
            mode = "rich" if _stderr_is_tty() else "log"
        elif progress in (False, None, "off"):
            mode = "off"
        elif progress in ("rich", "log"):
            mode = progress
        else:
            raise ValueError(
                f"progress must be True, False, 'auto', 'rich', 'log' or 'off', got {progress!r}"
            )
        self.mode = mode
        self.total = total
        self.done = done
        self.initial = done
        self.errors = 0
        self.t0 = time.monotonic()
        self._last_log = self.t0
        self._last_decile = self._decile(done)
        self._bar = None

    def _decile(self, done: int) -> int:
        return (10 * done) // self.total if self.total else 10

    def _line(self, text: str) -> None:
        if self._bar is not None:
            self._bar.console.print(text, markup=False, highlight=False)
        elif self.mode != "off":
            print(text, file=sys.stderr, flush=True)

    def start(self, n_todo: int, backend: str, jobs: str) -> None:
        skipped = self.done
        msg = f"sweep: {self.total} runs"
        if skipped:
            msg += f" ({skipped} already done, {n_todo} to run)"
        msg += f", backend {backend}, jobs {jobs}"
        self._line(msg)
        if self.mode == "rich" and n_todo:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("runs"),
                TimeElapsedColumn(),
                TextColumn("elapsed,"),
                TimeRemainingColumn(),
                TextColumn("remaining"),
                console=Console(stderr=True),
            )
            self._bar.start()
            self._task = self._bar.add_task("sweep", total=self.total, completed=self.done)

    def _status(self) -> str:
        elapsed = time.monotonic() - self.t0
        ran = self.done - self.initial
        left = self.total - self.done
        remaining = elapsed / ran * left if ran else math.inf
        text = f"sweep: {self.done}/{self.total} runs done, {_fmt_duration(elapsed)} elapsed"
        if left:
            text += f", ~{_fmt_duration(remaining)} remaining"
        if self.errors:
            text += f" ({self.errors} error{'s' if self.errors != 1 else ''})"
        return text

    def advance(self, status: Any) -> None:
        self.done += 1
        if status == "error":
            self.errors += 1
        if self._bar is not None:
            self._bar.advance(self._task)
            return
        if self.mode != "log":
            return
        now = time.monotonic()
        decile = self._decile(self.done)
        if decile > self._last_decile or now - self._last_log >= self.LOG_EVERY_S:
            self._last_decile = decile
            self._last_log = now
            if self.done < self.total:  # the final line is printed by finish()
                self._line(self._status())

    def stop(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def finish(self, out_dir: Path) -> None:
        self.stop()
        self._line(self._status() + f"; results in {out_dir / RUNS_FILE}")


# --------------------------------------------------------------------------------------------
# Execution
# --------------------------------------------------------------------------------------------


def _iter_results(
    todo: Sequence[tuple[int, str, dict]],
    run_fn: Callable,
    backend: str,
    n_jobs: int,
    scheduler: Any,
) -> Iterator[tuple[int, str, dict]]:
    if not todo:
        return
    if backend == "serial":
        for index, rid, cfg in todo:
            yield _task(run_fn, index, rid, cfg)
        return

    from joblib import Parallel, delayed, parallel_config

    tasks = (delayed(_task)(run_fn, index, rid, cfg) for index, rid, cfg in todo)
    options = dict(return_as="generator_unordered", batch_size=1, pre_dispatch="2*n_jobs")
    if backend == "loky":
        yield from Parallel(n_jobs=n_jobs, backend="loky", **options)(tasks)
        return

    from dask.distributed import Client

    owned = None
    if isinstance(scheduler, Client):
        client = scheduler
    elif scheduler is None:
        client = owned = Client(
            n_workers=max(1, n_jobs if n_jobs > 0 else os.cpu_count() or 1),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
    else:
        client = owned = Client(scheduler, set_as_default=False)
    try:
        with parallel_config(backend="dask", client=client):
            yield from Parallel(n_jobs=n_jobs, **options)(tasks)
    finally:
        if owned is not None:
            owned.close()


def run_sweep(
    configs: Iterable[Mapping],
    run_fn: Callable[[dict], Mapping],
    out_dir: str | os.PathLike,
    jobs: int | None = None,
    backend: str = "loky",
    scheduler: Any = None,
    swept_fields: Sequence[str] | None = None,
    progress: bool | str = "auto",
    csv_interval: float = 10.0,
    retry_errors: bool = False,
) -> pd.DataFrame:
    """Run one simulation per config, in parallel, recording results incrementally.

    Parameters
    ----------
    configs : iterable of Mapping
        Fully resolved configs, usually from :func:`expand`. Their order is the row order of the
        table. Configs with the same :func:`run_id` are run once and give one row.
    run_fn : callable
        ``run_fn(config) -> dict`` of flat results (``status``, ``failure_time``,
        ``lsed_normalized``, ..., ``wall_time``). For the ``loky`` and ``dask`` backends it must
        be picklable by reference, i.e. a module-level function importable in the workers.
        An ``Exception`` it raises becomes a row with ``status="error"`` and
        ``error="<Type>: <message>"``; the sweep continues. A missing ``status`` defaults to
        ``"ok"``, a missing ``wall_time`` is measured around the call [s]. Non-finite floats are
        stored as null (NaN in the table).
    out_dir : path-like
        Output directory, created if needed; see the module docstring for its files.
    jobs : int, optional
        Parallel workers. Default: ``os.cpu_count()`` for ``loky``; all worker threads of the
        cluster for ``dask`` (and as many single-threaded local workers when no ``scheduler``
        is given). Ignored by ``serial``.
    backend : {"loky", "serial", "dask"}
        ``serial`` runs in this process; ``loky`` uses joblib worker processes; ``dask`` runs
        joblib on a ``dask.distributed`` cluster.
    scheduler : str or dask.distributed.Client, optional
        For ``dask``: scheduler address such as ``"tcp://127.0.0.1:8786"``, or an existing
        client (left open). ``None`` starts a temporary local cluster.
    swept_fields : sequence of str, optional
        Dotted fields copied into every record and table row after ``run_id``. Default:
        :func:`varying_fields` of ``configs``.
    progress : bool or {"auto", "rich", "log", "off"}
        ``True``/``"auto"``: a rich progress bar when stderr is a terminal, else plain
        ``sweep: 12/40 runs done, 3.2 s elapsed, ~7.4 s remaining`` lines on stderr (every 10 %
        and at least every minute, and at the end). ``False``/``"off"``: no progress output.
    csv_interval : float, optional
        Minimum time between intermediate rewrites of ``runs.csv`` [s]; it is always written at
        the end and on interruption.
    retry_errors : bool, optional
        If true, runs recorded with ``status="error"`` are run again instead of skipped.

    Returns
    -------
    pandas.DataFrame
        The table written to ``runs.csv``: columns ``run_id``, the swept fields, ``status``,
        ``failure_time``, ``lsed_normalized``, the other result keys in order of first
        appearance (including ``error``), and ``wall_time``; one row per unique run, in
        expansion order.

    Raises
    ------
    KeyboardInterrupt
        Re-raised after a clean stop: finished runs are kept in ``records.jsonl``, ``runs.csv``
        is written, in-flight runs are abandoned and a resume hint is printed. Calling again
        with the same arguments resumes.
    SweepLockedError
        If another process is running a sweep into ``out_dir``.
    ValueError
        On an unknown backend or progress mode.

    Notes
    -----
    Resume: records already in ``records.jsonl`` whose ``run_id`` belongs to ``configs`` are
    not run again; for duplicated ids the last record wins. Records of other configs are kept
    in the log but not shown in the table. A crash of the infrastructure itself (a killed loky
    worker, a lost dask scheduler) stops the sweep like an interruption; rerun to resume.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if jobs is not None and (not isinstance(jobs, int) or jobs == 0 or jobs < -1):
        raise ValueError(f"jobs must be a positive integer or -1, got {jobs!r}")
    configs = [dict(c) for c in configs]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fields = list(swept_fields) if swept_fields is not None else varying_fields(configs)

    runs: list[tuple[int, str, dict]] = []
    seen: set[str] = set()
    for index, cfg in enumerate(configs):
        rid = run_id(cfg)
        if rid not in seen:
            seen.add(rid)
            runs.append((index, rid, cfg))

    if backend == "serial":
        n_jobs, jobs_label = 1, "1"
    elif backend == "loky":
        n_jobs = jobs if jobs not in (None, -1) else (os.cpu_count() or 1)
        jobs_label = str(n_jobs)
    else:
        n_jobs = jobs if jobs is not None else -1
        jobs_label = "all cluster threads" if n_jobs == -1 else str(n_jobs)

    records_path = out_dir / RECORDS_FILE
    runs_path = out_dir / RUNS_FILE
    with _DirLock(out_dir):
        records: dict[str, dict] = {}
        for rec in read_records(records_path, repair=True):
            records[rec["run_id"]] = rec
        if retry_errors:
            records = {k: v for k, v in records.items() if v.get("status") != "error"}
        todo = [run for run in runs if run[1] not in records]
        reporter = _Progress(progress, total=len(runs), done=len(runs) - len(todo))
        reporter.start(len(todo), backend, jobs_label)
        log = _RecordLog(records_path)
        last_csv = time.monotonic()
        results = _iter_results(todo, run_fn, backend, n_jobs, scheduler)
        try:
            for _index, rid, result in results:
                cfg = configs[_index]
                record = {"run_id": rid}
                for field in fields:
                    record[field] = _json_value(get_dotted(cfg, field, None))
                for key, value in result.items():
                    if key not in record:
                        record[key] = value
                log.append(record)
                records[rid] = record
                reporter.advance(record.get("status"))
                if time.monotonic() - last_csv >= csv_interval:
                    _write_csv_atomic(_build_table(runs, records, fields), runs_path)
                    last_csv = time.monotonic()
        except BaseException as exc:
            reporter.stop()
            results.close()
            log.close()
            for rec in read_records(records_path):
                records.setdefault(rec["run_id"], rec)
            _write_csv_atomic(_build_table(runs, records, fields), runs_path)
            n_done = sum(1 for _, rid, _ in runs if rid in records)
            what = "interrupted" if isinstance(exc, KeyboardInterrupt) else "aborted"
            print(
                f"sweep {what}: {n_done}/{len(runs)} runs recorded in {records_path}. "
                "Run the same command again to resume; recorded runs are skipped.",
                file=sys.stderr,
                flush=True,
            )
            raise
        results.close()
        log.close()
        table = _build_table(runs, records, fields)
        _write_csv_atomic(table, runs_path)
        reporter.finish(out_dir)
    return table
