"""What ``ballplate identify`` writes: the fitted parameters as a config fragment, the fit's
numbers as JSON, a markdown report and its figures.

Files (:data:`IDENTIFY_FILES`), each written atomically once the fit is done:

* ``fitted.yaml`` - a config fragment to merge into a simulation config: ``plant.params`` (Table
  1.1), ``plant.friction``, ``actuator.dc_motor`` (the motor's constants) and
  ``sensors.position.bias`` (the camera offsets) for the fitted parameters that have a config field. Torque gains and offsets and the angle offsets have
  none; they are listed there as comments and in the report.
* ``fit.json`` - ``params``, ``ci95`` (half-widths), ``stderr``, ``nominal``, ``units`` and the
  fit's statistics.
* ``report.md`` - the table of fitted values with their 95 % intervals, the fit's statistics,
  what limits the result, and the figures:
* ``fit.png`` (:func:`~ballplate_cli.analysis.figures.identify.fit_figure`) and
  ``residuals.png`` (:func:`~ballplate_cli.analysis.figures.identify.residual_figure`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import yaml

from ballplate_cli.analysis.rig_log import MEASURED_COLUMNS
from ballplate_cli.atomic import atomic_write_text
from ballplate_cli.identify.fit import FIT_UNITS, FRICTION_NAMES, MOTOR_NAMES, FitResult
from ballplate_cli.model.params import PARAM_ORDER

IDENTIFY_FILES = ("fitted.yaml", "fit.json", "report.md", "fit.png", "residuals.png")
_NO_FIELD = {"torque_gain_beta", "torque_gain_gamma", "torque_offset_beta", "torque_offset_gamma",
             "offset_beta", "offset_gamma"}


def config_fragment(result: FitResult) -> dict:
    """The fitted parameters that have a config field, as a nested config mapping.

    ``plant.params.<name>`` for Table 1.1's parameters; ``plant.friction`` with ``viscous`` /
    ``coulomb`` as ``[beta, gamma]`` pairs (the axle not fitted keeps its starting value) and
    ``rolling``; ``actuator.dc_motor.<field>`` for the motor's constants (merged into the
    config's ``actuator.dc_motor`` section, which names the motor's other constants);
    ``sensors.position.bias`` ``[x, y]`` for the camera offsets (it takes effect in a config with
    a sampled controller, ``controller.sample_rate``).
    """
    v = result.values
    plant = result.plant
    frag: dict = {}
    params = {k: v[k] for k in result.names if k in PARAM_ORDER}
    if params:
        frag.setdefault("plant", {})["params"] = params
    fitted_friction = [k for k in result.names if k in FRICTION_NAMES]
    if fitted_friction:
        fr: dict = {}
        attrs = {FRICTION_NAMES[k][0] for k in fitted_friction}
        for attr in ("viscous", "coulomb"):
            if attr in attrs:
                fr[attr] = [float(x) for x in getattr(plant.friction, attr)]
        if "rolling" in attrs:
            fr["rolling"] = float(plant.friction.rolling)
        frag.setdefault("plant", {})["friction"] = fr
    motor = {MOTOR_NAMES[k]: v[k] for k in result.names if k in MOTOR_NAMES}
    if motor:
        frag["actuator"] = {"dc_motor": motor}
    if "offset_x" in v or "offset_y" in v:
        frag["sensors"] = {"position": {"bias": [float(plant.sensor_offset[0]),
                                                 float(plant.sensor_offset[1])]}}
    return frag


def fragment_yaml(result: FitResult, source: str) -> str:
    """``fitted.yaml``: :func:`config_fragment` with a header comment, and the fitted values that
    have no config field as comments."""
    head = [f"# Plant parameters fitted to {source} by ballplate identify; merge into a config.",
            "# 95 % confidence intervals (value +- half-width) are in fit.json and report.md."]
    frag = config_fragment(result)
    body = yaml.safe_dump(frag, sort_keys=False) if frag else "{}\n"
    extra = [k for k in result.names if k in _NO_FIELD]
    tail = []
    if extra:
        tail.append("# Fitted, but with no config field (apply them to the rig's firmware or log):")
        tail += [f"#   {k}: {result.values[k]:.6g} {FIT_UNITS[k]}" for k in extra]
    return "\n".join(head) + "\n" + body + ("\n".join(tail) + "\n" if tail else "")


def fit_json(result: FitResult) -> dict:
    """``fit.json``: :meth:`FitResult.as_dict` plus standard errors, starting values, units and the
    fit's statistics (inf written as null)."""
    def num(x):
        return float(x) if math.isfinite(x) else None

    obj = result.as_dict()
    obj.update(
        stderr={k: num(x) for k, x in result.stderr.items()},
        nominal=dict(result.nominal),
        units={k: FIT_UNITS[k] for k in result.names},
        window=result.window, n_windows=int(len(result.windows)), n_residuals=result.n_residuals,
        n_unknowns=result.n_unknowns, residual_scale=result.residual_scale,
        residual_rms=dict(zip(MEASURED_COLUMNS, map(float, result.noise_std))),
        success=result.success, replayed_input=result.replayed_input, warnings=list(result.warnings))
    return obj


def _fmt(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.6g}"


def report_markdown(result: FitResult, source: str) -> str:
    """``report.md``: the fitted values, the fit's statistics, warnings and figures."""
    lines = [f"# Parameters fitted to `{Path(source).name}`", "",
             f"Log: `{source}`, {result.t.size} rows over {result.t[-1] - result.t[0]:.3f} s. "
             f"The logged {'motor voltages' if result.replayed_input == 'voltage' else 'torques'} "
             f"were replayed through the {result.plant.model} plant ({result.plant.axle_order})"
             f"{' and its DC motor' if result.replayed_input == 'voltage' else ''} "
             f"in {len(result.windows)} windows of at most "
             f"{result.window:g} s, each from its own fitted start state (positions, angles and "
             "velocities).", "",
             "| parameter | start | fitted | 95 % interval | unit |", "|---|---|---|---|---|"]
    for k in result.names:
        v, c = result.values[k], result.ci95[k]
        interval = "not determined" if not math.isfinite(c) else f"{_fmt(v - c)} .. {_fmt(v + c)}"
        lines.append(f"| `{k}` | {_fmt(result.nominal[k])} | {_fmt(v)} | {interval} | {FIT_UNITS[k]} |")
    lines += ["", "## The fit", "",
              f"- {result.n_residuals} measurements, {result.n_unknowns} unknowns "
              f"({len(result.names)} parameters + 8 start states in each of {len(result.windows)} "
              f"windows); solver: {result.message}",
              "- residual RMS: " + ", ".join(
                  f"{n} {1e3 * s:.3g} {'mm' if n in ('x', 'y') else 'mrad'}"
                  for n, s in zip(MEASURED_COLUMNS, result.noise_std)),
              f"- weighted residual scale s = {result.residual_scale:.4f} (each channel weighed by "
              "its residual level; the intervals are scaled by s)"]
    if len(result.names) > 1 and all(math.isfinite(x) for x in result.correlation.ravel()):
        pairs = [(result.names[i], result.names[j], result.correlation[i, j])
                 for i in range(len(result.names)) for j in range(i + 1, len(result.names))]
        lines.append("- correlations: " + ", ".join(f"{a}/{b} {r:+.3f}" for a, b, r in pairs))
    lines += ["", "## What limits the result", ""]
    lines += [f"- {w}" for w in result.warnings] or ["- nothing flagged: every parameter is "
                                                     "determined and inside its bounds"]
    lines += ["- the intervals assume white measurement noise and the model's structure; a "
              "model error the parameters cannot absorb shows as structure in the residuals",
              "", "## Figures", "", "![replayed plant against the log](fit.png)", "",
              "![residuals](residuals.png)", "", "## Config fragment (`fitted.yaml`)", "",
              "```yaml", fragment_yaml(result, source).rstrip(), "```", ""]
    return "\n".join(lines)


def write_identify_outputs(result: FitResult, out_dir, source: str) -> list[Path]:
    """Write :data:`IDENTIFY_FILES` into ``out_dir`` (created), each atomically; their paths.

    Everything is computed before the first file is written.
    """
    from ballplate_cli.analysis.figures import save_figure
    from ballplate_cli.analysis.figures.identify import fit_figure, residual_figure

    out_dir = Path(out_dir)
    texts = {"fitted.yaml": fragment_yaml(result, source),
             "fit.json": json.dumps(fit_json(result), indent=2),
             "report.md": report_markdown(result, source)}
    name = Path(source).name
    figs = {"fit.png": fit_figure(result.t, result.measured, result.predicted, result.windows,
                                  f"{name}: replayed plant (fitted) against the log"),
            "residuals.png": residual_figure(result.t, result.measured, result.predicted,
                                             f"{name}: residuals, replayed minus logged")}
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [atomic_write_text(out_dir / k, text) for k, text in texts.items()]
    paths += [save_figure(fig, out_dir / k) for k, fig in figs.items()]
    return paths
