"""Item 5: ``ballplate study`` of Chapter 4 + Appendix A end to end, warm, and cold (the
package's numba caches deleted and an empty ``BALLPLATE_CACHE_DIR``).

After each warm pass the hand-written loop (:mod:`benchmarks.reference`) runs the same runs
(the first pass's ``runs.csv`` rows, edge refinements included) on two threads:
``studies_warm_vs_reference`` = ``studies_warm_s`` / ``reference_studies_s``, and
``reference_studies_agreement`` compares each run's status and normalized LSED with the
study's."""

from __future__ import annotations

import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import PACKAGE_DIR, REPO_ROOT, STUDY_FILES, _log


def _study_command() -> list[str]:
    script = Path(sys.executable).parent / "ballplate"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "ballplate_cli.cli"]


def studies_available() -> str | None:
    """None if the studies can run, else the reason they cannot."""
    missing = [f for f in STUDY_FILES if not (REPO_ROOT / f).is_file()]
    if missing:
        return f"study files missing: {', '.join(missing)}"
    if importlib.util.find_spec("ballplate_cli.study.spec") is None:
        return "ballplate_cli.study.study is not there yet"
    r = subprocess.run(_study_command() + ["study", "--help"], capture_output=True, text=True,
                       cwd=REPO_ROOT)
    if r.returncode != 0:
        return "the `ballplate study` command is not available: " + (r.stderr or r.stdout)[-300:]
    return None


def numba_cache_files() -> list[Path]:
    """The package's numba cache files (``__pycache__/*.nbi``, ``*.nbc`` under ballplate_cli/)."""
    return sorted(p for pat in ("*.nbi", "*.nbc") for p in PACKAGE_DIR.rglob(pat)
                  if "__pycache__" in p.parts)


def _studies_once(env: dict | None = None, tables: dict | None = None) -> float:
    """Both studies as one ``ballplate study`` command (as ``make reproduce`` runs them) into a
    temp dir; wall time [s]. With ``tables`` (a dict),
    each study's ``runs.csv`` is read into it (study file -> DataFrame) after the timing."""
    cmd = _study_command() + ["study", *STUDY_FILES]
    with tempfile.TemporaryDirectory(prefix="ballplate_bench_study_") as tmp:
        t0 = time.perf_counter()
        r = subprocess.run(cmd + ["--out", tmp], capture_output=True, text=True, cwd=REPO_ROOT,
                           env=env)
        if r.returncode != 0:
            raise RuntimeError(f"`ballplate study {' '.join(STUDY_FILES)}` failed (exit "
                               f"{r.returncode}): " + (r.stderr or r.stdout)[-500:])
        wall = time.perf_counter() - t0
        if tables is not None:
            import pandas as pd

            from ballplate_cli.study.commands import study_out_dir
            from ballplate_cli.study.spec import load_study

            for f in STUDY_FILES:  # each study writes into the folder named by the study
                folder = study_out_dir(load_study(REPO_ROOT / f), Path(tmp), several=True)
                tables[f] = pd.read_csv(folder / "runs.csv")
        return wall


def _reference_once(tables: dict) -> dict:
    """The same runs through the hand-written loop (:func:`benchmarks.reference.reference_studies`)."""
    from benchmarks.reference import reference_studies

    return reference_studies(STUDY_FILES, tables)


def bench_studies(reps: int, verbose: bool) -> dict:
    reason = studies_available()
    if reason is not None:
        return {"studies_warm_s": None, "studies_cold_s": None, "studies_note": "skipped: " + reason}
    try:
        _log(verbose, "  studies: warming the numba cache")
        if not numba_cache_files():
            _studies_once()  # nothing cached at all: the first pass fills the cache
        # Warm runs and the hand-written loop over the same runs, in turn (same load on both).
        warm, ref, tables = [], [], {}
        for k in range(reps):
            warm.append(_studies_once(tables=tables if k == 0 else None))
            ref.append(_reference_once(tables))
            _log(verbose, f"  studies warm {k + 1}/{reps}: {warm[-1]:.1f} s; hand-written loop "
                          f"over the same {ref[-1]['n_runs']} runs: {ref[-1]['wall_s']:.2f} s")
        cold, deleted = [], []
        for k in range(reps):
            files = numba_cache_files()
            for p in files:
                p.unlink(missing_ok=True)
            deleted.append(len(files))
            with tempfile.TemporaryDirectory(prefix="ballplate_bench_cache_") as cache:
                cold.append(_studies_once(dict(os.environ, BALLPLATE_CACHE_DIR=cache)))
            _log(verbose, f"  studies cold {k + 1}/{reps}: {cold[-1]:.1f} s "
                          f"({len(files)} cache files deleted)")
    except RuntimeError as exc:
        return {"studies_warm_s": None, "studies_cold_s": None, "studies_note": f"failed: {exc}"}
    ref_s = statistics.median(r["wall_s"] for r in ref)
    return {
        "studies_warm_s": statistics.median(warm),
        "studies_cold_s": statistics.median(cold),
        "studies_warm_all_s": warm,
        "studies_cold_all_s": cold,
        "studies_cache_files_deleted": deleted,
        "studies_note": "ballplate study " + " ".join(STUDY_FILES) + " (one command, default --jobs)",
        "reference_studies_s": ref_s,
        "reference_studies_all_s": [r["wall_s"] for r in ref],
        "reference_studies_prepare_s": [r["prepare_all_s"][0] for r in ref],
        "reference_studies_loop_s": [r["loop_all_s"][0] for r in ref],
        "reference_studies_runs": ref[-1]["n_runs"],
        "reference_studies_steps": ref[-1]["steps"],
        "reference_studies_dt": ref[-1]["dt"],
        "reference_studies_agreement": ref[-1].get("agreement"),
        "studies_warm_vs_reference": statistics.median(warm) / ref_s,
    }


