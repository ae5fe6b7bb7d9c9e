"""Drawn setpoints: a closed path from a CSV file as a truncated Fourier series.

The thesis left "organically drawn" setpoints for later (Section 5.5). A path is a list of points
``(x, y)`` in metres on the plate, a closed curve, optionally with the instant ``t`` (seconds,
within one period) at which each is to be reached; without ``t`` the path is traced at constant
speed. :func:`path_setpoint` fits a periodic cubic spline through the points (time as the
parameter), samples it uniformly over one period and keeps the Fourier harmonics up to ``K``:

.. math:: x(t) = \\mathrm{Re} \\sum_{k=0}^{K} c_k e^{j k \\omega t}, \\quad \\omega = 2\\pi / T

which is exactly the :class:`~ballplate_cli.setpoints.setpoint.ExpSum` form that
:func:`~ballplate_cli.setpoints.setpoint.rose_curve` returns, so smoothing (3.3), the consistent
angular setpoint (3.49) and the feed-forward torque (3.47) work unchanged. ``K`` is the smallest
number of harmonics whose series stays within ``tol`` of the spline (at most ``max_harmonics``).

Rejected with a :class:`ValueError` naming the problem: a file larger than
:data:`MAX_FILE_BYTES` or not a regular file, too few points, non-finite values, an open path
(the last point far from the first), a path that retraces itself, a point off the plate, a ``t``
column that is not increasing within one period or that covers only part of it (the closing
step from the last point back to the first longer than :data:`CLOSING_FACTOR` times the longest
other step).

*Retracing* means running over a stretch of the path a second time, in either direction (an
out-and-back stroke, points appended twice): two parts of the polygon parallel within
:data:`OVERLAP_ANGLE_DEG` and within 5 % of the median point spacing of each other, over a
length of more than :data:`RETRACE_FRACTION` of the path's length *and* more than
:data:`RETRACE_SPACINGS` median spacings. Crossing itself (the figure eight) or touching itself
(a rose curve through its centre, where two petals share the tangent at one point) is allowed:
the two passes are within that distance only over a length that shrinks as the points get
denser (about 2 sqrt(2 delta rho) for spacing tolerance delta and a contact curvature radius rho),
while a retraced stretch keeps its length. The check uses a k-d tree of points along the
segments, O(n log n) in the number of points n.
"""

from __future__ import annotations

import io
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from ballplate_cli.setpoints.setpoint import ExpSum

__all__ = ["MIN_POINTS", "MAX_FILE_BYTES", "PathFit", "read_path_csv", "path_setpoint", "path_setpoint_from_csv",
           "check_path"]

#: Fewest distinct points a path may have.
MIN_POINTS = 8
#: The last point may be at most this many median segment lengths from the first ("closed").
CLOSE_FACTOR = 3.0
#: Largest allowed time from the last point back to the first, in units of the longest step
#: between the given instants ``t`` (a ``t`` column that covers only part of the period).
CLOSING_FACTOR = 4.0
#: Samples of the spline per period for the Fourier transform.
N_FFT = 4096
#: Two segments closer in direction than this (or its supplement) and overlapping are "retraced".
OVERLAP_ANGLE_DEG = 3.0
#: A retraced stretch is refused when longer than this fraction of the path's length ...
RETRACE_FRACTION = 0.02
#: ... and than this many median point spacings (a touching point of a sparse path is shorter).
RETRACE_SPACINGS = 4.0
#: Largest path file read [bytes]: 10 MB, about 250 000 rows of ``x,y,t`` with 9 decimals, far
#: more than the :data:`N_FFT` samples per period the fit uses.
MAX_FILE_BYTES = 10_000_000


@dataclass(frozen=True)
class PathFit:
    """A fitted path: the setpoint pair and how well the series follows the drawn points.

    Attributes
    ----------
    x, y : ExpSum
        Desired position [m] against time [s].
    period : float
        T [s].
    harmonics : int
        K, the highest harmonic kept.
    max_fit_error : float
        Largest distance between the series and the periodic spline through the points [m].
    """

    x: ExpSum
    y: ExpSum
    period: float
    harmonics: int
    max_fit_error: float

    @property
    def desired(self) -> tuple[ExpSum, ExpSum]:
        return self.x, self.y


def read_path_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Columns ``x``, ``y`` [m] and, when present, ``t`` [s] of a CSV file with a header row.

    The file must be a regular file of at most :data:`MAX_FILE_BYTES` bytes (checked before
    reading); otherwise, or when it is not such a CSV, a :class:`ValueError` names the problem.
    """
    import pandas as pd

    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"{path}: path file not found") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the path file: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{path}: not a regular file; a path file is a CSV file with columns "
                         f"x, y[, t]")
    if info.st_size > MAX_FILE_BYTES:
        raise ValueError(f"{path}: the path file has {info.st_size / 1e6:.1f} MB, more than the "
                         f"{MAX_FILE_BYTES / 1e6:g} MB allowed; a few thousand points describe a "
                         f"path (the fit samples {N_FFT} per period)")
    try:  # opened without blocking (a FIFO swapped in after the check) and read with a cap
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ValueError(f"{path}: not a regular file; a path file is a CSV file with "
                                 "columns x, y[, t]")
            data = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ValueError(f"{path}: path file not found") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the path file: {exc.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ValueError(f"{path}: the path file has more than the {MAX_FILE_BYTES / 1e6:g} MB "
                         "allowed")
    # Messages name lines and columns, never the file's content: the file may not be a path
    # file at all (pandas' own messages quote the offending text, so they are not passed on).
    try:
        df = pd.read_csv(io.BytesIO(data), comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        kind = ("not UTF-8 text" if isinstance(exc, UnicodeDecodeError)
                else "empty" if isinstance(exc, pd.errors.EmptyDataError)
                else "rows with different numbers of fields")
        raise ValueError(f"{path}: not a CSV file with columns x, y[, t] ({kind})") from None
    cols = {str(c).strip().lower(): c for c in df.columns}
    missing = [c for c in ("x", "y") if c not in cols]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; a path file needs "
                         f"a header row naming x and y in metres (and optionally t in seconds), "
                         f"its header has {len(df.columns)} other column(s)")
    out = []
    for name in ("x", "y", "t"):
        if name not in cols:
            out.append(None)
            continue
        column = df[cols[name]]
        values = pd.to_numeric(column, errors="coerce")
        bad = values.isna() & column.notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0]) + 1
            raise ValueError(f"{path}: column {name}: data row {row} is not a number")
        out.append(values.to_numpy(dtype=float))
    return out[0], out[1], out[2]


def _overlapping_pairs(p: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of closed-polygon segments that lie on top of each other.

    Parameters
    ----------
    p : ndarray, shape (n, 2)
        Polygon vertices [m]; segment i runs from ``p[i]`` to ``p[(i + 1) % n]``.
    tol : float
        Largest distance of both ends of one segment from the line through the other [m].

    Returns
    -------
    i, j : ndarray of int
        Segment indices, ``i < j``: parallel within :data:`OVERLAP_ANGLE_DEG` (either
        direction), within ``tol`` of each other and overlapping by more than ``tol``.
    overlap : ndarray
        Length of the overlap [m].

    Candidates come from a k-d tree of points spaced at most ``h`` along every segment (``h``
    the median segment length, or more for very uneven spacing so there are at most ``5 n``
    points): two segments within ``tol`` of each other have points within ``h + tol``.
    """
    n = len(p)
    a, b = p, np.roll(p, -1, axis=0)
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / length[:, None]
    h = max(float(np.median(length)), float(length.sum()) / (4 * n))
    pieces = np.ceil(length / h).astype(np.int64)
    owner = np.repeat(np.arange(n), pieces)
    first = np.cumsum(pieces) - pieces
    frac = (np.arange(owner.size) - first[owner] + 0.5) / pieces[owner]
    pairs = cKDTree(a[owner] + frac[:, None] * d[owner]).query_pairs(h + tol,
                                                                      output_type="ndarray")
    ij = np.sort(owner[pairs], axis=1)
    ij = np.unique(ij[ij[:, 0] != ij[:, 1]], axis=0)
    i, j = ij[:, 0], ij[:, 1]
    sin_max = math.sin(math.radians(OVERLAP_ANGLE_DEG))

    def along(i, j):
        """Overlap of segment j's projection on segment i when j lies along i, else 0 [m]."""
        cross = np.abs(u[i, 0] * u[j, 1] - u[i, 1] * u[j, 0])
        rel_a, rel_b = a[j] - a[i], b[j] - a[i]
        off_a = np.abs(u[i, 0] * rel_a[:, 1] - u[i, 1] * rel_a[:, 0])
        off_b = np.abs(u[i, 0] * rel_b[:, 1] - u[i, 1] * rel_b[:, 0])
        pa = np.einsum("kl,kl->k", rel_a, u[i])
        pb = np.einsum("kl,kl->k", rel_b, u[i])
        # beyond a shared end point: a segment continuing its neighbour overlaps by 0
        over = np.minimum(np.maximum(pa, pb), length[i]) - np.maximum(np.minimum(pa, pb), 0.0)
        return np.where((cross <= sin_max) & (off_a <= tol) & (off_b <= tol) & (over > tol),
                        over, 0.0)

    overlap = np.maximum(along(i, j), along(j, i))
    hit = overlap > 0
    return i[hit], j[hit], overlap[hit]


def _longest_retrace(p: np.ndarray, tol: float) -> tuple[float, int, int, int, int]:
    """The longest retraced stretch of the closed polygon ``p`` (see :func:`_overlapping_pairs`).

    Returns
    -------
    length : float
        Length of the stretch [m], 0 when nothing overlaps: the overlaps summed over a run of
        consecutive segments (cyclic), each overlap counted on the earlier of its two segments.
    first, last : int
        0-based first and last segment of that run.
    lo, hi : int
        Smallest and largest 0-based index of the segments it runs along.
    """
    n = len(p)
    i, j, overlap = _overlapping_pairs(p, tol)
    if i.size == 0:
        return 0.0, 0, 0, 0, 0
    seg = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
    per = np.minimum(np.bincount(i, overlap, minlength=n), seg)
    on = per > 0
    shift = 0 if on.all() else int(np.nonzero(~on)[0][0])  # start the scan off a run
    rolled = np.roll(on, -shift).astype(np.int64)
    edges = np.diff(np.concatenate([[0], rolled, [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    cum = np.concatenate([[0.0], np.cumsum(np.roll(per, -shift))])
    lengths = cum[ends] - cum[starts]
    m = int(np.argmax(lengths))
    first, last = (starts[m] + shift) % n, (ends[m] - 1 + shift) % n
    in_run = ((i - first) % n) <= ((last - first) % n)
    return float(lengths[m]), int(first), int(last), int(j[in_run].min()), int(j[in_run].max())


def check_path(x, y, t=None, *, half_width: float = 0.25, source: str = "path") -> tuple:
    """Validate a drawn path and return it closed-ready: (points (n, 2), t or None).

    A repeated first point at the end is dropped; see the module docstring for what is rejected.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if x.size != y.size:
        raise ValueError(f"{source}: x and y have different lengths ({x.size}, {y.size})")
    if t is not None:
        t = np.asarray(t, dtype=float).reshape(-1)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))
            and (t is None or np.all(np.isfinite(t)))):
        raise ValueError(f"{source}: the path has empty or non-finite values")
    p = np.column_stack([x, y])
    if len(p) >= 2 and np.hypot(*(p[-1] - p[0])) <= 1e-9:
        p = p[:-1]
        t = None if t is None else t[:-1]
    if len(p) < MIN_POINTS:
        raise ValueError(f"{source}: a path needs at least {MIN_POINTS} distinct points, got "
                         f"{len(p)}")
    off = np.nonzero((np.abs(p[:, 0]) >= half_width) | (np.abs(p[:, 1]) >= half_width))[0]
    if off.size:
        k = int(off[0])
        raise ValueError(f"{source}: point {k + 1} ({p[k, 0]:g}, {p[k, 1]:g}) m is off the plate "
                         f"(|x|, |y| must stay below the half-width {half_width:g} m)")
    seg = np.hypot(*np.diff(p, axis=0).T)
    if np.any(seg <= 1e-9):
        k = int(np.nonzero(seg <= 1e-9)[0][0])
        raise ValueError(f"{source}: points {k + 1} and {k + 2} coincide; remove the duplicate")
    gap = float(np.hypot(*(p[-1] - p[0])))
    med = float(np.median(seg))
    if gap > CLOSE_FACTOR * med:
        raise ValueError(f"{source}: the path is open: its last point is {gap:.3g} m from the "
                         f"first (at most {CLOSE_FACTOR:g} x the median spacing, "
                         f"{CLOSE_FACTOR * med:.3g} m); close the curve")
    retraced, first, last, lo, hi = _longest_retrace(p, tol=0.05 * med)
    allowed = max(RETRACE_FRACTION * float(seg.sum() + gap), RETRACE_SPACINGS * med)
    if retraced > allowed:
        n = len(p)
        raise ValueError(f"{source}: the path overlaps itself for {retraced:.3g} m (points "
                         f"{first + 1} to {(last + 1) % n + 1} run along points {lo + 1} to "
                         f"{min(hi + 2, n)}); a closed path may cross or touch itself but not "
                         f"retrace more than {allowed:.3g} m (the larger of "
                         f"{RETRACE_FRACTION:.0%} of its length and {RETRACE_SPACINGS:g} point "
                         f"spacings)")
    if t is not None:
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"{source}: column t must be strictly increasing")
    return p, t


def path_setpoint(x, y, period: float, t=None, *, tol: float = 5e-4, max_harmonics: int = 60,
                  harmonics: int | None = None, half_width: float = 0.25,
                  source: str = "path") -> PathFit:
    """Fit a closed drawn path and return it as a truncated Fourier series (module docstring).

    Parameters
    ----------
    x, y : array_like
        Points of a closed curve [m] (the first point is not repeated, or repeated exactly).
    period : float
        Time to trace the curve once, T > 0 [s].
    t : array_like, optional
        Instant of each point within one period, ``0 <= t < period``, increasing [s]; the first
        point is taken at ``t[0]`` (shifted to 0). None: constant speed along the polygon.
    tol : float, optional
        Largest allowed distance of the series from the spline [m] when choosing K.
    max_harmonics : int, optional
        Upper bound for K.
    harmonics : int, optional
        Use exactly this K instead of choosing it.
    half_width : float, optional
        Half the plate's side [m]; every point must lie inside.
    source : str, optional
        Name used in error messages (the file).

    Returns
    -------
    PathFit
        ``x``, ``y`` ExpSums with s_k = j k 2 pi / T, k = 0..K, and the fit's error.
    """
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"{source}: the period must be > 0 s, got {period!r}")
    p, t = check_path(x, y, t, half_width=half_width, source=source)
    if t is None:
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(np.vstack([p, p[:1]]), axis=0).T))])
        knots = s / s[-1] * period
    else:
        t = t - t[0]
        if t[-1] >= period:
            raise ValueError(f"{source}: column t must lie within one period: the last point is at "
                             f"t = {t[-1]:g} s after the first, the period is {period:g} s")
        closing, longest = period - t[-1], float(np.diff(t).max())
        if closing > CLOSING_FACTOR * longest:
            raise ValueError(
                f"{source}: column t spans {t[-1]:g} s of the {period:g} s period, so the path "
                f"would take {closing:g} s from its last point back to the first (the longest "
                f"other step takes {longest:.3g} s); give t over the whole period or set "
                f"setpoint.period to about {t[-1] + np.diff(t).mean():.4g} s")
        knots = np.concatenate([t, [period]])
    spline = CubicSpline(knots, np.vstack([p, p[:1]]), bc_type="periodic")
    tu = np.arange(N_FFT) * (period / N_FFT)
    xy = spline(tu)
    X = np.fft.rfft(xy, axis=0) / N_FFT  # x(t) = X_0 + sum_k 2 Re(X_k e^{j k w t})
    w = 2 * math.pi / period

    def series(K: int) -> np.ndarray:
        c = X[: K + 1].copy()
        c[1:] *= 2.0
        return c

    def error(K: int) -> float:
        c = series(K)
        k = np.arange(K + 1)
        vals = np.real(np.exp(1j * w * np.multiply.outer(tu, k)) @ c)
        return float(np.max(np.hypot(*(vals - xy).T)))

    if harmonics is not None:
        if not 1 <= int(harmonics) < N_FFT // 2:
            raise ValueError(f"{source}: harmonics must be between 1 and {N_FFT // 2 - 1}")
        K = int(harmonics)
    else:
        K = 1
        while error(K) > tol and K < max_harmonics:
            K += 1
    c = series(K)
    keep = np.nonzero(np.any(np.abs(c) > 1e-14, axis=1))[0]
    s_k = 1j * w * keep.astype(float)
    fx = ExpSum(c[keep, 0].astype(complex), s_k.astype(complex))
    fy = ExpSum(c[keep, 1].astype(complex), s_k.astype(complex))
    return PathFit(fx, fy, float(period), K, error(K))


def path_setpoint_from_csv(path: str | os.PathLike, period: float, **kwargs) -> PathFit:
    """:func:`path_setpoint` of the points in a CSV file (:func:`read_path_csv`)."""
    x, y, t = read_path_csv(path)
    return path_setpoint(x, y, period, t, source=str(path), **kwargs)
