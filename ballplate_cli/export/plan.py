"""What an export holds: the sampled controller of one config, as plain arrays.

:func:`plan_from_scenario` takes everything from the objects the compiled loop itself uses -
the scenario's :class:`~ballplate_cli.control.base.Design` (``cp``), its packed setpoint, the
resolved hardware vectors (estimator ``ep``, actuator ``ap``) - and never re-derives a gain or a
filter. Configs it cannot export raise :class:`ExportError` (one line naming the field and what
is supported).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ballplate_cli.hardware import actuators as A
from ballplate_cli.hardware import estimators as E
from ballplate_cli.hardware import sensors as S
from ballplate_cli.loop.scenario import Scenario

#: Controller modules the C export has a port of, by the module the registry names.
LAWS = {
    "ballplate_cli.control.integral": "integral",
    "ballplate_cli.control.sliding_mode": "sliding_mode",
    "ballplate_cli.control.feedforward": "feedforward",
    "ballplate_cli.control.optimal_tracking.controller": "optimal_tracking",
    "ballplate_cli.control.orbit_mpc.controller": "orbit_mpc",
}
#: Laws that track a stored orbit table (in ``cp``) instead of the packed setpoint.
ORBIT_LAWS = ("optimal_tracking", "orbit_mpc")
#: Estimator kinds the C export has a port of.
ESTIMATORS = ("none", "finite_difference", "kalman")
PRECISIONS = ("f64", "f32")


class ExportError(ValueError):
    """A config the export cannot turn into C; ``str()`` is one line naming the field."""


@dataclass
class Plan:
    """The sampled controller of one config, as the C code needs it (SI units)."""

    name: str
    kind: str                 #: controller.kind (registry name)
    law: str                  #: integral | sliding_mode | feedforward | optimal_tracking | orbit_mpc
    estimator: str            #: none | finite_difference | kalman
    sample_rate: float        #: [Hz]
    ts: float                 #: sample period [s], as the loop uses it
    delay: int                #: [samples]
    torque_max: float         #: actuator saturation [N m]
    cp: np.ndarray            #: Design.cp, verbatim (orbit_mpc: up to its writable workspace)
    sp: np.ndarray            #: packed setpoint (setpoints.compiled), verbatim
    mask: np.ndarray          #: measured slots (8 bools)
    camera_rate: float = 0.0  #: [Hz]; 0: a new camera frame at every sample
    fd_alpha: float = 1.0     #: finite_difference velocity low-pass coefficient
    fd_alpha_pos: float = 1.0 #: finite_difference position low-pass coefficient (1: none)
    Ad: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    Bd: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    K: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))   #: 8 x (measured slots)
    meas_idx: tuple[int, ...] = ()                                   #: the measured slots
    #: orbit laws: offsets and sizes read from the head of ``cp`` (:func:`orbit_layout`)
    orbit: dict = field(default_factory=dict)
    #: actuator.model dc_motor: the loop's actuator vector ``ap``, verbatim (empty otherwise); the
    #: torque command is not saturated and ``bp_step_motor`` adds the two motor voltages
    ap: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def dc_motor(self) -> bool:
        """True when the export turns the torque command into motor voltages (actuator dc_motor)."""
        return self.ap.size > 0

    @property
    def uses_setpoint(self) -> bool:
        """False for the orbit laws: they track the orbit stored in ``cp``, not the setpoint."""
        return self.law not in ORBIT_LAWS

    @property
    def sp_terms(self) -> int:
        return int(self.sp[0])

    @property
    def sp_mmax(self) -> int:
        return int(self.sp[2])


def check_controller(kind: str, sample_rate: float | None, recovery: str = "none",
                     setpoint_kind: str | None = None) -> None:
    """Refuse, before any design work, a controller the C export has no port of."""
    from ballplate_cli.control import registry

    if sample_rate is None:
        raise ExportError("controller.sample_rate: the C export needs a discrete-time controller; "
                          "set controller.sample_rate [Hz]")
    if registry.get(kind).module not in LAWS:
        supported = ", ".join(k for k in _supported_kinds())
        raise ExportError(f"controller.kind {kind!r} cannot be exported to C; supported: {supported}")
    if recovery != "none":
        raise ExportError(f"controller.recovery {recovery!r} cannot be exported to C; supported: none")
    if setpoint_kind is not None and LAWS[registry.get(kind).module] in ORBIT_LAWS and setpoint_kind != "rose":
        raise ExportError(f"setpoint.kind {setpoint_kind!r}: controller.kind {kind} tracks a periodic orbit "
                          "planned for a rose curve; supported: rose")


def plan_from_scenario(scn: Scenario, name: str = "controller") -> Plan:
    """The export plan of ``scn``; raises :class:`ExportError` for what cannot be exported."""
    check_controller(scn.kind, scn.sample_rate, scn.recovery)
    module = scn.controller.module
    est = scn.hardware.estimator_kind
    if est not in ESTIMATORS:  # pragma: no cover - the config validates the kind
        raise ExportError(f"estimator.kind {est!r} cannot be exported; supported: {', '.join(ESTIMATORS)}")
    hw = scn.hardware_inputs()
    model = (scn.hardware.actuator or {}).get("model", "gear_ratio")
    dc_motor = model == "dc_motor" and int(hw.ap[A.AP_MODEL]) == A.ACTUATOR_MODELS.index("dc_motor")
    if "actuator" in hw.slots and not dc_motor:
        extra = " with torque_speed" if model == "gear_ratio" else ""
        raise ExportError(f"actuator: model {model}{extra} cannot be exported to C; supported: "
                          "gear_ratio without torque_speed (the torque saturation), dc_motor (the motor voltages)")
    if dc_motor and est == "kalman":
        raise ExportError("estimator.kind kalman with actuator.model dc_motor cannot be exported to C: the simulated "
                          "filter predicts with the torque the motor delivers at the true plate rates, which the "
                          "controller does not know; supported with dc_motor: estimator none or finite_difference")
    ep = hw.ep
    law = LAWS[module]
    cp = np.asarray(scn.design.cp, dtype=float).copy()
    orbit = orbit_layout(law, cp) if law in ORBIT_LAWS else {}
    if law == "orbit_mpc":
        cp = cp[:orbit["o_ws"]].copy()  # the constant part; the workspace is the C code's state
        if orbit["delay"] != int(scn.delay):  # pragma: no cover - both from controller.delay
            raise ExportError("controller.delay: the MPC's delay prediction differs from the loop's delay")
    plan = Plan(name=name, kind=scn.kind, law=law, estimator=est,
                sample_rate=float(scn.sample_rate), ts=float(scn.sample_period), delay=int(scn.delay),
                torque_max=float(hw.ap[A.AP_TMAX] if dc_motor else hw.ap[0]), cp=cp,
                sp=np.asarray(scn.setpoint_vector(), dtype=float).copy(), mask=np.ones(8, dtype=bool),
                orbit=orbit)
    if dc_motor:
        plan.ap = np.asarray(hw.ap, dtype=float).copy()
    if "sensor" in hw.slots:
        plan.mask = ep[E.EP_MASK:E.EP_MASK + 8] > 0.5
        plan.camera_rate = float(hw.snp[S.SP_CAM_RATE])
    if est == "finite_difference":
        if ep[E.EP_TS] != plan.ts:  # pragma: no cover - both from the same sample rate
            raise ExportError("estimator: its sample period differs from the controller's")
        plan.fd_alpha = float(ep[E.EP_ALPHA])
        plan.fd_alpha_pos = float(ep[E.EP_ALPHA_POS])
    elif est == "kalman":
        if ep[E.EP_TV] > 0.5:
            gain = (scn.hardware.estimator or {}).get("gain", "steady_state")
            why = ("estimator.gain time_varying" if gain == "time_varying"
                   else "sensors.position.rate below controller.sample_rate (it needs the time-varying gain)")
            raise ExportError(f"{why} cannot be exported to C; supported: the steady-state Kalman gain "
                              "with a camera frame at every sample")
        ad, bd, kg = (int(ep[E.EP_OFF_AD]), int(ep[E.EP_OFF_BD]), int(ep[E.EP_OFF_K]))
        plan.Ad = ep[ad:ad + 64].reshape(8, 8).copy()
        plan.Bd = ep[bd:bd + 16].reshape(8, 2).copy()
        idx = tuple(int(i) for i in np.flatnonzero(plan.mask))
        plan.meas_idx = idx
        plan.K = ep[kg:kg + 64].reshape(8, 8)[:, list(idx)].copy()
    return plan


def orbit_layout(law: str, cp: np.ndarray) -> dict:
    """Where the orbit laws keep their tables in ``cp`` (read from its head, as their compiled
    laws do): offsets ``o_orb`` (orbit table), ``o_tr`` / ``n_tr`` (transition table), ``i_tau``
    (the blend's time constant), ``o_x0`` (initial state), ``n_orb`` (orbit grid points) and,
    for orbit_mpc, the MPC's sizes and offsets (``ballplate_cli.control.orbit_mpc.controller``)."""
    if law == "optimal_tracking":
        out = {"o_orb": int(cp[0]), "o_tr": int(cp[1]), "n_tr": int(cp[2]), "i_tau": 3, "o_k": 4, "o_x0": 14}
    else:
        from ballplate_cli.control.orbit_mpc import controller as mpc

        out = {"o_orb": int(cp[mpc._O_ORB]), "o_tr": int(cp[mpc._O_TR]), "n_tr": int(cp[mpc._N_TR]),
               "i_tau": mpc._TAU, "o_x0": mpc._X0, "M": int(cp[mpc._M]), "N": int(cp[mpc._N]),
               "i_h": mpc._H, "i_tmax": mpc._TMAX, "i_ts": mpc._TS, "o_hq": int(cp[mpc._O_HQ]),
               "o_g": int(cp[mpc._O_G]), "o_kv": int(cp[mpc._O_KV]), "o_ws": int(cp[mpc._O_WS]),
               "o_pp": int(cp[mpc._O_PP]), "max_iter": int(cp[mpc._MAXIT]), "delay": int(cp[mpc._DELAY]),
               "predict": bool(cp[mpc._DELAY] > 0 and cp[mpc._TS] > 0 and cp[mpc._MODEL] == 0.0),
               "axle": int(cp[mpc._AXLE])}
    out["n_orb"] = int(cp[out["o_orb"]])
    return out


def _supported_kinds() -> list[str]:
    from ballplate_cli.control import registry

    return [k for k in registry.kinds() if registry.get(k).module in LAWS]
