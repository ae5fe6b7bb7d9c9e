"""How the command line reports failures: one line on stderr and a documented exit status.

Exit statuses
-------------
0
    Success.
1
    Unexpected internal error (a bug): one line naming the exception and the path of a log
    file that holds the full traceback.
2
    Usage error: bad option, bad config file or field (one line naming the option or
    ``file: field`` and what is allowed; nothing is written).
3
    ``simulate --strict``: the run finished but is not stable.
130
    Interrupted (Ctrl-C / SIGINT).
143
    Terminated (SIGTERM): handled like SIGINT (one line saying what was kept), with the status
    a shell gives a command killed by SIGTERM.

:func:`run_guarded` wraps the body of every command; :class:`UsageFailure` is the exception a
command raises for a usage error that is not a :class:`~ballplate_cli.config.ConfigError`.
"""

from __future__ import annotations

import os
import sys
import tempfile
import traceback
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_UNSTABLE = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

#: Environment variable naming the folder for internal-error logs (default: the temp folder).
LOG_DIR_ENV = "BALLPLATE_LOG_DIR"

#: One-line message for an interrupted single run.
INTERRUPTED = "interrupted; nothing more was written"


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread by :func:`terminate_like_interrupt`'s handler, so
    everything that stops cleanly on Ctrl-C stops cleanly on SIGTERM too."""


def interrupt_status(exc: BaseException | None) -> int:
    """Exit status of an interruption: 143 for SIGTERM (:class:`Terminated`), else 130."""
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def _raise_terminated(_signum, _frame) -> None:
    raise Terminated()


def terminate_like_interrupt() -> Callable[[], None]:
    """Make SIGTERM raise :class:`Terminated` in the main thread; return a function that puts
    the previous handler back (a no-op outside the main thread, where none can be set)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    old = signal.signal(signal.SIGTERM, _raise_terminated)
    return lambda: signal.signal(signal.SIGTERM, old)


class UsageFailure(Exception):
    """A user error that the CLI reports in one line with exit status 2.

    The message should start with what caused it: the option (``--periods: ...``) or the
    ``file: field`` of a config.
    """


def plural(n: int, word: str, plural_word: str | None = None) -> str:
    """``"1 run"``, ``"2 runs"``: the count with the word in the right number."""
    return f"{n} {word if n == 1 else (plural_word or word + 's')}"


def log_dir() -> Path:
    """Folder for internal-error logs: ``$BALLPLATE_LOG_DIR`` or ``<tmp>/ballplate-logs``."""
    return Path(os.environ.get(LOG_DIR_ENV) or Path(tempfile.gettempdir()) / "ballplate-logs")


def write_error_log(exc: BaseException) -> Path | None:
    """Write the traceback of ``exc`` (and the command line) to a new log file; its path.

    Returns ``None`` when no log can be written (the caller still prints its one line).
    """
    try:
        folder = log_dir()
        folder.mkdir(parents=True, exist_ok=True)
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        fd, name = tempfile.mkstemp(prefix=f"error-{stamp}-", suffix=".log", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write("command: " + " ".join(sys.argv) + "\n")
            fh.write("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
        return Path(name)
    except OSError:
        return None


def _echo_err(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _interrupt_cause(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt behind ``exc``, if any. A SIGINT that arrives while numba's
    compiled loop is calling back into Python surfaces as a ``SystemError`` whose cause chain
    holds the KeyboardInterrupt."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def run_guarded(body: Callable[[], Any], interrupted: str = INTERRUPTED) -> Any:
    """Run a command body, turning every failure into one line on stderr and an exit status.

    Parameters
    ----------
    body : callable
        The command's work, called without arguments.
    interrupted : str
        The line printed on KeyboardInterrupt (SIGINT), e.g. what is kept and how to resume.

    Returns
    -------
    object
        What ``body`` returns.

    Raises
    ------
    typer.Exit
        With status 2 for :class:`UsageFailure` and ``ConfigError``, 130 for KeyboardInterrupt
        and 1 for any other exception (after writing the traceback to a log file, see
        :func:`write_error_log`). ``typer.Exit`` / ``SystemExit`` raised by the body pass
        through unchanged.
    """
    import click
    import typer

    from ballplate_cli.config import ConfigError

    try:
        return body()
    except (ConfigError, UsageFailure) as exc:
        _echo_err(f"error: {_one_line(str(exc))}")
        raise typer.Exit(EXIT_USAGE) from None
    except KeyboardInterrupt as exc:  # also SIGTERM (Terminated)
        if not interrupt_reported():  # a sweep may already have said what it kept
            _echo_err(interrupted)
            mark_interrupt_reported()
        raise typer.Exit(interrupt_status(exc)) from None
    except (typer.Exit, typer.Abort, click.exceptions.Exit, click.ClickException, SystemExit):
        raise
    except Exception as exc:  # noqa: BLE001 - the last line of defence of every command
        cause = _interrupt_cause(exc)
        if cause is not None:  # Ctrl-C while compiled code was calling back into Python
            if not interrupt_reported():
                _echo_err(interrupted)
                mark_interrupt_reported()
            raise typer.Exit(interrupt_status(cause)) from None
        log = write_error_log(exc)
        where = f"; traceback in {log}" if log is not None else ""
        _echo_err(f"internal error: {type(exc).__name__}: {_one_line(str(exc))}{where}")
        raise typer.Exit(EXIT_INTERNAL) from None


#: Whether the line for the current interruption has been printed (one flag for the process,
#: shared by :func:`run_guarded`, the sweep and the command group, so exactly one line appears).
_INTERRUPT_REPORTED = [False]


def interrupt_reported() -> bool:
    """True once the line for a KeyboardInterrupt has been printed (by :func:`run_guarded` or by
    a sweep, which says what it kept and how to resume)."""
    return _INTERRUPT_REPORTED[0]


def mark_interrupt_reported() -> None:
    """Note that the interruption has been reported, so no later handler prints another line."""
    _INTERRUPT_REPORTED[0] = True


def reset_interrupt_reported() -> None:
    """Forget an earlier interruption (the command group calls it when a command starts)."""
    _INTERRUPT_REPORTED[0] = False


def _one_line(text: str) -> str:
    return " ".join(text.split()) or "(no message)"
