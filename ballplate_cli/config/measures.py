"""The names of the per-run measures a config can ask for, and the result keys each one gives.

Kept apart from the modules that compute them (:mod:`ballplate_cli.analysis.similarity`,
:mod:`ballplate_cli.analysis.smoothness`), which import numba and scipy, so that validating a
config or reading a runs table does not load those.

``metrics.measures`` of a config lists what each run computes beyond the standard columns
(status, failure time, normalized LSED, LSED, max error, torque): the similarity measures of
:data:`SIMILARITY` and ``smoothness`` (the five :data:`SMOOTHNESS_KEYS` of a periodic run).
A measure that no config asks for is not computed, and its columns are absent from the run's
results (``runs.csv``, ``summary.json``): absent means "not measured", never zero.
"""

from __future__ import annotations

__all__ = ["DEFAULT_THRESHOLD", "MEASURE_NAMES", "SIMILARITY", "SMOOTHNESS", "SMOOTHNESS_KEYS", "result_keys"]

#: Similarity measure name (as in ``metrics.measures``) -> result key (a ``runs.csv`` column).
SIMILARITY = {"lsed": "lsed_normalized", "dtw": "dtw_normalized", "frechet": "frechet",
              "lcss": "lcss", "edr": "edr", "max_error": "max_error"}

#: Matching threshold of LCSS and EDR [m] when none is given (``metrics.threshold``).
DEFAULT_THRESHOLD = 0.005

#: The measure name of the plate's smoothness (:mod:`ballplate_cli.analysis.smoothness`).
SMOOTHNESS = "smoothness"

#: Result keys of the smoothness measure (periodic setpoints only).
SMOOTHNESS_KEYS = ("rms_jerk_beta", "rms_jerk_gamma", "offband_energy_beta",
                   "offband_energy_gamma", "offband_energy")

#: Every name ``metrics.measures`` accepts, in the order the error messages list them.
MEASURE_NAMES = (*SIMILARITY, SMOOTHNESS)


def result_keys(name: str) -> tuple[str, ...]:
    """The result keys (``runs.csv`` columns) of the measure ``name``."""
    if name == SMOOTHNESS:
        return SMOOTHNESS_KEYS
    return (SIMILARITY[name],)
