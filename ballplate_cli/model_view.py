"""What ``ballplate model`` shows: the plant parameters, labelled A and B of (1.20), the
open-loop eigenvalues, the configured controller's gains and closed-loop poles, and the Bode
plot of :mod:`ballplate_cli.analysis.bode`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ballplate_cli.control import registry
from ballplate_cli.control.labelled import INPUT_NAMES, linear_model
from ballplate_cli.model.params import UNITS
from ballplate_cli.model.state import STATE_NAMES


def _pairs(values: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in values]


def model_report(cfg: Any, axle_order: str | None = None) -> dict:
    """The ``model --json`` object for a validated config (``axle_order`` overrides its own).

    Keys: ``params``, ``units``, ``axle_order``, ``state_order``, ``input_order``, ``A``
    (8 x 8), ``B`` (8 x 2), ``eigenvalues`` ([re, im] pairs [1/s], sorted by real part) and
    ``controller``: ``kind``, ``gains_source``, ``K1``, ``K2`` (5 each for the thesis's
    controllers), ``gain_components`` (the names of the components each row multiplies) and
    ``closed_loop_poles`` (``axis1``, ``axis2``: [re, im] pairs of A_a - B_a K [1/s]), as the
    controller's registry entry computes them (``gain_rows``); the gain entries are ``None``
    for a controller without gain rows (``sliding_mode``).
    """
    params = cfg.plant_parameters()
    axle = axle_order or cfg.plant.axle_order
    lm = linear_model(params, axle)
    kind = cfg.controller.kind
    ctrl: dict[str, Any] = {"kind": kind, "gains_source": None, "K1": None, "K2": None,
                            "gain_components": None, "closed_loop_poles": None}
    rows = registry.get(kind).gain_rows
    if rows is not None:
        cg = _gains(rows, cfg.controller.gains, params, axle)
        ctrl.update(gains_source=cg.source, K1=cg.K1.tolist(), K2=cg.K2.tolist(),
                    gain_components={"K1": list(cg.K1.index), "K2": list(cg.K2.index)},
                    closed_loop_poles={"axis1": _pairs(cg.poles_axis1),
                                       "axis2": _pairs(cg.poles_axis2)})
    return {"params": params.as_dict(), "units": UNITS, "axle_order": axle,
            "state_order": list(STATE_NAMES), "input_order": list(INPUT_NAMES),
            "A": lm.A.to_numpy().tolist(), "B": lm.B.to_numpy().tolist(),
            "eigenvalues": _pairs(lm.eigenvalues), "controller": ctrl}


def _gains(rows: Any, g: Any, params: Any, axle: str) -> Any:
    """A controller's labelled gain rows from the ``controller.gains`` settings ``g``."""
    return rows.gains(params, Q=np.array(g.Q_matrix()), R=g.R_value, K1=g.K1, K2=g.K2,
                      axle_order=axle)


def _matrix_lines(rows: list[list[float]], row_names, col_names) -> list[str]:
    lines = ["  " + " " * 9 + " " + " ".join(f"{c:>9s}" for c in col_names)]
    for name, row in zip(row_names, rows):
        lines.append(f"  {name:>9s} " + " ".join(f"{v:9.4f}" for v in row))
    return lines


def model_text(obj: dict) -> list[str]:
    """The text form of :func:`model_report`'s object, one string per line."""
    lines = [f"Plant parameters (axle order: {obj['axle_order']})"]
    for k, v in obj["params"].items():
        lines.append(f"  {k:13s} {v:<10.6g} {obj['units'].get(k, '')}")
    states, inputs = obj["state_order"], obj["input_order"]
    lines += ["", "A (1.20): row = d/dt of the state, column = state"]
    lines += _matrix_lines(obj["A"], states, states)
    lines += ["", "B (1.20): row = d/dt of the state, column = input [N m]"]
    lines += _matrix_lines(obj["B"], states, inputs)
    lines += ["", "Open-loop eigenvalues [1/s]"]
    lines += [f"  {re:+.4f} {im:+.4f}j" for re, im in obj["eigenvalues"]]
    c = obj["controller"]
    entry = registry.find(c["kind"])
    lines += ["", f"Controller {c['kind']}"]
    if c["K1"] is None:
        lines.append("  " + (entry.model_note if entry is not None else "no gain rows"))
        return lines
    law = entry.gain_rows.law if entry is not None and entry.gain_rows else "T = K [components]"
    lines.append(f"  gains ({c['gains_source']}), {law}")
    for row in ("K1", "K2"):
        names = c["gain_components"][row]
        lines.append(f"  {row}: " + ", ".join(f"{n} {v:.6g}" for n, v in zip(names, c[row])))
    for axis in ("axis1", "axis2"):
        poles = c["closed_loop_poles"][axis]
        lines.append(f"  closed-loop poles {axis} [1/s]: "
                     + ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in poles))
    return lines


def write_bode(cfg: Any, path: str | Path, axle_order: str | None = None) -> Path:
    """Write the Bode plot (:func:`ballplate_cli.analysis.bode.bode_figure`) of the config's
    plant, with the closed loops of all linear-gain controllers designed from its gain settings
    (every registered controller whose entry's ``gain_rows`` has a ``closed_loop``) and the
    frequencies of its desired curve marked."""
    from ballplate_cli.analysis.bode import bode_figure
    from ballplate_cli.analysis.figures import save_figure
    from ballplate_cli.control.frequency import setpoint_frequencies
    from ballplate_cli.loop.scenario import scenario_from_config
    from ballplate_cli.model.plant import axis_matrices

    params = cfg.plant_parameters()
    axle = axle_order or cfg.plant.axle_order
    A1, B1, _, _ = axis_matrices(params, axle)
    g = cfg.controller.gains
    loops = {}
    for entry in registry.entries():
        rows = entry.gain_rows
        if rows is not None and rows.closed_loop is not None:
            loops[entry.kind] = (rows.closed_loop, _gains(rows, g, params, axle).K1.to_numpy())
    scn = scenario_from_config(cfg)
    sp = cfg.setpoint
    what = (f"rose n={sp.n} d={sp.d}, r = {sp.r:g} m, T_r = {sp.period:g} s"
            if sp.kind == "rose" else f"{sp.kind} setpoint")
    title = f"x axis (y axis identical); {what}; gains: {'explicit' if g.explicit else 'LQR'}"
    return save_figure(bode_figure(A1, B1, loops, setpoint_frequencies(scn.setpoint), title),
                       Path(path))
