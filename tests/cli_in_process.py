"""Run a ``ballplate`` command line in the test's own process, shaped like ``subprocess.run``'s result.

For tests of what a command prints and returns: a command line run here skips the start of a
fresh interpreter and the loading of compiled kernels (about 1-2 s a command). What only a real
process shows (signals, the entry point's own handling of Ctrl-C, resource limits, ``sys.argv``
in provenance, a hang) stays with ``subprocess``. An exception that escapes the command is put
on stderr as the interpreter would print it, so a check for "Traceback" still sees it.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import traceback

from typer.testing import CliRunner


def run_cli(*args: str, cwd: str | os.PathLike | None = None,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``ballplate ARGS...`` in this process with ``cwd`` as the working directory and ``env``
    set for the command's duration."""
    from ballplate_cli.cli import app

    argv = [str(a) for a in args]
    with contextlib.chdir(cwd) if cwd is not None else contextlib.nullcontext():
        res = CliRunner().invoke(app, argv, env=env)
    stderr, code = res.stderr, res.exit_code
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        stderr += "".join(traceback.format_exception(res.exception))
        code = 1
    return subprocess.CompletedProcess(["ballplate", *argv], code, res.stdout, stderr)
