"""The sweep's files: the append-only record log ``records.jsonl`` and the table ``runs.csv``.

``records.jsonl``
    Append-only log, one JSON object per finished run, written by the parent process only, each
    line flushed and fsync'ed as soon as the run finishes. It is the source of truth for resume.
    A truncated last line (crash during a write) is discarded on the next start.
``runs.csv``
    The table of every finished run in the folder (all the sweeps appended to it), one row per
    run, in the order the runs' configs were first written (a sweep's expansion order). It is
    regenerated from the records and replaced atomically (temp file + ``os.replace``), so a
    reader never sees a half-written file.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pandas is imported where a table is built: a worker needs none
    import pandas as pd

from ballplate_cli.loop.trajectory import STATUSES as SIMULATION_STATUSES
from ballplate_cli.sweep_engine.dotted import get_dotted

__all__ = [
    "RECORDS_FILE",
    "RETRIED",
    "RUNS_FILE",
    "RUN_STATUSES",
    "UNFINISHED",
    "OutputFolderError",
    "RecordLog",
    "build_table",
    "fsync_dir",
    "json_value",
    "os_cause",
    "read_records",
    "storage_message",
    "write_csv_atomic",
]

#: Name of the append-only record log inside ``out_dir``.
RECORDS_FILE = "records.jsonl"
#: Name of the results table inside ``out_dir``.
RUNS_FILE = "runs.csv"

#: Statuses of runs that did not produce a simulation result: ``error`` (``run_fn`` raised),
#: ``crashed`` (the run killed its worker process twice), ``timeout`` (stopped at ``run_timeout``).
UNFINISHED = ("error", "crashed", "timeout")
#: Unfinished statuses that a rerun always runs again (the rest only with ``retry_errors``).
RETRIED = ("crashed", "timeout")
#: Every status a run's record can have: the simulator's, then the unfinished ones.
RUN_STATUSES = SIMULATION_STATUSES + UNFINISHED

#: Result columns placed right after the swept fields in ``runs.csv``; ``wall_time`` goes last.
_LEADING_RESULT_COLUMNS = ("status", "failure_time", "lsed_normalized")
_TRAILING_RESULT_COLUMNS = ("wall_time",)


class OutputFolderError(ValueError):
    """The output folder cannot hold the sweep's files: not a folder, not creatable, not
    writable, full, or deleted or moved while the sweep ran. The message is one line that
    starts with the path and says the cause."""


def os_cause(exc: OSError) -> str:
    """The cause of an ``OSError`` in words: ``"no space left on device"``."""
    text = exc.strerror or str(exc) or type(exc).__name__
    return text[:1].lower() + text[1:]


def storage_message(exc: OSError, path: str | os.PathLike) -> str:
    """``"<path>: <cause>"`` for an ``OSError`` met while writing the sweep file ``path``."""
    return f"{path}: {os_cause(exc)}"


def json_value(value: Any) -> Any:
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
        return [json_value(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): json_value(v) for k, v in value.items()}
    return str(value)



def fsync_dir(path: Path) -> None:
    """fsync a directory so a new entry in it survives a crash (no-op where unsupported)."""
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


#: Longest time [s] a written record waits for its fsync. Every record is written to the file
#: (``os.write``) as soon as its run finishes, so a crashed, killed or interrupted sweep keeps
#: it; the fsync, which only matters if the machine itself goes down, is batched: one per
#: record cost more than a short run does.
FSYNC_INTERVAL = 1.0


class RecordLog:
    """Append-only JSONL writer: one ``os.write`` per record under a lock; fsync'ed
    ``fsync_interval`` [s] after the first record not yet synced (a timer; 0: after every
    record) and on :meth:`close`.

    Before each record it checks that ``path`` still names the file it opened (same device and
    inode): a folder deleted or moved during the sweep raises :class:`OutputFolderError` instead
    of writing records into a file nobody can find.
    """

    def __init__(self, path: Path, fsync_interval: float = FSYNC_INTERVAL):
        self.path = path
        self._fsync_interval = fsync_interval
        self._timer: threading.Timer | None = None  # pending fsync of the records written
        self._lock = threading.Lock()
        existed = path.exists()
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        st = os.fstat(self._fd)
        self._identity = (st.st_dev, st.st_ino)
        if not existed:
            fsync_dir(path.parent)

    def _check_identity(self) -> None:
        try:
            st = os.stat(self.path)
            same = (st.st_dev, st.st_ino) == self._identity
        except OSError:
            same = False
        if not same:
            raise OutputFolderError(
                f"{self.path.parent}: the output folder was deleted or moved while the sweep "
                "was running; stopped, nothing more was written")

    def append(self, record: Mapping) -> None:
        line = json.dumps(record, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
        data = (line + "\n").encode("utf-8")
        with self._lock:
            self._check_identity()
            view = memoryview(data)
            while view:
                written = os.write(self._fd, view)
                view = view[written:]
            if self._timer is None:  # the first record since the last fsync
                if self._fsync_interval <= 0:
                    os.fsync(self._fd)
                    return
                self._timer = threading.Timer(self._fsync_interval, self._timed_sync)
                self._timer.daemon = True
                self._timer.start()

    def _timed_sync(self) -> None:
        with self._lock:
            self._timer = None
            if self._fd is not None:
                try:
                    os.fsync(self._fd)
                except OSError:  # the next write or the close reports what is wrong
                    pass

    def close(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
                if self._fd is not None:
                    os.fsync(self._fd)
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None


def build_table(
    runs: Sequence[tuple[int, str, dict]], records: Mapping[str, dict], swept_fields: Sequence[str]
) -> pd.DataFrame:
    """The ``runs.csv`` table: one row per recorded run of ``runs``, in their order.

    Columns: ``run_id``, ``swept_fields`` (read from each run's config), ``status``,
    ``failure_time``, ``lsed_normalized``, other result keys, ``wall_time``. Dotted keys of a
    record (fields recorded by another sweep that ran the same config) are not copied.
    """
    rows = []
    extra: dict[str, None] = {}
    fixed = {"run_id", *swept_fields, *_LEADING_RESULT_COLUMNS, *_TRAILING_RESULT_COLUMNS}
    for _, rid, cfg in runs:
        rec = records.get(rid)
        if rec is None:
            continue
        row = {"run_id": rid}
        for field in swept_fields:  # a run without its config: the values it was recorded with
            row[field] = get_dotted(cfg, field, rec.get(field))
        for key, value in rec.items():
            if key not in row and "." not in key:  # dotted keys: fields of another sweep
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
    import pandas as pd

    return pd.DataFrame(rows, columns=columns)


def write_csv_atomic(df: pd.DataFrame, path: Path) -> None:
    """Write ``df`` as CSV to ``path`` via a temporary file, fsync and ``os.replace``."""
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
    fsync_dir(path.parent)

