"""Sweep progress on stderr: a rich bar on a terminal, plain ``sweep: ...`` lines otherwise."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

from ballplate_cli.sweep_engine.records import RUNS_FILE, UNFINISHED

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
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


class Progress:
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
        self.unfinished: dict[str, int] = {}
        self.workers = 1
        self._wall_sum = 0.0
        self._wall_n = 0
        self._first_t: float | None = None  # when the first result of this session arrived
        self._first_done = 0  # runs done with it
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

    def note(self, text: str) -> None:
        """Print one line (a lost worker, a stopped run) without breaking the bar."""
        self._line(text)

    def start(self, n_todo: int, backend: str, jobs: str, workers: int = 1,
              retried: dict[str, int] | None = None, kept_errors: int = 0) -> None:
        """Print the first line; ``workers`` runs proceed at once (for the remaining time).

        ``retried`` counts, by status, the recorded runs that are run again; ``kept_errors``
        the recorded ``error`` runs that are not (``--retry-errors`` would).
        """
        self.workers = max(1, workers)
        skipped = self.done
        msg = f"sweep: {self.total} run{'' if self.total == 1 else 's'}"
        again = ", ".join(f"{n} {status}" for status, n in (retried or {}).items() if n)
        if skipped or again:
            msg += f" ({skipped} already done, {n_todo} to run"
            if again:
                msg += f", retrying {again}"
            if kept_errors:
                one = kept_errors == 1
                msg += (f"; {kept_errors} error run{'' if one else 's'} kept, --retry-errors "
                        f"runs {'it' if one else 'them'} again")
            msg += ")"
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

    def remaining_s(self) -> float:
        """Estimated time left [s], from the wall times of the runs finished so far.

        The larger of ``mean wall time x runs left / runs in parallel`` and ``time since the
        first result / results since then x runs left``: worker start-up and the first
        compilation, which the elapsed time contains, do not inflate either; the second
        counts what a run's own wall time leaves out (its designs, e.g. an orbit planned by
        IPOPT, and its measures), which made the first alone say "~1 s remaining" for a
        sweep with tens of seconds to go. Infinite before the first run finishes.
        """
        left = self.total - self.done
        now = time.monotonic()
        if not self._wall_n:
            ran = self.done - self.initial
            return (now - self.t0) / ran * left if ran else math.inf
        by_wall = self._wall_sum / self._wall_n * left / max(1, min(self.workers, left))
        since = self.done - self._first_done
        by_rate = (now - self._first_t) / since * left if since > 0 else 0.0
        return max(by_wall, by_rate)

    def _status(self) -> str:
        elapsed = time.monotonic() - self.t0
        left = self.total - self.done
        text = f"sweep: {self.done}/{self.total} runs done, {format_duration(elapsed)} elapsed"
        if left:
            text += f", ~{format_duration(self.remaining_s())} remaining"
        bad = []
        if self.errors:
            bad.append(f"{self.errors} error{'s' if self.errors != 1 else ''}")
        bad += [f"{n} {status}" for status, n in self.unfinished.items()]
        if bad:
            text += f" ({', '.join(bad)})"
        return text

    def advance(self, status: Any, wall_time: Any = None) -> None:
        """Count one finished run (its status, and its wall time [s] for the estimate)."""
        if self._first_t is None:
            self._first_t, self._first_done = time.monotonic(), self.done + 1
        self.done += 1
        if status == "error":
            self.errors += 1
        elif status in UNFINISHED:  # crashed, timeout
            self.unfinished[status] = self.unfinished.get(status, 0) + 1
        elif isinstance(wall_time, (int, float)) and math.isfinite(wall_time) and wall_time >= 0:
            self._wall_sum += float(wall_time)
            self._wall_n += 1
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

