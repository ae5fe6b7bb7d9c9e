"""Trajectory similarity measures beyond LSED (thesis Section 1.2.2, Table 1.2; Tao et al. [9]).

Each measure compares a response ``a`` (n, d) with a reference ``b`` (m, d), in metres; the
rigid ones (LSED, max error) need ``n = m`` samples at the same instants, the flexible ones
(DTW, discrete Fréchet, LCSS, EDR) align the samples themselves and accept ``n != m``.

* ``lsed_normalized`` (2.4), rigid: mean lock-step Euclidean error [m].
* ``max_error``, rigid: largest lock-step Euclidean error [m].
* ``dtw_normalized``, flexible: the cheapest monotone warping path through the distance matrix,
  with the *Euclidean* distance as the cost of a cell (Tao et al. sum squared distances; the
  plain distance keeps the unit and makes the value comparable with (2.4)), divided by ``n``
  like (2.4). The lock-step diagonal is one admissible path, so ``dtw_normalized <=
  lsed_normalized`` on the same samples.
* ``frechet``, flexible: discrete Fréchet distance (Eiter and Mannila), the smallest over
  monotone couplings of the largest coupled distance [m]. The diagonal is a coupling, so
  ``frechet <= max_error``.
* ``lcss``, semi-flexible with a threshold ``eps``: ``1 - L / min(n, m)`` where ``L`` is the
  longest common subsequence of samples matched when their distance is ``<= eps`` [-], in [0, 1].
* ``edr``, with a threshold ``eps``: the Edit Distance on Real sequences (Chen et al.), matching
  samples within ``eps`` at no cost and every substitution, insertion or deletion at cost 1,
  divided by ``max(n, m)`` [-], in [0, 1].

All are zero for identical paths. The distance matrix comes from
:func:`scipy.spatial.distance.cdist`; the dynamic programmes are compiled with numba (the pure
Python ones in ``similaritymeasures`` take ~0.7 s for two 361-sample paths; the tests check these
kernels against it and against direct recursive definitions).

The measure names (:data:`MEASURES`) and the LCSS/EDR threshold default belong to the config
field that chooses them (:mod:`ballplate_cli.config.run_settings`) and are imported from there.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial.distance import cdist

from ballplate_cli.analysis.metrics import lsed_normalized, max_error
from ballplate_cli.config.measures import DEFAULT_THRESHOLD, SIMILARITY

__all__ = ["MEASURES", "DEFAULT_THRESHOLD", "distance_matrix", "dtw_normalized", "frechet",
           "lcss", "edr", "measures"]

#: Measure name (as in ``metrics.measures``) -> result key (a ``runs.csv`` column).
MEASURES = SIMILARITY


def _points(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty (n, d) array, got shape {np.shape(x)}")
    return arr


def distance_matrix(a, b) -> np.ndarray:
    """Euclidean distances ``D[i, j] = ||a_i - b_j||`` [m], shape (n, m)."""
    a = _points(a, "a")
    b = _points(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"a and b must have the same dimension, got {a.shape[1]} and {b.shape[1]}")
    return cdist(a, b)


@njit(cache=True)
def _dtw_cost(D):
    n, m = D.shape
    acc = np.empty((n, m))
    acc[0, 0] = D[0, 0]
    for i in range(1, n):
        acc[i, 0] = acc[i - 1, 0] + D[i, 0]
    for j in range(1, m):
        acc[0, j] = acc[0, j - 1] + D[0, j]
    for i in range(1, n):
        for j in range(1, m):
            acc[i, j] = D[i, j] + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return acc[n - 1, m - 1]


@njit(cache=True)
def _frechet(D):
    n, m = D.shape
    ca = np.empty((n, m))
    ca[0, 0] = D[0, 0]
    for i in range(1, n):
        ca[i, 0] = max(ca[i - 1, 0], D[i, 0])
    for j in range(1, m):
        ca[0, j] = max(ca[0, j - 1], D[0, j])
    for i in range(1, n):
        for j in range(1, m):
            ca[i, j] = max(min(ca[i - 1, j], ca[i, j - 1], ca[i - 1, j - 1]), D[i, j])
    return ca[n - 1, m - 1]


@njit(cache=True)
def _lcss_length(D, eps):
    n, m = D.shape
    L = np.zeros((n + 1, m + 1), dtype=np.int64)
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            if D[i - 1, j - 1] <= eps:
                L[i, j] = L[i - 1, j - 1] + 1
            else:
                L[i, j] = max(L[i - 1, j], L[i, j - 1])
    return L[n, m]


@njit(cache=True)
def _edr_count(D, eps):
    n, m = D.shape
    E = np.zeros((n + 1, m + 1), dtype=np.int64)
    for i in range(n + 1):
        E[i, 0] = i
    for j in range(m + 1):
        E[0, j] = j
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            sub = 0 if D[i - 1, j - 1] <= eps else 1
            E[i, j] = min(E[i - 1, j - 1] + sub, E[i - 1, j] + 1, E[i, j - 1] + 1)
    return E[n, m]


def _threshold(eps: float) -> float:
    eps = float(eps)
    if not eps >= 0:
        raise ValueError(f"the matching threshold must be >= 0 m, got {eps!r}")
    return eps


def dtw_normalized(a, b) -> float:
    """Dynamic time warping cost (Euclidean cell cost) divided by ``len(a)`` [m]."""
    D = distance_matrix(a, b)
    return float(_dtw_cost(D)) / D.shape[0]


def frechet(a, b) -> float:
    """Discrete Fréchet distance between the sample sequences ``a`` and ``b`` [m]."""
    return float(_frechet(distance_matrix(a, b)))


def lcss(a, b, eps: float = DEFAULT_THRESHOLD) -> float:
    """LCSS distance ``1 - L / min(n, m)`` with samples matching within ``eps`` [m]; in [0, 1]."""
    D = distance_matrix(a, b)
    return 1.0 - float(_lcss_length(D, _threshold(eps))) / min(D.shape)


def edr(a, b, eps: float = DEFAULT_THRESHOLD) -> float:
    """Edit distance on real sequences with threshold ``eps`` [m], divided by ``max(n, m)``."""
    D = distance_matrix(a, b)
    return float(_edr_count(D, _threshold(eps))) / max(D.shape)


def measures(resp, ref, names=("lsed",), threshold: float = DEFAULT_THRESHOLD) -> dict:
    """The similarity measures ``names`` of a response against its reference.

    Parameters
    ----------
    resp, ref : array_like, shape (n, d)
        Response and reference sampled at the same ``n`` instants (the steady-state window of
        :func:`ballplate_cli.runner.trajectory_metrics`) [m].
    names : iterable of str
        Keys of :data:`MEASURES` (``lsed``, ``dtw``, ``frechet``, ``lcss``, ``edr``,
        ``max_error``); a result key such as ``dtw_normalized`` is accepted too.
    threshold : float, optional
        Matching threshold of LCSS and EDR [m].

    Returns
    -------
    dict
        Result key (``lsed_normalized``, ``dtw_normalized``, ``frechet``, ``lcss``, ``edr``,
        ``max_error``) -> value, in the order asked.

    Raises
    ------
    ValueError
        On an unknown name (the message lists the allowed ones), shapes that differ, or a
        negative threshold.
    """
    by_key = {v: k for k, v in MEASURES.items()}
    out: dict = {}
    D = None
    for name in names:
        name = by_key.get(name, name)
        if name not in MEASURES:
            raise ValueError(f"unknown similarity measure {name!r}; allowed: "
                             + ", ".join(MEASURES))
        if name == "lsed":
            out["lsed_normalized"] = lsed_normalized(resp, ref)
            continue
        if name == "max_error":
            out["max_error"] = max_error(resp, ref)
            continue
        if D is None:
            if np.shape(resp) != np.shape(ref):
                raise ValueError(f"resp and ref must have the same shape, got {np.shape(resp)} "
                                 f"and {np.shape(ref)}")
            D = distance_matrix(resp, ref)
        if name == "dtw":
            out["dtw_normalized"] = float(_dtw_cost(D)) / D.shape[0]
        elif name == "frechet":
            out["frechet"] = float(_frechet(D))
        elif name == "lcss":
            out["lcss"] = 1.0 - float(_lcss_length(D, _threshold(threshold))) / min(D.shape)
        else:
            out["edr"] = float(_edr_count(D, _threshold(threshold))) / max(D.shape)
    return out
