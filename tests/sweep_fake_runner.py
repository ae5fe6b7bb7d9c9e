"""Fake ``run_fn`` for the sweep tests: deterministic, picklable by reference, controllable.

Behaviour is driven by the config and, for things that must not change the run id, by
environment variables:

``SWEEP_FAKE_SLEEP``
    Seconds to sleep per run (default 0).
``SWEEP_FAKE_CALLS``
    If set, a file to which the run id of every call is appended (one line per call), to count
    which runs were executed. The config field ``fake.calls`` does the same and takes
    precedence; use it with loky in-process tests, whose reused worker processes do not see
    later changes of the parent's environment.

Config fields used: ``setpoint.period`` (float), ``controller.kind`` (str), ``controller.gain``
(float, optional), ``fake.fail_on`` (a period value whose run reports ``status="failed"``),
``fake.raise_on`` (a period value whose run raises ``ValueError``).
"""

from __future__ import annotations

import math
import os
import signal
import time

from ballplate_cli.sweep_engine.grid import run_id

KIND_OFFSET = {"integral": 0.0, "sliding_mode": 0.5}


def expected_lsed(period: float, kind: str, gain: float = 1.0) -> float:
    """The value ``fake_run`` reports as ``lsed_normalized``."""
    return 0.001 * period * gain + KIND_OFFSET.get(kind, 1.0) * 0.01


def fake_run(cfg: dict) -> dict:
    """Deterministic stand-in for a simulation run."""
    calls = cfg.get("fake", {}).get("calls") or os.environ.get("SWEEP_FAKE_CALLS")
    if calls:
        with open(calls, "a", encoding="utf-8") as fh:
            fh.write(run_id(cfg) + "\n")
    delay = float(os.environ.get("SWEEP_FAKE_SLEEP", "0") or 0)
    if delay:
        time.sleep(delay)
    period = float(cfg["setpoint"]["period"])
    kind = cfg.get("controller", {}).get("kind", "integral")
    gain = float(cfg.get("controller", {}).get("gain", 1.0))
    fake = cfg.get("fake", {})
    if fake.get("raise_on") is not None and period == fake["raise_on"]:
        raise ValueError(f"boom at period {period}")
    failed = fake.get("fail_on") is not None and period == fake["fail_on"]
    return {
        "status": "failed" if failed else "ok",
        "failure_time": 2.5 * period if failed else math.nan,
        "lsed_normalized": expected_lsed(period, kind, gain),
        "max_error": 2 * expected_lsed(period, kind, gain),
        "peak_torque": min(1.33, 0.1 * period),
        "wall_time": 0.0,
    }


def not_a_dict(cfg: dict):
    """A broken ``run_fn`` that returns a list instead of a dict."""
    return [cfg["setpoint"]["period"]]


def _kill_self_if_asked(cfg: dict) -> None:
    """Fault injection, driven by environment variables (they do not change the run id).

    ``SWEEP_FAKE_KILL_ON``: a period whose run SIGKILLs its own worker process, every time.
    ``SWEEP_FAKE_HANG_ON``: a period whose run sleeps for an hour (for time limits).
    ``SWEEP_FAKE_KILL_EVERY`` with ``SWEEP_FAKE_KILL_DIR``: runs whose id hashes to 0 modulo
    the given number SIGKILL their worker the first time only (a marker file in the folder
    records that it happened), so the retry succeeds.
    """
    period = float(cfg["setpoint"]["period"])
    kill_on = os.environ.get("SWEEP_FAKE_KILL_ON")
    if kill_on and period == float(kill_on):
        calls = os.environ.get("SWEEP_FAKE_CALLS")
        if calls:  # count the attempt before dying
            with open(calls, "a", encoding="utf-8") as fh:
                fh.write(run_id(cfg) + "\n")
        os.kill(os.getpid(), signal.SIGKILL)
    hang_on = os.environ.get("SWEEP_FAKE_HANG_ON")
    if hang_on and period == float(hang_on):
        time.sleep(3600)
    every = os.environ.get("SWEEP_FAKE_KILL_EVERY")
    folder = os.environ.get("SWEEP_FAKE_KILL_DIR")
    if every and folder:
        rid = run_id(cfg)
        if int(rid, 16) % int(every) == 0:
            try:
                fd = os.open(os.path.join(folder, rid), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)


def faulty_run(cfg: dict) -> dict:
    """``fake_run`` with the fault injection of :func:`_kill_self_if_asked`."""
    _kill_self_if_asked(cfg)
    return fake_run(cfg)


def pid_run(cfg: dict) -> dict:
    """``fake_run`` that also reports the worker's process id (for the worker-reuse tests)."""
    return {**fake_run(cfg), "pid": os.getpid()}


_LOADED = []


def _load_kernels(_configs=None) -> None:
    """What a fresh worker does once before its first run: ``SWEEP_FAKE_LOAD`` seconds."""
    if not _LOADED:
        time.sleep(float(os.environ.get("SWEEP_FAKE_LOAD", "0") or 0))
        _LOADED.append(True)


def lazy_run(cfg: dict) -> dict:
    """``fake_run`` that, like the simulation, loads its kernels on the first call in a process
    unless ``lazy_run.prepare`` loaded them already."""
    _load_kernels()
    return fake_run(cfg)


lazy_run.prepare = _load_kernels


_PREPARED_PERIODS: list[float] = []


def _note_prepared(configs) -> None:
    _PREPARED_PERIODS.extend(float(c["setpoint"]["period"]) for c in configs)


def prepared_run(cfg: dict) -> dict:
    """``pid_run`` that also reports the periods of every config its process was prepared
    for, in order (``prepared_run.prepare`` notes them)."""
    return {**pid_run(cfg), "prepared": list(_PREPARED_PERIODS)}


prepared_run.prepare = _note_prepared


def env_run(cfg: dict) -> dict:
    """``fake_run`` that also reports the worker's linear-algebra thread settings."""
    return {**fake_run(cfg), "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
            "omp_threads": os.environ.get("OMP_NUM_THREADS")}
