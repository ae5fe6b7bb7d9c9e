"""ballplate: study runner for ball-and-plate trajectory-tracking control.

The Python API (see the documentation's "Python API" page and :mod:`ballplate_cli.api`):
:func:`simulate`, :func:`sweep`, :func:`linear_model`, :func:`controller_gains`,
:func:`state_space`, :func:`load_config`, :class:`RunResult`; :func:`run_config` is the sweep
worker (config dict -> flat metrics). Names are imported on first use, so ``import
ballplate_cli`` stays fast.
"""
from ballplate_cli._version import __version__

_API = ("simulate", "sweep", "linear_model", "controller_gains", "state_space", "RunResult",
        "load")

__all__ = ["__version__", "run_config", "load_config", "ConfigError", *_API]


def run_config(cfg_dict: dict) -> dict:
    """Validate a config dict, simulate it and return its flat metrics (see :mod:`.runner`)."""
    from ballplate_cli.runner import run_config as _run

    return _run(cfg_dict)


def __getattr__(name: str):
    if name in _API:
        from ballplate_cli import api

        return getattr(api, name)
    if name in ("load_config", "ConfigError"):
        from ballplate_cli import config

        return getattr(config, name)
    raise AttributeError(f"module 'ballplate_cli' has no attribute {name!r}")
