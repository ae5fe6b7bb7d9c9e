"""A rig's log: the measured ball position and plate angles and the applied torques over time.

The log is a CSV file with (at least) the columns of :data:`LOG_COLUMNS`: ``t`` [s], the ball
position ``x``, ``y`` [m], the plate angles ``beta``, ``gamma`` [rad] and the axle torques
``T_beta``, ``T_gamma`` [N m]; further columns are ignored. These are the names
``ballplate simulate --export csv`` gives its ``trajectory.csv`` (the true state at the
integrator's steps) and ``--export-measured`` its ``measured.csv`` (what the sensors read at
the controller's samples), so a simulated run is a valid log.

Rows come at the rate the rig recorded them, not necessarily uniform, and the log may have gaps.
``t`` must not decrease; a repeated instant keeps its last row (a simulated run that stops
records its last instant twice). A missing measurement (an empty or NaN cell in ``x``, ``y``,
``beta`` or ``gamma``, e.g. a camera frame without the ball) is skipped; the torques and ``t``
must be numbers in every row.

A rig whose motors take voltages may log them too, in the optional columns
:data:`VOLTAGE_COLUMNS` ``V_beta``, ``V_gamma`` [V] (both or neither; the voltage of row i is
held from t[i] to t[i + 1], as a PWM drive set at each sample holds it). ``identify`` then
drives its replay with the voltages through the motor model and can fit the motor's constants.
A voltage that is not known (an empty or NaN cell) ends the fit's window at that row.

Bad input raises :class:`LogError`, a :class:`ValueError` whose ``field`` names the column (or
``rows``) and whose message says what is allowed.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballplate_cli.loop.hardware import VOLTAGE_COLUMNS

__all__ = ["LOG_COLUMNS", "MEASURED_COLUMNS", "MEASURED_STATE_INDEX", "MEASURED_UNITS", "VOLTAGE_COLUMNS",
           "LogError", "RigLog", "log_from_columns", "read_log"]

#: Columns a log must have.
LOG_COLUMNS = ("t", "x", "y", "beta", "gamma", "T_beta", "T_gamma")
#: The measured columns, in the order of :attr:`RigLog.measured`.
MEASURED_COLUMNS = ("x", "y", "beta", "gamma")
#: Where each measured column sits in the plant state (1.2).
MEASURED_STATE_INDEX = (0, 4, 2, 6)
#: Units of the measured columns.
MEASURED_UNITS = ("m", "m", "rad", "rad")
#: Fewest rows a log may have.
MIN_ROWS = 20
#: Largest log file read [bytes] (an hour of a 1 kHz rig is about 250 MB of CSV).
MAX_LOG_BYTES = 512 * 1024 * 1024


class LogError(ValueError):
    """A log that cannot be used; ``field`` is the column (or ``rows``), the message one line."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class RigLog:
    """A checked log.

    Attributes
    ----------
    t : ndarray (N,)
        Strictly increasing instants [s].
    measured : ndarray (N, 4)
        Measured x [m], y [m], beta [rad], gamma [rad] (:data:`MEASURED_COLUMNS`); NaN where a
        measurement is missing.
    torque : ndarray (N, 2)
        Axle torques T_beta, T_gamma [N m]; the torque of row i acts from t[i] to t[i + 1].
    source : str
        Where the log came from (its file name), for messages and labels.
    voltage : ndarray (N, 2) or None
        Motor voltages V_beta, V_gamma [V] (:data:`VOLTAGE_COLUMNS`), the voltage of row i held
        from t[i] to t[i + 1]; NaN where not known; None when the log has no voltage columns.
    """

    t: np.ndarray
    measured: np.ndarray
    torque: np.ndarray
    source: str = "<log>"
    voltage: np.ndarray | None = None

    @property
    def n_rows(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])



def log_from_columns(columns, source: str = "<log>", min_rows: int = MIN_ROWS) -> RigLog:
    """Check a table of columns (a :class:`pandas.DataFrame` or a mapping name -> 1-D array)
    and return the :class:`RigLog`.

    Raises
    ------
    LogError
        A missing column (``field`` = the column), a value that is not a number, a non-finite
        ``t`` or torque, a decreasing ``t``, or fewer than ``min_rows`` rows (``field`` = ``rows``).
    """
    names = list(columns.keys())
    missing = [c for c in LOG_COLUMNS if c not in names]
    if missing:
        raise LogError(missing[0], f"column {missing[0]!r} is missing; a log needs the columns "
                       f"{', '.join(LOG_COLUMNS)} (t [s], x, y [m], beta, gamma [rad], "
                       f"T_beta, T_gamma [N m])")
    has_voltage = [c for c in VOLTAGE_COLUMNS if c in names]
    if len(has_voltage) == 1:
        other = next(c for c in VOLTAGE_COLUMNS if c not in names)
        raise LogError(other, f"column {other!r} is missing; the voltage columns "
                       f"{', '.join(VOLTAGE_COLUMNS)} [V] come together (or not at all)")
    data = {}
    for name in (*LOG_COLUMNS, *has_voltage):
        values = np.asarray(columns[name])
        if name in VOLTAGE_COLUMNS and values.dtype == object:  # empty cells: voltage not known
            values = np.array([np.nan if v is None or (isinstance(v, str) and not v.strip()) else v
                               for v in values], dtype=object)
        try:
            data[name] = values.astype(float)
        except (TypeError, ValueError):
            bad = next((i for i, v in enumerate(values) if not _is_number(v)), 0)
            raise LogError(name, f"column {name!r}: row {bad + 1} is {values[bad]!r}, not a "
                           "number") from None
    n = data["t"].size
    for name in ("t", "T_beta", "T_gamma"):
        bad = np.flatnonzero(~np.isfinite(data[name]))
        if bad.size:
            raise LogError(name, f"column {name!r}: row {bad[0] + 1} is {data[name][bad[0]]!r}; "
                           "every row needs a finite number here")
    t = data["t"]
    down = np.flatnonzero(np.diff(t) < 0)
    if down.size:
        i = int(down[0])
        raise LogError("t", f"column 't' decreases at row {i + 2} ({t[i + 1]!r} s after "
                       f"{t[i]!r} s); t must not decrease")
    keep = np.append(t[1:] > t[:-1], True)  # the last row of each instant
    if int(keep.sum()) < min_rows:
        raise LogError("rows", f"{int(keep.sum())} rows with distinct t (of {n}); a log needs at "
                       f"least {min_rows}")
    measured = np.column_stack([data[c] for c in MEASURED_COLUMNS])[keep]
    measured[~np.isfinite(measured)] = np.nan
    torque = np.column_stack([data["T_beta"], data["T_gamma"]])[keep]
    voltage = None
    if has_voltage:
        voltage = np.column_stack([data[c] for c in VOLTAGE_COLUMNS])[keep]
        voltage[~np.isfinite(voltage)] = np.nan
    return RigLog(t=t[keep].copy(), measured=measured, torque=torque, source=source, voltage=voltage)


def read_log(path: str | os.PathLike, min_rows: int = MIN_ROWS) -> RigLog:
    """Read and check a log CSV file (see the module docstring).

    Raises
    ------
    LogError
        ``field`` = ``file`` when the file does not exist or is not CSV; otherwise as
        :func:`log_from_columns`.
    """
    import pandas as pd

    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise LogError("file", "no such file") from None
    except OSError as exc:
        raise LogError("file", f"cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise LogError("file", "is a directory, not a CSV file")
    if not stat.S_ISREG(info.st_mode):
        raise LogError("file", "not a regular file (a device, FIFO or socket); give a CSV file")
    if info.st_size > MAX_LOG_BYTES:
        raise LogError("file", f"{info.st_size} bytes, more than the {MAX_LOG_BYTES} allowed for "
                       "a log (cut it into shorter logs)")
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise LogError("file", f"cannot be read as CSV: {' '.join(str(exc).split())}") from None
    return log_from_columns({str(c).strip(): df[c].to_numpy() for c in df.columns}, str(path),
                            min_rows=min_rows)


def _is_number(v) -> bool:
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True
