"""Model mismatch and per-run random generators (``plant.randomize``,
``controller.model_params`` and ``seed``).

* :func:`randomize_params` draws relative Gaussian perturbations of named plant parameters
  (``plant.randomize``), so the plant a controller meets differs from the one it was designed on.
* :func:`run_rng` is the one rule for per-run seeds: a generator from the config's ``seed``, the
  run id and a stream name, so a run is reproducible from its config, two runs of a sweep never
  share noise, and each component (sensor noise, disturbances, parameter draws) has its own
  stream (adding a draw to one component does not shift the others).
"""

from __future__ import annotations

import hashlib

import numpy as np

# the perturbation itself is the plant model's (a design can draw from it too)
from ballplate_cli.model.params import MIN_FRACTION, RANDOMIZABLE, randomize_params

__all__ = ["MIN_FRACTION", "RANDOMIZABLE", "randomize_params", "run_rng"]


def _words(text: str) -> list[int]:
    """A string as four 32-bit words (blake2b digest): a stable, platform-independent hash."""
    digest = hashlib.blake2b(text.encode("utf-8"), digest_size=16).digest()
    return [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]


def run_rng(seed: int, run_id: str, stream: str = "") -> np.random.Generator:
    """The random generator of one run (and one component stream) of a study or sweep.

    Parameters
    ----------
    seed : int
        The config's top-level ``seed`` (a non-negative integer).
    run_id : str
        The run's id (any string; e.g. the sweep's run name). Different ids give independent
        generators, so two runs of a sweep do not share noise.
    stream : str, optional
        Component name, e.g. ``"sensors"``, ``"disturbances"``, ``"randomize"``: each component
        gets its own independent stream of the same run.

    Returns
    -------
    numpy.random.Generator
        PCG64 seeded by ``SeedSequence([seed, *blake2b(run_id), *blake2b(stream)])``.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    entropy = [int(seed), *_words(str(run_id)), *_words(str(stream))]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))


