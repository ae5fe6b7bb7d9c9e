"""A scenario: everything one simulation needs, resolved to plain data (config -> scenario).

:func:`make_scenario` builds one from keyword arguments (for scripting and tests);
:func:`scenario_from_config` from a validated :class:`ballplate_cli.config.SimulationConfig`.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from ballplate_cli.control import registry
from ballplate_cli.control.base import ControllerType, Design, DesignInputs
from ballplate_cli.control.recovery import RECOVERY_LAWS
from ballplate_cli.loop import slots as S
from ballplate_cli.loop.assemble import Slots
from ballplate_cli.loop.hardware import HardwareSpec, Resolved, resolve
from ballplate_cli.model.params import FrictionParameters, PlantParameters
from ballplate_cli.model.plant import (
    AXLE_CODES,
    PLANT_COMPONENTS,
    PLANT_MODELS,
    axis_matrices,
    friction_plant_vector,
    linear_matrices,
    plant_vector,
)
from ballplate_cli.setpoints.setpoint import (
    AxisFilters,
    Setpoint,
    build_setpoint,
    regulation_setpoint,
    rose_curve,
    step_setpoint,
)

#: The plant slot's component when the plant has friction.
FRICTION_PLANT = "ballplate_cli.model.plant:thesis_plant_friction"
DEFAULT_X0 = (0.075, 0.0, 0.0, 0.0, 0.075, 0.0, 0.0, 0.0)


@dataclass
class Scenario:
    """One closed-loop simulation, fully resolved.

    ``smc`` holds the sliding-mode parameters (lam [1/s], k_bl, bl_size [m/s], measurement
    'global'|'plate'); ``period`` is the setpoint period T_r [s] (None for step/regulation).
    """

    params: PlantParameters
    model: str
    axle_order: str
    kind: str
    gains: Design
    setpoint: Setpoint
    x0: np.ndarray
    duration: float
    dt: float
    method: str = "dopri5"
    plate_edge: bool = True
    smc: dict = field(default_factory=lambda: {"lam": 2.0, "k_bl": 100.0, "bl_size": 0.001, "measurement": "global"})
    period: float | None = None
    meta: dict = field(default_factory=dict)
    rtol: float = 1e-5
    atol: float = 1e-8
    max_step: float = 0.05
    sample_rate: float | None = None
    #: Controller delay between sampling and applying the torques [samples] (sampled control).
    delay: int = 0
    #: Sensors, estimator, actuator, disturbances, edges (defaults: the thesis's ideal setting).
    hardware: HardwareSpec = field(default_factory=HardwareSpec)
    #: The model the controller is designed on (None: ``params``, the simulated plant).
    design_params: PlantParameters | None = None
    #: Recovery law the loop runs: ``none``, ``resmooth`` (re-apply (3.3) when the position error
    #: extrapolated ``recovery_horizon`` [s] ahead by the velocity error exceeds its running mean
    #: (time constant ``recovery_window`` [s]) by ``recovery_threshold`` [m]), with the smoothing
    #: time constant ``tau`` [s]) or ``replan`` (the controller's own, in its compiled law: the
    #: loop's recovery is off).
    recovery: str = "none"
    recovery_threshold: float = 0.02
    recovery_window: float = 0.25
    recovery_horizon: float = 0.2
    tau: float = 1.0
    #: Axle friction and rolling resistance of the simulated plant (None or all zero: none, the
    #: thesis's model and its default plant slot).
    friction: FrictionParameters | None = None

    def __post_init__(self):
        self.A, self.B = linear_matrices(self.params, self.axle_order)
        self.controller: ControllerType = registry.get(self.kind)
        if not self.plate_edge and self.hardware.edge == "stop":
            self.hardware = dataclasses.replace(self.hardware, edge="off")

    @property
    def design(self) -> Design:
        """The controller's design (compiled parameters ``cp`` and gain rows)."""
        return self.gains

    def hardware_inputs(self) -> Resolved:
        """The hardware components and their parameter vectors (:mod:`.hardware`)."""
        A, B = linear_matrices(self.design_params or self.params, self.axle_order)
        return resolve(self.hardware, params=self.params, design_A=A, design_B=B,
                       sample_rate=self.sample_rate, duration=self.duration)

    def slots(self, resolved: Resolved | None = None) -> Slots:
        """The loop's components for this scenario."""
        resolved = resolved or self.hardware_inputs()
        plant = FRICTION_PLANT if self.has_friction else PLANT_COMPONENTS[(self.model, self.axle_order)]
        return Slots(controller=self.controller.module, plant=plant, **resolved.slots)

    @property
    def has_friction(self) -> bool:
        """True when the simulated plant has friction (the friction plant fills the slot)."""
        return self.friction is not None and self.friction.active

    def plant_vector(self) -> np.ndarray:
        """The plant slot's parameter vector (:func:`~ballplate_cli.model.plant.plant_vector`,
        with friction :func:`~ballplate_cli.model.plant.friction_plant_vector`)."""
        if self.has_friction:
            return friction_plant_vector(self.model, self.params, self.friction, self.axle_order)
        return plant_vector(self.model, self.params, self.axle_order)

    def recovery_vector(self) -> np.ndarray:
        """``rec`` of the loop (layout: the ``REC_*`` offsets of :mod:`ballplate_cli.loop.slots`):
        [mode, threshold [m], tau [s], active, t_r, armed, offsets (12), window [s], mean error
        [m], time of the mean [s], horizon [s]]."""
        if self.recovery not in RECOVERY_LAWS:
            raise ValueError(f"controller.recovery: unknown value {self.recovery!r}; allowed: "
                             f"{', '.join(RECOVERY_LAWS)}")
        if not self.recovery_window > 0:
            raise ValueError(f"controller.recovery_window must be > 0 s, got {self.recovery_window}")
        if not self.recovery_horizon >= 0:
            raise ValueError(f"controller.recovery_horizon must be >= 0 s, got "
                             f"{self.recovery_horizon}")
        rec = np.zeros(S.REC_SIZE)
        rec[S.REC_MODE] = 1.0 if self.recovery == "resmooth" else 0.0
        rec[S.REC_THRESHOLD] = self.recovery_threshold
        rec[S.REC_TAU] = self.tau
        rec[S.REC_ARMED] = 1.0
        rec[S.REC_WINDOW] = self.recovery_window
        rec[S.REC_HORIZON] = self.recovery_horizon
        return rec

    def setpoint_vector(self) -> np.ndarray:
        """The setpoint packed for the compiled loop (:mod:`ballplate_cli.setpoints.compiled`)."""
        return self.setpoint.packed

    @property
    def axle_code(self) -> int:
        return AXLE_CODES[self.axle_order]

    @property
    def sample_period(self) -> float:
        """Controller sample period [s]; 0.0 for a continuous-time controller."""
        return 0.0 if self.sample_rate is None else 1.0 / self.sample_rate


def make_scenario(*, kind: str = "feedforward", model: str = "coupled", setpoint: str = "rose",
                  n: int = 2, d: int = 1, r: float = 0.15, period: float = 6.0,
                  step_x: float = 0.0, step_y: float = 0.0, tau: float | None = None,
                  smoothing: str = "componentwise", x0=DEFAULT_X0, duration: float | None = None,
                  dt: float = 2e-3, method: str = "dopri5", params: PlantParameters | None = None,
                  axle_order: str = "beta_outer", plate_edge: bool = True, Q=None, R=None, K1=None, K2=None,
                  lam: float = 2.0, k_bl: float = 100.0, bl_size: float = 0.001,
                  measurement: str = "global", meta: dict | None = None,
                  rtol: float = 1e-5, atol: float = 1e-8, max_step: float = 0.05,
                  sample_rate: float | None = None, delay: int = 0,
                  hardware: HardwareSpec | None = None,
                  design_params: PlantParameters | None = None, recovery: str = "none",
                  recovery_threshold: float = 0.02, recovery_window: float = 0.25,
                  recovery_horizon: float = 0.2, optimal: dict | None = None,
                  path_file: str | None = None, friction: FrictionParameters | None = None,
                  settings: object = None) -> Scenario:
    """Build a scenario from plain values (defaults: the thesis's quadrifolium at T_r = 6 s).

    ``sample_rate`` [Hz] makes the controller discrete-time: it samples the state every
    1/sample_rate s and holds its torques in between (zero-order hold), with its error
    integrators updated by forward Euler at the samples (thesis Section 5.5, future work). ``None``
    is the thesis's continuous-time controller; ``delay`` holds each computed torque for that
    many samples before it is applied. ``hardware`` adds sensors, an estimator, an actuator model,
    disturbances and edge modes (:mod:`ballplate_cli.loop.hardware`); ``design_params`` is the
    model the controller (gains, feed-forward setpoint, estimator) is designed on when it differs
    from the simulated plant ``params``. ``recovery='resmooth'`` re-applies the smoothing (3.3)
    from the disturbed state when the position error extrapolated ``recovery_horizon`` [s] ahead
    by the velocity error exceeds its running mean (time constant ``recovery_window`` [s]) by
    ``recovery_threshold`` [m].
    ``optimal`` holds the ``optimal_tracking`` controller's design options
    (:data:`ballplate_cli.control.optimal_tracking.controller.DEFAULTS`). ``friction`` adds axle
    friction and the ball's rolling resistance to the simulated plant (not to the controller's
    model); ``settings`` is the controller's own config section (``DesignInputs.settings``: a
    model instance, a dict or None).
    """
    if sample_rate is not None and not sample_rate > 0:
        raise ValueError("sample_rate must be > 0 Hz (or None for a continuous-time controller)")
    ctype = registry.get(kind)
    if model not in PLANT_MODELS:
        raise ValueError(f"unknown plant model {model!r}; allowed: {', '.join(PLANT_MODELS)}")
    params = params or PlantParameters()
    dparams = design_params or params
    if delay and sample_rate is None:
        raise ValueError("controller.delay needs controller.sample_rate (a discrete-time controller)")
    if not 0 <= int(delay) <= 16:
        raise ValueError(f"controller.delay must be 0..16 samples, got {delay}")
    tau = ctype.default_tau if tau is None else float(tau)
    recovery = ctype.recovery_law(recovery)
    x0 = np.asarray(x0, dtype=float)
    A1, B1, A2, B2 = axis_matrices(dparams, axle_order)
    filters = (AxisFilters.from_axis(A1, B1), AxisFilters.from_axis(A2, B2))
    if setpoint == "rose":
        sp = _analytic_setpoint(setpoint, (n, d, r, period), filters, smoothing, tau, tuple(x0.tolist()))
        T = float(period)
    elif setpoint == "step":
        sp = _analytic_setpoint(setpoint, (step_x, step_y), filters, smoothing, tau, tuple(x0.tolist()))
        T = None
    elif setpoint == "regulation":
        sp = _analytic_setpoint(setpoint, (), filters, smoothing, tau, tuple(x0.tolist()))
        T = None
    elif setpoint == "path":
        from ballplate_cli.setpoints.path import path_setpoint_from_csv

        desired = path_setpoint_from_csv(path_file, period, half_width=(params or PlantParameters()).half_width).desired
        sp = build_setpoint(desired, filters, smoothing, tau, x0)
        T = float(period)
    else:
        raise ValueError(f"unknown setpoint kind {setpoint!r}; allowed: rose, step, regulation, path")
    if duration is None:
        duration = 4 * T if T is not None else 20.0
    smc = {"lam": float(lam), "k_bl": float(k_bl), "bl_size": float(bl_size), "measurement": measurement}
    gains = ctype.design(DesignInputs(
        params=dparams, axle_order=axle_order, gains={"Q": Q, "R": R, "K1": K1, "K2": K2}, sliding=smc,
        sample_rate=sample_rate, setpoint=sp,
        setpoint_spec={"kind": setpoint, "n": n, "d": d, "r": r, "period": T, "x": step_x, "y": step_y},
        extra={"plant_model": model, "x0": x0, "tau": tau, "optimal": optimal or {}, "delay": int(delay),
               "estimate_cov": _estimate_cov(hardware, dparams, axle_order, sample_rate),
               "recovery": recovery, "recovery_threshold": float(recovery_threshold),
               "recovery_horizon": float(recovery_horizon)},
        settings=settings))
    info = {
        "controller": kind, "plant": model, "axle_order": axle_order, "smoothing": smoothing, "tau": tau,
        "measurement": measurement if kind == "sliding_mode" else None,
        "setpoint": {"kind": setpoint, "n": n, "d": d, "r": r, "period": T, "x": step_x, "y": step_y},
        "torque_max": params.torque_max, "half_width": params.half_width, "dt": dt, "method": method,
        "rtol": rtol if method == "dopri5" else None, "atol": atol if method == "dopri5" else None,
        "gains": {"K1": gains.K1.tolist(), "K2": gains.K2.tolist(), "source": gains.source},
        "bl_size": bl_size if kind == "sliding_mode" else None,
        "sample_rate": sample_rate,
        "duration": float(duration), "x0": x0.tolist(), "params": params.as_dict(),
    }
    if recovery != "none":
        info["recovery"] = recovery
    if gains.info:  # what the design chose (orbit_mpc: its tuning and margins, rig-dependent)
        info["design"] = dict(gains.info)
    if friction is not None and friction.active:
        info["friction"] = dataclasses.asdict(friction)
    info.update(meta or {})
    return Scenario(params=params, model=model, axle_order=axle_order, kind=kind, gains=gains, setpoint=sp,
                    x0=x0, duration=float(duration), dt=float(dt), method=method, plate_edge=plate_edge,
                    smc=smc, period=T, meta=info, rtol=float(rtol), atol=float(atol), max_step=float(max_step),
                    sample_rate=None if sample_rate is None else float(sample_rate), delay=int(delay),
                    hardware=hardware or HardwareSpec(), design_params=design_params, recovery=recovery,
                    recovery_threshold=float(recovery_threshold),
                    recovery_window=float(recovery_window),
                    recovery_horizon=float(recovery_horizon), tau=float(tau), friction=friction)


_ANALYTIC_CURVES = {"rose": rose_curve, "step": step_setpoint, "regulation": regulation_setpoint}


@functools.lru_cache(maxsize=256)
def _analytic_setpoint(kind: str, args: tuple, filters: tuple, smoothing: str, tau: float,
                       x0: tuple) -> Setpoint:
    """The setpoint of a rose, step or regulation: :func:`build_setpoint` of that desired curve,
    built once per process for the same values. A sweep's runs share it wherever only the
    controller differs (the setpoint, its packed form and its desired curve are read, never
    written)."""
    return build_setpoint(_ANALYTIC_CURVES[kind](*args), filters, smoothing, tau, np.array(x0))


def _estimate_cov(hardware, dparams, axle_order, sample_rate):
    """The estimator's steady-state error covariance for the controller's design (None when
    the controller sees no filtered estimate): :func:`.hardware.estimate_covariance`."""
    if hardware is None:
        return None
    from ballplate_cli.loop.hardware import estimate_covariance

    A, B = linear_matrices(dparams, axle_order)
    return estimate_covariance(hardware, design_A=A, design_B=B, sample_rate=sample_rate)


def scenario_from_config(cfg) -> Scenario:
    """Scenario from a validated ``SimulationConfig`` (see :mod:`ballplate_cli.config`).

    The run key that seeds the random draws is the hash of the resolved config (its sweep run id),
    so a run is reproducible from its config alone; ``plant.randomize`` draws the simulated
    plant around ``plant.params`` while the controller designs on ``controller.model_params``
    (default ``plant.params``).
    """
    import hashlib
    import json

    from ballplate_cli.hardware.mismatch import randomize_params

    c = cfg.controller
    sp = cfg.setpoint
    g = c.gains
    sl = c.sliding
    resolved = cfg.resolved()
    run_key = hashlib.sha256(json.dumps({k: v for k, v in resolved.items() if k not in ("name", "output")},
                                        sort_keys=True, default=str).encode()).hexdigest()[:16]
    nominal = cfg.plant_parameters()
    design = dataclasses.replace(nominal, **c.model_params) if c.model_params else None
    params = nominal
    if cfg.plant.randomize:
        from ballplate_cli.hardware.mismatch import run_rng

        params = randomize_params(nominal, dict(cfg.plant.randomize), run_rng(cfg.seed, run_key, "randomize"))
        design = design or nominal
    hw = HardwareSpec(sensors=cfg.sensors, estimator=cfg.estimator, actuator=cfg.actuator,
                      disturbances=tuple(cfg.disturbances), edge=cfg.plant.edge_mode,
                      restitution=cfg.plant.restitution, angle_limit=cfg.plant.angle_limit,
                      angle_restitution=cfg.plant.angle_restitution, seed=cfg.seed, run_key=run_key)
    scn = make_scenario(
        kind=c.kind, model=cfg.plant.model, setpoint=sp.kind, n=sp.n, d=sp.d, r=sp.r, period=sp.period,
        step_x=sp.x, step_y=sp.y, tau=cfg.tau_value, smoothing=c.smoothing, x0=cfg.initial_state_vector(),
        duration=cfg.duration_value, dt=cfg.integrator.dt, method=cfg.integrator.method,
        params=params, axle_order=cfg.plant.axle_order, plate_edge=cfg.plant.plate_edge is not False,
        Q=g.Q if g is not None else None, R=g.R if g is not None else None,
        K1=g.K1 if g is not None else None, K2=g.K2 if g is not None else None,
        lam=sl.lam, k_bl=sl.k_bl, bl_size=sl.bl_size, measurement=sl.measurement,
        meta={"name": cfg.name, "config": resolved, "run_key": run_key},
        rtol=cfg.integrator.rtol, atol=cfg.integrator.atol, max_step=cfg.integrator.max_step,
        sample_rate=c.sample_rate, delay=c.delay, hardware=hw, design_params=design,
        recovery=c.recovery, recovery_threshold=c.recovery_threshold,
        recovery_window=c.recovery_window, recovery_horizon=c.recovery_horizon,
        optimal=c.optimal,
        path_file=sp.file,
        friction=cfg.plant.friction_parameters(),
        settings=c.own_settings(),
    )
    if cfg.plant.randomize:
        scn.meta["params"] = params.as_dict()
    return scn
