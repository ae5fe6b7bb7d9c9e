"""What a sweep folder holds besides its results: which sweep it is, and every run's config.

``sweep.json``
    The identity of the sweep(s) written into the folder: a digest of the base config and the
    axes (or, for a study, of the study file's content). A sweep into a folder that holds a
    different sweep is refused (:class:`SweepMismatchError`, exit status 2) unless it is
    explicitly appended (``--append``); then both identities are listed.
``configs.jsonl``
    One line ``{"run_id": ..., "config": {...}}`` per run, the fully resolved config, written
    before the runs start. ``ballplate show DIR RUN_ID`` prints it and ``ballplate rerun DIR
    RUN_ID --out D`` re-simulates it.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ballplate_cli.atomic import atomic_write_text
from ballplate_cli.sweep_engine.grid import canonical_json, flatten
from ballplate_cli.sweep_engine.records import OutputFolderError, fsync_dir, os_cause

__all__ = [
    "CONFIGS_FILE",
    "SWEEP_FILE",
    "OutputFolderError",
    "SweepMismatchError",
    "check_identity",
    "find_run",
    "folder_fields",
    "prepare_out_dir",
    "read_configs",
    "record_identity",
    "write_configs",
]

#: Identity of the sweep(s) in a folder.
SWEEP_FILE = "sweep.json"
#: Every run's resolved config, one JSON object a line.
CONFIGS_FILE = "configs.jsonl"


class SweepMismatchError(ValueError):
    """The output folder holds a different sweep (other base config or axes)."""


def prepare_out_dir(out_dir: str | os.PathLike) -> Path:
    """Create ``out_dir`` if needed and check that files can be written in it.

    The check creates and removes a small file, so it also catches what permission bits do not
    show: a read-only mount, ``/proc``, a full disk, and root on a read-only bind mount.

    Raises
    ------
    OutputFolderError
        One line naming the path and the cause: it is not a folder, a part of it is a file,
        it cannot be created, or no file can be written in it.
    """
    out_dir = Path(out_dir)
    if os.path.lexists(out_dir) and not out_dir.is_dir():
        raise OutputFolderError(f"{out_dir}: exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except NotADirectoryError:
        part = next((a for a in reversed(out_dir.parents) if a.exists() and not a.is_dir()),
                    None)
        what = f"{part} is not a folder" if part is not None else "a part of it is not a folder"
        raise OutputFolderError(f"{out_dir}: cannot be created: {what}") from None
    except OSError as exc:
        raise OutputFolderError(f"{out_dir}: cannot be created: {os_cause(exc)}") from None
    probe = out_dir / f".write-check-{os.getpid()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            os.write(fd, b"x")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise OutputFolderError(f"{out_dir}: not writable: {os_cause(exc)}") from None
    return out_dir


def _digest(identity: Mapping) -> str:
    return hashlib.sha256(canonical_json(identity).encode("ascii")).hexdigest()[:16]


def _read_sweeps(out_dir: Path) -> list[dict]:
    try:
        data = json.loads((out_dir / SWEEP_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    sweeps = data.get("sweeps") if isinstance(data, dict) else None
    return [s for s in sweeps if isinstance(s, dict)] if isinstance(sweeps, list) else []


def _difference(old: Mapping, new: Mapping, limit: int = 3) -> str:
    a, b = flatten(old), flatten(new)
    keys = [k for k in dict.fromkeys([*a, *b]) if canonical_json({"v": a.get(k)})
            != canonical_json({"v": b.get(k)})]
    if not keys:
        return "it differs"
    shown = ", ".join(keys[:limit]) + (", ..." if len(keys) > limit else "")
    return f"they differ in {shown}"


def check_identity(out_dir: str | os.PathLike, identity: Mapping, append: bool = False) -> None:
    """Refuse to mix sweeps: raise unless ``out_dir`` is new, holds this sweep, or ``append``.

    Raises
    ------
    SweepMismatchError
        One line naming the folder and the first differing fields.
    """
    out_dir = Path(out_dir)
    sweeps = _read_sweeps(out_dir)
    if not sweeps or append:
        return
    digest = _digest(identity)
    if any(s.get("digest") == digest for s in sweeps):
        return
    why = _difference(sweeps[0].get("identity") or {}, identity)
    raise SweepMismatchError(
        f"{out_dir} holds a different sweep ({why}); use another --out, or --append to add "
        "these runs to it")


def record_identity(out_dir: str | os.PathLike, identity: Mapping,
                    fields: Sequence[str] | None = None) -> None:
    """Add ``identity`` to ``out_dir/sweep.json`` (atomically) if it is not there yet, with the
    ``fields`` that tell its runs apart (the ``runs.csv`` columns of that sweep)."""
    out_dir = Path(out_dir)
    sweeps = _read_sweeps(out_dir)
    digest = _digest(identity)
    fields = None if fields is None else list(fields)
    same = [s for s in sweeps if s.get("digest") == digest]
    if same and (fields is None or same[0].get("fields") == fields):
        return
    if same:
        same[0]["fields"] = fields
    else:
        entry = {"digest": digest, "identity": json.loads(canonical_json(identity))}
        if fields is not None:
            entry["fields"] = fields
        sweeps.append(entry)
    atomic_write_text(out_dir / SWEEP_FILE, json.dumps({"sweeps": sweeps}, indent=1) + "\n")


def folder_fields(out_dir: str | os.PathLike) -> list[str]:
    """The fields of every sweep recorded in ``out_dir/sweep.json``, in the order they came."""
    names = [f for s in _read_sweeps(Path(out_dir)) if isinstance(s.get("fields"), list)
             for f in s["fields"] if isinstance(f, str)]
    return list(dict.fromkeys(names))


def read_configs(out_dir: str | os.PathLike) -> dict[str, dict]:
    """``run_id -> resolved config`` from ``out_dir/configs.jsonl`` (bad lines skipped)."""
    out: dict[str, dict] = {}
    try:
        lines = (Path(out_dir) / CONFIGS_FILE).read_bytes().split(b"\n")
    except OSError:
        return out
    for raw in lines:
        try:
            rec = json.loads(raw)
        except (ValueError, UnicodeDecodeError):
            continue
        if isinstance(rec, dict) and isinstance(rec.get("run_id"), str) \
                and isinstance(rec.get("config"), dict):
            out[rec["run_id"]] = rec["config"]
    return out


def write_configs(out_dir: str | os.PathLike, runs: Sequence[tuple[int, str, dict]],
                  texts: Mapping[str, str] | None = None) -> None:
    """Append the configs of ``runs`` not yet in ``configs.jsonl``: one write, one fsync.
    ``texts`` (run id -> :func:`canonical_json` of its config), when given, spares writing each
    config's canonical JSON a second time."""
    path = Path(out_dir) / CONFIGS_FILE
    have = read_configs(out_dir)
    texts = texts or {}
    # canonical_json is already compact JSON with sorted keys: no need to parse and dump it again
    lines = [f'{{"run_id":{json.dumps(rid)},"config":{texts.get(rid) or canonical_json(cfg)}}}'
             for _, rid, cfg in runs if rid not in have]
    if not lines:
        return
    existed = path.exists()
    data = ("\n".join(lines) + "\n").encode("utf-8")
    if existed and path.stat().st_size:
        with open(path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) != b"\n":
                data = b"\n" + data
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)
    if not existed:
        fsync_dir(path.parent)


def find_run(out_dir: str | os.PathLike, run_id: str) -> tuple[str, dict[str, Any]]:
    """The full run id and config of ``run_id`` (or a unique prefix of it) in ``out_dir``.

    Raises
    ------
    KeyError
        One line: no such folder/file, no such run, or an ambiguous prefix.
    """
    out_dir = Path(out_dir)
    if not (out_dir / CONFIGS_FILE).is_file():
        raise KeyError(f"{out_dir}: no {CONFIGS_FILE} (not a sweep folder, or written by an "
                       "older version)")
    configs = read_configs(out_dir)
    matches = [rid for rid in configs if rid.startswith(run_id.strip().lower())] if run_id else []
    if len(matches) != 1:
        what = "no run" if not matches else f"{len(matches)} runs"
        raise KeyError(f"{out_dir}: {what} with id {run_id!r} in {CONFIGS_FILE} "
                       f"({len(configs)} runs; ids are in runs.csv)")
    return matches[0], configs[matches[0]]
