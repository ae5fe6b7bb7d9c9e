"""One sweep per output folder: an exclusive lock on ``out_dir/.sweep.lock``.

The lock is :class:`filelock.FileLock` (the maintained ``filelock`` package), which on POSIX
takes an ``flock(LOCK_EX | LOCK_NB)`` on the lock file. The operating system releases it when
the process dies, however it dies (``kill -9``, OOM killer, power loss), so a stale lock never
blocks a resume. The file itself stays behind and is harmless.

Across machines
---------------
The lock is only as good as the file system's ``flock``. On a local disk it is exact. On NFS
the Linux client (since 2.6.12) implements ``flock`` with NFS byte-range locks, which the
server arbitrates, so two machines sharing an NFSv4 (or NFSv3 with ``lockd``) export do exclude
each other. It does **not** hold on NFS mounts with ``nolock`` or ``local_lock=flock|all``
(the lock is then local to each client), on most FUSE file systems (sshfs) and on some SMB/CIFS
mounts; there two machines can run sweeps into one folder at once and their records interleave.
Use one output folder per machine on such file systems. Where ``flock`` is not supported at
all, ``filelock`` falls back to a marker-file lock. This was checked on one machine only (two
processes, local disk); the cross-machine statements are those of the Linux NFS client
documentation, not a measurement.
"""

from __future__ import annotations

import os
from pathlib import Path

from filelock import FileLock, Timeout

__all__ = ["LOCK_FILE", "SweepLock", "SweepLockedError"]

#: Name of the lock file inside ``out_dir``.
LOCK_FILE = ".sweep.lock"


class SweepLockedError(RuntimeError):
    """Another live process is running a sweep into the same output directory."""


class SweepLock:
    """Context manager holding the exclusive lock on ``out_dir`` (non-blocking).

    Parameters
    ----------
    out_dir : path-like
        The sweep's output directory (must exist).

    Raises
    ------
    SweepLockedError
        On entry, when another process (or another open lock in this process) holds it.
    """

    def __init__(self, out_dir: str | os.PathLike):
        self.path = Path(out_dir) / LOCK_FILE
        self._lock = FileLock(self.path, timeout=0, mode=0o644)

    def __enter__(self) -> "SweepLock":
        try:
            self._lock.acquire(timeout=0)
        except Timeout:
            raise SweepLockedError(
                f"{self.path.parent} is in use by another sweep; wait for it or use another --out"
            ) from None
        return self

    def __exit__(self, *exc) -> None:
        self._lock.release()
