"""Which settings of a configuration take effect, and warnings for those that do not.

A setting that is valid but ignored in its context (``integrator.dt`` with the adaptive
``dopri5``, ``controller.tau`` with ``smoothing: none``, another controller's own section such
as the sliding-mode parameters of a linear controller, ...) is not an error, but ``simulate``
warns about it (one line each, on stderr) and leaves it out of ``summary.json``. What applies
to which controller is its registry entry's (``settings``, ``uses_gains``). Only settings the user gave explicitly are warned about;
a ``null`` (= default) value is not.
"""

from __future__ import annotations

from typing import Any

FIXED_STEP_METHODS = ("rk4", "rk2", "euler")


def _given(section: Any, *names: str) -> list[str]:
    """The fields among ``names`` the user set explicitly to a non-null value."""
    return [n for n in names if n in section.model_fields_set and getattr(section, n) is not None]


def ineffective_settings(cfg: Any) -> list[tuple[str, str]]:
    """Explicitly given settings that have no effect on the run.

    Parameters
    ----------
    cfg : SimulationConfig
        As validated from the user's file (not a resolved dict, where every field is "given").

    Returns
    -------
    list of (field, reason)
        ``field`` is the dotted path, ``reason`` one line saying why it does not apply.
    """
    from ballplate_cli.control import registry

    out: list[tuple[str, str]] = []
    c, sp, integ = cfg.controller, cfg.setpoint, cfg.integrator
    if integ.method == "dopri5":
        for name in _given(integ, "dt"):
            out.append((f"integrator.{name}", "is ignored by the adaptive method dopri5 (it sets "
                        "its own steps from rtol/atol/max_step; dt is used by rk4, rk2, euler)"))
    else:
        for name in _given(integ, "rtol", "atol", "max_step"):
            out.append((f"integrator.{name}", f"is used only by method dopri5, not by "
                        f"{integ.method} (fixed step dt = {integ.dt:g} s)"))
    if c.smoothing == "none":
        for name in _given(c, "tau"):
            out.append((f"controller.{name}", "is ignored with controller.smoothing: none"))
    entry = registry.get(c.kind)
    for key, (settings, owner) in registry.settings_sections().items():
        section = c.section(key)
        if owner != c.kind and settings.model is not None and section is not None:
            for name in _given(section, *type(section).model_fields):
                out.append((f"controller.{key}.{name}", f"is used only by the {owner} "
                            f"controller, not by {c.kind}"))
    if not entry.uses_gains:
        for name in _given(c.gains, "Q", "R"):
            out.append((f"controller.gains.{name}", "is used only by the linear-gain "
                        f"controllers, not by {c.kind}"))
    elif c.gains.explicit:
        for name in _given(c.gains, "Q", "R"):
            out.append((f"controller.gains.{name}", "is ignored because explicit gains K1, K2 "
                        "replace the LQR design"))
    if sp.kind == "path":
        for name in _given(sp, "curve", "n", "d", "r"):
            out.append((f"setpoint.{name}", "applies to a rose setpoint, not to path (the path comes "
                        "from setpoint.file)"))
    elif sp.kind != "rose":
        for name in _given(sp, "curve", "n", "d", "r", "period"):
            out.append((f"setpoint.{name}", f"applies to a rose setpoint, not to {sp.kind}"))
        if "discard_periods" in cfg.metrics.model_fields_set:
            out.append(("metrics.discard_periods", f"applies to a rose setpoint; a {sp.kind} run "
                        "is measured over the last half of the run"))
        if "smoothness" in cfg.metrics.measures:
            out.append(("metrics.measures", f"smoothness is measured for periodic setpoints "
                        f"(rose, path) only, not for {sp.kind}"))
    if sp.kind != "step":
        for name in _given(sp, "x", "y"):
            out.append((f"setpoint.{name}", f"is the step target, not used by a {sp.kind} "
                        "setpoint"))
    fr = cfg.plant.friction
    if not any(fr.coulomb):
        for name in _given(fr, "axle_smoothing"):
            out.append((f"plant.friction.{name}", "smooths the Coulomb torque, and "
                        "plant.friction.coulomb is zero"))
    if not fr.rolling:
        for name in _given(fr, "rolling_smoothing"):
            out.append((f"plant.friction.{name}", "smooths the rolling resistance, and "
                        "plant.friction.rolling is zero"))
    if (cfg.actuator or {}).get("model") == "dc_motor":
        for name in _given(cfg.plant.params, "torque_max"):
            out.append((f"plant.params.{name}", "is not used by actuator.model dc_motor (its voltage "
                        "and current limits saturate the torque)"))
    own = entry.settings
    uses_geometry = cfg.plant.model == "coupled" or (
        own is not None and own.reads_geometry is not None and own.reads_geometry(c.own_settings()))
    if not uses_geometry:
        for name in _given(cfg.plant, "axle_order"):
            out.append((f"plant.{name}", f"matters only for the coupled plant (or sliding mode "
                        f"with measurement: global), not for the {cfg.plant.model} plant"))
    return out


def effective_settings(cfg: Any) -> dict[str, Any]:
    """The settings that took effect in a run, for ``summary.json`` (no ignored ones).

    Returns
    -------
    dict
        ``controller``, ``plant`` and ``integrator`` always; ``smoothing`` and ``tau`` [s]
        (``tau`` only when smoothing is on); what the controller's own section says takes
        effect (its entry's ``Settings.effective``: ``measurement`` for sliding mode); ``dt`` [s] for a
        fixed-step method or ``rtol``/``atol``/``max_step`` for dopri5; ``sample_rate`` [Hz]
        of a discrete-time controller.
    """
    from ballplate_cli.control import registry

    c, integ = cfg.controller, cfg.integrator
    out: dict[str, Any] = {"controller": c.kind, "plant": cfg.plant.model,
                           "smoothing": c.smoothing}
    if c.smoothing != "none":
        out["tau"] = float(c.tau_value)
    own = registry.get(c.kind).settings
    if own is not None and own.effective is not None:
        out.update(own.effective(c.own_settings()))
    if c.sample_rate is not None:
        out["sample_rate"] = float(c.sample_rate)
    out["integrator"] = integ.method
    if integ.method in FIXED_STEP_METHODS:
        out["dt"] = float(integ.dt)
    else:
        out.update(rtol=float(integ.rtol), atol=float(integ.atol), max_step=float(integ.max_step))
    return out
