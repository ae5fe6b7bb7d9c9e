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

import dataclasses
import hashlib

import numpy as np

from ballplate_cli.model.params import PlantParameters

#: Parameters a user may randomize (every numeric field of :class:`PlantParameters`).
RANDOMIZABLE = tuple(f.name for f in dataclasses.fields(PlantParameters))

#: A perturbed value is clipped to at least this fraction of its nominal value (stays positive).
MIN_FRACTION = 0.1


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


def randomize_params(params: PlantParameters, rel_std: dict[str, float],
                     rng: np.random.Generator) -> PlantParameters:
    """Perturb named plant parameters by relative Gaussian factors (``plant.randomize``).

    Each named parameter p becomes ``p * (1 + s * N(0, 1))`` with ``s = rel_std[name]``,
    clipped to at least ``MIN_FRACTION * p`` so it stays positive. The draws are made in the
    order of :data:`RANDOMIZABLE` (not the dict's order), one normal per named parameter, so
    the result depends only on ``params``, ``rel_std`` and the generator state.

    Parameters
    ----------
    params : PlantParameters
        Nominal parameters (SI units).
    rel_std : dict of str to float
        Relative standard deviation per parameter name (dimensionless, >= 0), e.g.
        ``{"m_b": 0.1, "z_b": 0.05}``. ``I_pzz`` perturbs its resolved value (2 I_p if unset).
    rng : numpy.random.Generator
        Generator of this run, e.g. ``run_rng(seed, run_id, "randomize")``.

    Returns
    -------
    PlantParameters
        A new parameter set; ``params`` is unchanged.
    """
    for name, s in rel_std.items():
        if name not in RANDOMIZABLE:
            raise ValueError(f"plant.randomize: unknown parameter {name!r}; allowed: "
                             f"{', '.join(RANDOMIZABLE)}")
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not np.isfinite(s) or s < 0:
            raise ValueError(f"plant.randomize.{name}: relative std must be a number >= 0, got {s!r}")
    nominal = params.as_dict()
    changes = {}
    for name in RANDOMIZABLE:
        if name not in rel_std:
            continue
        p0 = float(nominal[name])
        factor = 1.0 + float(rel_std[name]) * rng.standard_normal()
        changes[name] = max(p0 * factor, MIN_FRACTION * p0)
    return params.replace(**changes)
