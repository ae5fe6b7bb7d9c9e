"""Plant parameters from a rig's log: multiple-shooting least squares
(:mod:`ballplate_cli.identify.fit`), the compiled replay of the logged torques
(:mod:`ballplate_cli.identify.replay`) and the files ``ballplate identify`` writes
(:mod:`ballplate_cli.identify.report`)."""

from ballplate_cli.identify.fit import FIT_NAMES, FitInputError, FitResult, Plant, fit_log

__all__ = ["FIT_NAMES", "FitInputError", "FitResult", "Plant", "fit_log"]
