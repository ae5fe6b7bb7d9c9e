"""The whole configuration: :class:`SimulationConfig`, its cross-field checks and resolution."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from pydantic import BeforeValidator, Field, PrivateAttr, field_validator, model_validator
from pydantic_core import PydanticCustomError

from ballplate_cli.config.controller import ControllerConfig
from ballplate_cli.config.errors import ConfigError, _fail, _num, _suggest
from ballplate_cli.config.fields import (
    DEFAULT_FIXED_DURATION,
    DEFAULT_INITIAL_STATE,
    DEFAULT_ROSE_PERIODS,
    STATE_NAMES,
    PosFloat,
    _as_number,
    _number_list,
    _Section,
)
from ballplate_cli.config.hardware import Seed, check_hardware
from ballplate_cli.config.plant import PlantConfig
from ballplate_cli.config.run_settings import (
    DEFAULT_THRESHOLD,
    IntegratorConfig,
    MetricsConfig,
    OutputConfig,
)
from ballplate_cli.config.setpoint import SetpointConfig
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.paths import safe_name


def _check_initial_state(v: Any) -> Any:
    if v is None:
        v = {}
    if isinstance(v, Mapping):
        state = {name: 0.0 for name in STATE_NAMES}
        state.update(DEFAULT_INITIAL_STATE)
        for key, value in v.items():
            if key not in STATE_NAMES:
                raise _fail(f"unknown state {_num(key)}; allowed: {', '.join(STATE_NAMES)}"
                            + _suggest(key, STATE_NAMES), str(key))
            try:
                state[key] = _as_number(value)
            except ValueError as exc:
                raise _fail(str(exc), str(key)) from None
        return [state[name] for name in STATE_NAMES]
    if isinstance(v, (list, tuple)):
        if len(v) != len(STATE_NAMES):
            raise _fail(f"a list initial state must have {len(STATE_NAMES)} entries "
                        f"[{', '.join(STATE_NAMES)}], got {len(v)}")
        return _number_list(v)
    raise _fail(f"must be a mapping by state name or a list of {len(STATE_NAMES)} numbers, "
                f"got {_num(v)}")


def _default_initial_state() -> list[float]:
    return _check_initial_state(None)


class SimulationConfig(_Section):
    """One simulated scenario.

    Parameters
    ----------
    name : str or None
        Free-text name; defaults to the config file's stem (set by :func:`load_config`).
    plant : PlantConfig
    controller : ControllerConfig
    setpoint : SetpointConfig
    initial_state : list of float
        The 8 initial states [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot]
        in [m, m/s, rad, rad/s, m, m/s, rad, rad/s]. Given in YAML either as a mapping by
        state name (missing names are 0, except x and y which default to 0.075 m) or as a list
        of 8 numbers.
    duration : float or None
        Simulated time [s]; ``None`` = 4 setpoint periods for a rose, 20 s otherwise.
    integrator : IntegratorConfig
    metrics : MetricsConfig
    output : OutputConfig
    seed : int
        Seeds every random draw (sensor noise, random pokes, plant.randomize) together with the
        run's id, so a run is reproducible from its config and runs of a sweep do not share noise.
    sensors, estimator, actuator : dict or None
        Hardware components (see ``ballplate_cli/hardware/README.md``); None = ideal.
    disturbances : list of dict
        Pokes, torque pulses, random pokes (see ``ballplate_cli/hardware/README.md``).
    """

    name: str | None = None
    plant: PlantConfig = Field(default_factory=PlantConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    setpoint: SetpointConfig = Field(default_factory=SetpointConfig)
    initial_state: Annotated[list[float], BeforeValidator(_check_initial_state)] = Field(
        default_factory=_default_initial_state)
    duration: PosFloat | None = None
    integrator: IntegratorConfig = Field(default_factory=IntegratorConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    seed: Seed = 0
    sensors: dict[str, Any] | None = None
    estimator: dict[str, Any] | None = None
    actuator: dict[str, Any] | None = None
    disturbances: list[dict[str, Any]] = Field(default_factory=list)

    _source: str = PrivateAttr(default="<dict>")

    @field_validator("name", mode="before")
    @classmethod
    def _name_text(cls, v: Any) -> Any:
        if v is None or isinstance(v, str):
            if isinstance(v, str) and not v.strip():
                raise _fail("must not be empty")
            return v
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return str(v)
        raise _fail(f"must be a text, got {_num(v)}")

    @model_validator(mode="after")
    def _cross_checks(self) -> "SimulationConfig":
        params = self._build_parameters()
        hw = params.half_width
        sp = self.setpoint
        if sp.kind == "step":
            for axis in ("x", "y"):
                value = getattr(sp, axis)
                if not abs(value) < hw:
                    raise _fail(f"step target must be on the plate, |{axis}_s| < half_width = "
                                f"{_num(hw)} m, got {_num(value)}", f"setpoint.{axis}")
        if sp.kind == "rose" and sp.r > hw and not self.plant.allow_offplate_setpoint:
            raise _fail(f"the desired path leaves the plate: the rose reaches |x| = r = "
                        f"{_num(sp.r)} m > half_width = {_num(hw)} m (set "
                        "plant.allow_offplate_setpoint: true to allow it)", "setpoint.r")
        if self.controller.gains.explicit and not _entry(self.controller.kind).uses_gains:
            from ballplate_cli.control import registry

            raise _fail("explicit gains are only used by the linear-gain controllers ("
                        f"{', '.join(registry.linear_gain_kinds())}), not by "
                        f"{self.controller.kind}", "controller.gains.K1")
        if self.plant.plate_edge:
            for axis, idx in (("x", 0), ("y", 4)):
                value = self.initial_state[idx]
                if abs(value) > hw:
                    raise _fail(f"initial ball position is off the plate, |{axis}| > half_width "
                                f"= {_num(hw)} m, got {_num(value)} (set plant.plate_edge: "
                                "false to allow it)", f"initial_state.{axis}")
        check_hardware(self)
        duration = self.duration_value
        if duration < self.integrator.dt:
            raise _fail(f"must be at least one integrator step (dt = {_num(self.integrator.dt)} "
                        f"s), got {_num(duration)}", "duration")
        if sp.kind == "path":
            if not sp.file:
                raise _fail("a path setpoint needs setpoint.file (a CSV with x, y columns in m)", "setpoint.file")
            from ballplate_cli.setpoints.path import path_setpoint_from_csv

            try:
                path_setpoint_from_csv(sp.file, sp.period, half_width=hw)
            except (OSError, ValueError) as exc:
                raise _fail(str(exc), "setpoint.file") from None
        if sp.kind in PERIODIC_SETPOINTS:
            k = self.metrics.discard_periods
            if not duration > k * sp.period:
                if self.duration is not None:
                    raise _fail(f"must exceed metrics.discard_periods x setpoint.period = {k} x "
                                f"{_num(sp.period)} s = {_num(k * sp.period)} s, got "
                                f"{_num(duration)}", "duration")
                raise _fail(f"must be < the number of simulated periods (duration "
                            f"{_num(duration)} s / period {_num(sp.period)} s = "
                            f"{duration / sp.period:.6g}), got {k}", "metrics.discard_periods")
        return self

    def _build_parameters(self) -> PlantParameters:
        overrides = self.plant.params.overrides()
        try:
            return PlantParameters(**overrides)
        except ValueError as exc:
            text = str(exc)
            name = next((k for k in overrides if re.search(rf"\b{k}\b", text)), None)
            raise _fail(text, f"plant.params.{name}" if name else "plant.params") from None

    # --------------------------------------------------------------------------------------
    # Resolved values
    # --------------------------------------------------------------------------------------

    def plant_parameters(self) -> PlantParameters:
        """The plant parameters, Table 1.1 defaults with ``plant.params`` overrides applied.

        Raises
        ------
        ConfigError
            With field ``plant.params.<name>`` if :class:`PlantParameters` rejects a value.
        """
        try:
            return self._build_parameters()
        except PydanticCustomError as exc:
            ctx = exc.context or {}
            raise ConfigError(self.source, ctx.get("subpath", "plant.params"),
                              ctx.get("message", str(exc))) from None

    @property
    def source(self) -> str:
        """The file this configuration was read from (``"<dict>"`` when built from a dict)."""
        return self._source

    @property
    def tau_value(self) -> float:
        """Smoothing time constant of (3.3) actually used [s]."""
        return self.controller.tau_value

    @property
    def duration_value(self) -> float:
        """Simulated time actually used [s]."""
        if self.duration is not None:
            return float(self.duration)
        if self.setpoint.kind in PERIODIC_SETPOINTS:
            return DEFAULT_ROSE_PERIODS * float(self.setpoint.period)
        return DEFAULT_FIXED_DURATION

    @property
    def discard_time(self) -> float:
        """Start of the metrics window [s]: discard_periods * T_r for a rose, else 0."""
        if self.setpoint.kind in PERIODIC_SETPOINTS:
            return self.metrics.discard_periods * float(self.setpoint.period)
        return 0.0

    @property
    def name_value(self) -> str:
        """The run name (``"unnamed"`` if none was given or derived)."""
        return self.name if self.name is not None else "unnamed"

    @property
    def output_dir(self) -> Path:
        """Output directory: ``output.dir`` or ``results/<name>`` (the name made a safe file name,
        so ``name: ../../x`` cannot write outside ``results/``)."""
        return Path(self.output.dir) if self.output.dir is not None else Path("results") / safe_name(self.name_value)

    def initial_state_vector(self) -> list[float]:
        """Initial state [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot] (SI), 8 floats."""
        return [float(v) for v in self.initial_state]

    def resolved(self) -> dict[str, Any]:
        """The fully resolved configuration as a plain, JSON-serialisable dict.

        Every default is filled in: ``tau`` per controller kind, ``duration`` per setpoint
        kind, all plant parameters (``I_pzz`` resolved), the LQR weights (Q as its diagonal
        when diagonal, else the 5x5 matrix), ``initial_state`` as the 8-list and
        ``output.dir``. Derived quantities that are not inputs (``bl_sat``) are not included,
        so the result is itself a valid configuration that resolves to the same dict. Key
        order and values are deterministic; floats are Python floats. ``setpoint.curve`` is
        resolved into ``n``, ``d``; ``plant.allow_offplate_setpoint`` and ``output.rate``
        appear only when not at their defaults (false, null), so the run ids of configs
        written before these fields existed do not change.

        Returns
        -------
        dict
            Plain dicts, lists, str, int, float, bool and None only.
        """
        from ballplate_cli.control import registry

        c = self.controller
        sp = self.setpoint
        sections = registry.settings_sections()
        return {
            "name": self.name_value,
            "plant": {
                "model": self.plant.model,
                "axle_order": self.plant.axle_order,
                "params": {k: float(v) for k, v in self.plant_parameters().as_dict().items()},
                "plate_edge": "barrier" if self.plant.plate_edge == "barrier" else bool(self.plant.plate_edge),
                # non-default only, so the run ids of existing sweeps stay the same
                **({"allow_offplate_setpoint": True} if self.plant.allow_offplate_setpoint else {}),
                **_non_default(self.plant, {"restitution": 0.5, "angle_limit": None, "angle_restitution": 0.0,
                                            "randomize": {}}),
                **self.plant.resolved_friction(),
            },
            "controller": {
                "kind": c.kind,
                "tau": float(c.tau_value),
                "smoothing": c.smoothing,
                "sample_rate": None if c.sample_rate is None else float(c.sample_rate),
                "gains": {
                    "Q": c.gains.Q_canonical(),
                    "R": float(c.gains.R_value),
                    "K1": None if c.gains.K1 is None else [float(v) for v in c.gains.K1],
                    "K2": None if c.gains.K2 is None else [float(v) for v in c.gains.K2],
                },
                # the controllers' own sections: those resolved for every kind, then the rest
                # when given (so the run ids of configs without them stay the same)
                **{key: _resolved_section(c.section(key)) for key, (settings, _) in sections.items()
                   if settings.always},
                **_non_default(c, {"delay": 0, "recovery": "none", "recovery_threshold": 0.02,
                                   "recovery_window": 0.25, "recovery_horizon": 0.2,
                                   "model_params": None}),
                **{key: _resolved_section(c.section(key)) for key, (settings, _) in sections.items()
                   if not settings.always and c.section_given(key)},
            },
            "setpoint": {
                "kind": sp.kind,
                "n": int(sp.n),
                "d": int(sp.d),
                "r": float(sp.r),
                "period": float(sp.period),
                "x": float(sp.x),
                "y": float(sp.y),
                **({"file": str(sp.file)} if sp.kind == "path" else {}),
            },
            "initial_state": self.initial_state_vector(),
            "duration": float(self.duration_value),
            "integrator": {"method": self.integrator.method, "dt": float(self.integrator.dt),
                           "rtol": float(self.integrator.rtol), "atol": float(self.integrator.atol),
                           "max_step": float(self.integrator.max_step)},
            "metrics": {
                "sample_rate": float(self.metrics.sample_rate),
                "discard_periods": int(self.metrics.discard_periods),
                "reference": self.metrics.reference,
                **({} if self.metrics.measures == ["lsed"] else {"measures": list(self.metrics.measures)}),
                **({} if self.metrics.threshold == DEFAULT_THRESHOLD else {"threshold": float(self.metrics.threshold)}),
            },
            "output": {"dir": self.output_dir.as_posix(),
                       **({} if self.output.rate is None else {"rate": float(self.output.rate)})},
            **self._resolved_hardware(),
        }

    def _resolved_hardware(self) -> dict[str, Any]:
        """The top-level hardware fields (seed, sensors, estimator, actuator, disturbances), each
        only when not at its default (run ids of configs without them stay the same). Merged into
        :meth:`resolved` at the top level, with the plant/controller ones added to their sections
        by :meth:`resolved`'s caller below."""
        out: dict[str, Any] = {}
        if self.seed:
            out["seed"] = int(self.seed)
        for key in ("sensors", "estimator", "actuator"):
            if getattr(self, key):
                out[key] = getattr(self, key)
        if self.disturbances:
            out["disturbances"] = list(self.disturbances)
        return out


def _entry(kind: str) -> Any:
    from ballplate_cli.control import registry

    return registry.get(kind)


def _resolved_section(value: Any) -> Any:
    """A controller's own section as plain data: a model's fields in order (floats as floats;
    those of its ``omit_at_default`` only when not at their default), a free mapping as given."""
    if value is None or isinstance(value, Mapping):
        return value
    omit = type(value).omit_at_default
    fields = type(value).model_fields
    return {k: float(v) if isinstance(v, float) else v for k, v in value.model_dump().items()
            if k not in omit or v != fields[k].default}


#: Setpoint kinds with a period T_r (duration and metrics window in periods).
PERIODIC_SETPOINTS = ("rose", "path")


def _non_default(section, defaults: dict) -> dict:
    """The fields of ``section`` that differ from ``defaults`` (for :meth:`SimulationConfig.resolved`)."""
    out = {}
    for key, default in defaults.items():
        value = getattr(section, key)
        if value != default and value is not None or (default is not None and value is None):
            out[key] = float(value) if isinstance(value, float) else value
    return out
