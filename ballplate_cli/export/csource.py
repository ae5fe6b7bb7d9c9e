"""The C99 sources of an export: each a port of the compiled loop's sampled controller path.

One sample of the loop (``_sample`` in :mod:`ballplate_cli.loop.kernel`) is, for the
controller: estimator (from the sensor's measurement and the torques applied over the last
interval) -> setpoint at t -> control law -> forward-Euler update of the two integral states ->
delay line -> the actuator's saturation. ``bp_step`` does exactly that, in the same order and
with the same floating-point operations (the same association of every sum), so in double
precision its torques equal the loop's to rounding. Only the parts the plan needs are emitted.

With ``actuator.model: dc_motor`` the loop's motor takes the command unsaturated (its limits act
on the voltage), so the torque output is the command, and ``bp_step_motor`` adds the two motor
voltages: ``dc_motor_voltage`` of :mod:`ballplate_cli.hardware.actuators` translated by
:mod:`.pyc`, limited to +-V_max as ``dc_motor_torque`` limits it, at the estimated plate rates,
with the motor constants read from the loop's ``ap`` (``bp_ap``). ``bp_step`` calls it.

The orbit laws (``optimal_tracking``, ``orbit_mpc``) come from :mod:`.corbit`.

Files: ``ballplate_controller.h`` (the API), ``ballplate_controller.c`` (the code),
``ballplate_params.h`` / ``ballplate_params.c`` (precision, sizes and the constant tables).
"""

from __future__ import annotations

import numpy as np

from ballplate_cli.export import corbit
from ballplate_cli.export.plan import Plan
from ballplate_cli.export.pyc import literal, translate
from ballplate_cli.hardware import actuators as A
from ballplate_cli.model import plant
from ballplate_cli.model._generated import plant_code as gen

#: Sizes [bytes] the memory figures assume on the target: a 32-bit microcontroller.
TARGET_LONG = 4

_SCALARS = ("pos", "pos_dot", "ang", "ang_dot", "lam")


def real_size(precision: str) -> int:
    return 4 if precision == "f32" else 8


def _lit(v: float, precision: str) -> str:
    return literal(v, precision == "f32")


def _array(name: str, values, precision: str, per_line: int = 4) -> str:
    vals = [_lit(v, precision) for v in np.asarray(values, dtype=float).ravel()]
    rows = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    body = ",\n    ".join(rows)
    return f"const bp_real {name}[{len(vals)}] = {{\n    {body}\n}};\n"


# --- ballplate_controller.h -------------------------------------------------------------------

HEADER = """\
/* ballplate_controller.h - the sampled ball-and-plate controller exported from {source}
 * by `ballplate export` ({law} control law, {estimator} estimator, {rate:g} Hz, {precision}).
 * Generated: re-export instead of editing.
 *
 * Call bp_init() once before the first sample, then bp_step() once per sample, every
 * {ts_ms:g} ms, in order. No dynamic allocation; the code uses nothing of the C library beyond
 * math.h. All state is static: one controller per program.
 */
#ifndef BALLPLATE_CONTROLLER_H
#define BALLPLATE_CONTROLLER_H

/* Number of entries of the measurement vector. */
#define BP_N_MEASUREMENT 8
/* Controller sample rate [Hz] and period [s]. */
#define BP_SAMPLE_RATE {rate_lit}
#define BP_SAMPLE_PERIOD {ts_lit}

/* Reset the controller: sample counter, integral states, estimator, delay line. */
void bp_init(void);

/* One controller sample.
 *
 * measurement[8]: what the sensors read at this sample, in the plant's state order
 *   [0] x         ball position along the plate's x axis      [m]   {m0}
 *   [1] x_dot     ball velocity along x                       [m/s] {m1}
 *   [2] beta      plate angle about the beta axle             [rad] {m2}
 *   [3] beta_dot  its rate                                    [rad/s] {m3}
 *   [4] y         ball position along the plate's y axis      [m]   {m4}
 *   [5] y_dot     ball velocity along y                       [m/s] {m5}
 *   [6] gamma     plate angle about the gamma axle            [rad] {m6}
 *   [7] gamma_dot its rate                                    [rad/s] {m7}
 *   Entries marked "not read" are ignored (pass anything, e.g. NAN).
 * t: time since the start of the run [s] (the sample instant k / BP_SAMPLE_RATE); {t_note}
 * torques[2]: output, the axle torques to apply until the next sample [N m]
 *   [T_beta, T_gamma], saturated at +-{tmax:g} N m{delay_note}.
 */
void bp_step(const double measurement[BP_N_MEASUREMENT], double t, double torques[2]);

/* For tests (test_vectors.c): the controller's whole state as BP_N_STATE doubles,
 * [{state_layout}].
 * bp_set_state() followed by bp_step() checks one sample on its own. */
#define BP_N_STATE {n_state}
void bp_get_state(double state[BP_N_STATE]);
void bp_set_state(const double state[BP_N_STATE]);

#endif
"""


def header(plan: Plan, precision: str, source: str) -> str:
    est = plan.estimator
    notes = {}
    for i in range(8):
        read = bool(plan.mask[i]) and (est != "finite_difference" or i % 2 == 0)
        notes[f"m{i}"] = "" if read else "(not read)"
    delay = (f";\n *   a torque computed at sample k is output at sample k + {plan.delay} "
             f"(zeros before)" if plan.delay else "")
    layout = ", ".join(name if n == 1 else f"{name} ({n})" for _, name, n, _ in state_fields(plan))
    t_note = ("the setpoint\n *   (the smoothed reference the config describes) is evaluated at t." if plan.uses_setpoint
              else "the stored orbit\n *   (and the planned transition onto it) is evaluated at t.")
    if plan.dc_motor:
        tmax_note = ("not saturated here: the motor's voltage limit\n *   acts through bp_step_motor's voltages"
                     f"{delay}.\n */\nvoid bp_step(const double measurement[BP_N_MEASUREMENT], double t, "
                     "double torques[2]);\n\n" + MOTOR_DECL.format(**_motor_numbers(plan)))
        text = HEADER.replace("saturated at +-{tmax:g} N m{delay_note}.\n */\n"
                              "void bp_step(const double measurement[BP_N_MEASUREMENT], double t, double torques[2]);\n",
                              "{tmax_note}")
        if text == HEADER:  # pragma: no cover - guards the template
            raise AssertionError("header template changed")
        text = text.replace("{tmax_note}", tmax_note.replace("{", "{{").replace("}", "}}"))
    else:
        text = HEADER
    text = text.format(t_note=t_note, state_layout=layout, n_state=state_size(plan),
                         source=source, law=plan.law, estimator=est, rate=plan.sample_rate,
                         precision=precision, ts_ms=plan.ts * 1e3, rate_lit=literal(plan.sample_rate, False),
                         ts_lit=literal(plan.ts, False), tmax=plan.torque_max, delay_note=delay, **notes)
    return "\n".join(line.rstrip() for line in text.split("\n"))


MOTOR_DECL = """\
/* The same sample, and the two motor voltages of the DC-motor drives (actuator.model dc_motor):
 * voltages[2]: output, [V_beta, V_gamma] [V], to apply until the next sample. The motor's static
 *   inverse of the simulation (hardware/actuators.py dc_motor_voltage, then the limit),
 *   V = R T / (eta N K_t) + K_e N w, saturated at +-{vmax:g} V, for each axle's torque
 *   command T (= torques[i]) and w the controller's estimate of that axle's rate
 *   (beta_dot, gamma_dot) at this sample. The drive's current limit{imax_note} is the drive's:
 *   the simulation applies it to the current the voltage drives, not to the voltage. */
void bp_step_motor(const double measurement[BP_N_MEASUREMENT], double t, double torques[2],
                   double voltages[2]);
"""


def _motor_numbers(plan: Plan) -> dict:
    imax = float(plan.ap[A.AP_IMAX])
    return {"vmax": float(plan.ap[A.AP_VMAX]),
            "imax_note": f" (+-{imax:g} A)" if np.isfinite(imax) else " (none configured)"}


# --- ballplate_params.h / .c --------------------------------------------------------------------

PARAMS_H = """\
/* ballplate_params.h - precision, sizes and constant tables of the exported controller
 * (generated by `ballplate export` from {source}; the values are those the simulation uses). */
#ifndef BALLPLATE_PARAMS_H
#define BALLPLATE_PARAMS_H

#include <math.h>

/* Arithmetic precision: {precision}. */
typedef {ctype} bp_real;
#define BP_SIN {fn[sin]}
#define BP_COS {fn[cos]}
#define BP_EXP {fn[exp]}
#define BP_SQRT {fn[sqrt]}
#define BP_FLOOR {fn[floor]}
#define BP_POW {fn[pow]}
#define BP_FABS {fn[fabs]}

/* Sample period [s], delay [samples], torque limit [N m]. */
#define BP_TS {ts}
#define BP_DELAY {delay}
#define BP_TORQUE_MAX {tmax}

/* Controller parameters cp of the design (layout: the control law's module). */
#define BP_N_CP {n_cp}
extern const bp_real bp_cp[BP_N_CP];
{setpoint}{estimator}{motor}
#endif
"""

_MOTOR_H = """
/* DC-motor drives: the simulation's actuator vector ap, verbatim (layout: the AP_* offsets of
 * hardware/actuators.py); the motor constants are read from it at these offsets:
 * R [ohm], K_t [N m/A], K_e [V s/rad], N [-], V_max [V], eta [-], drive current limit [A]. */
#define BP_N_AP {n_ap}
#define BP_AP_R {r}
#define BP_AP_KT {kt}
#define BP_AP_KE {ke}
#define BP_AP_N {n}
#define BP_AP_VMAX {vmax}
#define BP_AP_ETA {eta}
#define BP_AP_IMAX {imax}
extern const bp_real bp_ap[BP_N_AP];
"""

_FN = {"f64": {"sin": "sin", "cos": "cos", "exp": "exp", "sqrt": "sqrt", "floor": "floor", "pow": "pow",
               "fabs": "fabs"},
       "f32": {"sin": "sinf", "cos": "cosf", "exp": "expf", "sqrt": "sqrtf", "floor": "floorf", "pow": "powf",
               "fabs": "fabsf"}}

_SETPOINT_H = """
/* Setpoint: packed exponential sum [n_terms, omega_0, m_max, then per term sigma, omega, m,
 * Re c (12), Im c (12)]; m_max < 0: no common base frequency. */
#define BP_SP_TERMS {sp_terms}
#define BP_SP_MMAX {sp_mmax}
#define BP_N_SP {n_sp}
extern const bp_real bp_sp[BP_N_SP];
"""


def params_h(plan: Plan, precision: str, source: str) -> str:
    est = ""
    if plan.estimator == "finite_difference":
        est = (f"\n/* Finite-difference estimator: low-pass coefficients of the velocities and the\n"
               f" * positions (1: none); camera frame rate [Hz] (0: a frame at every sample). */\n"
               f"#define BP_FD_ALPHA {_lit(plan.fd_alpha, precision)}\n"
               f"#define BP_FD_ALPHA_POS {_lit(plan.fd_alpha_pos, precision)}\n")
    elif plan.estimator == "kalman":
        m = len(plan.meas_idx)
        est = (f"\n/* Steady-state Kalman filter on the zero-order-hold discretized linear model:\n"
               f" * x- = A_d x + B_d u_prev, x = x- + K (y - x-) on the {m} measured slots bp_kf_idx. */\n"
               f"#define BP_KF_NY {m}\n"
               f"extern const bp_real bp_kf_ad[64];\n"
               f"extern const bp_real bp_kf_bd[16];\n"
               f"extern const bp_real bp_kf_k[8 * BP_KF_NY];\n"
               f"extern const unsigned char bp_kf_idx[BP_KF_NY];\n")
    if plan.estimator != "none" and plan.camera_rate > 0:
        est += f"#define BP_CAMERA_RATE {literal(plan.camera_rate, False)}\n"
    if plan.uses_setpoint:
        setpoint = _SETPOINT_H.format(sp_terms=plan.sp_terms, sp_mmax=plan.sp_mmax, n_sp=plan.sp.size)
    else:
        setpoint = corbit.params_h(plan)
    text = PARAMS_H
    if plan.dc_motor:  # the command is not saturated: the motor's voltage limit BP_AP_VMAX acts instead
        text = text.replace("/* Sample period [s], delay [samples], torque limit [N m]. */",
                            "/* Sample period [s], delay [samples]. The torque command is not saturated: the DC-motor\n"
                            " * drives' voltage limit (bp_ap[BP_AP_VMAX]) acts instead. */")
        text = text.replace("#define BP_TORQUE_MAX {tmax}\n", "")
    return text.format(source=source, precision=precision, ctype="float" if precision == "f32" else "double",
                           fn=_FN[precision], ts=_lit(plan.ts, precision), delay=plan.delay,
                           tmax=_lit(plan.torque_max, precision), n_cp=plan.cp.size, setpoint=setpoint,
                           estimator=est, motor=_motor_h(plan))


def _motor_h(plan: Plan) -> str:
    if not plan.dc_motor:
        return ""
    return _MOTOR_H.format(n_ap=plan.ap.size, r=A.AP_R, kt=A.AP_KT, ke=A.AP_KE, n=A.AP_N, vmax=A.AP_VMAX,
                           eta=A.AP_ETA, imax=A.AP_IMAX)


def params_c(plan: Plan, precision: str, source: str) -> str:
    what = "the packed setpoint" if plan.uses_setpoint else "its stored orbit tables"
    out = [f"/* ballplate_params.c - the exported controller's constant tables (generated by\n"
           f" * `ballplate export` from {source}: the design's cp with {what} and the\n"
           f" * estimator's matrices, exactly as the simulation uses them{', rounded to float' if precision == 'f32' else ''}). */\n",
           '#include "ballplate_params.h"\n', "\n", _array("bp_cp", plan.cp, precision)]
    if plan.uses_setpoint:
        out += ["\n", _array("bp_sp", plan.sp, precision, per_line=3)]
    if plan.estimator == "kalman":
        idx = ", ".join(str(i) for i in plan.meas_idx)
        out += ["\n", _array("bp_kf_ad", plan.Ad, precision), "\n", _array("bp_kf_bd", plan.Bd, precision, 2),
                "\n", _array("bp_kf_k", plan.K, precision, max(1, len(plan.meas_idx))), "\n",
                f"const unsigned char bp_kf_idx[{len(plan.meas_idx)}] = {{{idx}}};\n"]
    if plan.dc_motor:
        # INFINITY (C99 math.h): a slot without a limit (AP_IMAX when the drive has none)
        vals = [_lit(v, precision) if np.isfinite(v) else ("INFINITY" if v > 0 else "-INFINITY") for v in plan.ap]
        rows = [", ".join(vals[i:i + 4]) for i in range(0, len(vals), 4)]
        out += ["\n", f"const bp_real bp_ap[{len(vals)}] = {{\n    " + ",\n    ".join(rows) + "\n};\n"]
    return "".join(out)


# --- ballplate_controller.c ---------------------------------------------------------------------

SETPOINT = """\
/* The setpoint at t: ref[6 i + j] = axis i, component j (pos, vel, acc, ang, ang_rate,
 * torque_ff) of the packed exponential sum (port of setpoints/compiled.py setpoint_eval). */
static void bp_setpoint(bp_real t, bp_real ref[12])
{
    int j, k;
    bp_real e = 1, last_sigma = 0, cw, sw, a, b;
    int have_sigma = 0;
#if BP_SP_MMAX >= 0
    int m;
    bp_real hc[BP_SP_MMAX + 1], hs[BP_SP_MMAX + 1];
    const bp_real th = bp_sp[1] * t;
    const bp_real c1 = BP_COS(th);
    const bp_real s1 = BP_SIN(th);
    hc[0] = 1;
    hs[0] = 0;
#if BP_SP_MMAX >= 1
    hc[1] = c1;
    hs[1] = s1;
#endif
    for (m = 2; m <= BP_SP_MMAX; ++m) {
        hc[m] = 2 * c1 * hc[m - 1] - hc[m - 2];
        hs[m] = 2 * c1 * hs[m - 1] - hs[m - 2];
    }
    (void)s1;
#endif
    for (j = 0; j < 12; ++j)
        ref[j] = 0;
    for (k = 0; k < BP_SP_TERMS; ++k) {
        const bp_real *term = bp_sp + 3 + 27 * k;
        const bp_real sigma = term[0];
        if (!have_sigma || sigma != last_sigma) {
            e = sigma != 0 ? BP_EXP(sigma * t) : 1;
            last_sigma = sigma;
            have_sigma = 1;
        }
#if BP_SP_MMAX >= 0
        m = (int)term[2];
        if (m >= 0) {
            cw = hc[m];
            sw = hs[m];
        } else {
            cw = hc[-m];
            sw = -hs[-m];
        }
#else
        cw = BP_COS(term[1] * t);
        sw = BP_SIN(term[1] * t);
#endif
        a = e * cw;
        b = e * sw;
        for (j = 0; j < 12; ++j)
            ref[j] += term[3 + j] * a - term[15 + j] * b;
    }
}
"""

LAW_INTEGRAL = """\
/* FSFB with integral action (control/integral.py law): cp = [K1 (5), K2 (5)]. */
static void bp_law(const bp_real z[10], const bp_real ref[12], bp_real u[2])
{
    int i;
    for (i = 0; i < 2; ++i) {
        const int o = 4 * i, k = 5 * i;
        const bp_real e_p = ref[6 * i] - z[o];
        const bp_real e_v = ref[6 * i + 1] - z[o + 1];
        u[i] = -(bp_cp[k] * z[8 + i] + bp_cp[k + 1] * e_p + bp_cp[k + 2] * e_v + bp_cp[k + 3] * z[o + 2]
                 + bp_cp[k + 4] * z[o + 3]);
    }
}
"""

LAW_FEEDFORWARD = """\
/* FSFB with feed-forward (control/feedforward.py law): cp = [K1 (5), K2 (5), feed-forward on]. */
static void bp_law(const bp_real z[10], const bp_real ref[12], bp_real u[2])
{
    int i;
    const bp_real use_ff = bp_cp[10];
    for (i = 0; i < 2; ++i) {
        const int o = 4 * i, k = 5 * i, r = 6 * i;
        const bp_real e_p = ref[r] - z[o];
        const bp_real e_v = ref[r + 1] - z[o + 1];
        const bp_real e_a = ref[r + 3] - z[o + 2];
        const bp_real e_r = ref[r + 4] - z[o + 3];
        const bp_real kv = bp_cp[k] * z[8 + i] + bp_cp[k + 1] * e_p + bp_cp[k + 2] * e_v + bp_cp[k + 3] * e_a
                           + bp_cp[k + 4] * e_r;
        const bp_real t_hat = ref[r + 5] * use_ff;
        u[i] = t_hat + kv;
    }
}
"""

LAW_SLIDING = """\
/* SISO sliding mode (control/sliding_mode.py law): cp = [plant parameters (8), axle code, lam,
 * k_BL, BL_sat, 1 if the output is the ball's global position]. */
static void bp_law(const bp_real z[10], const bp_real ref[12], bp_real u[2])
{
    int i;
    const bp_real lam = bp_cp[9], k_bl = bp_cp[10], bl_sat = bp_cp[11];
    bp_real st[5], f[2], fg[2];
{global_decl}    for (i = 0; i < 2; ++i) {
        const int o = 4 * i;
        const bp_real pos = z[o], vel = z[o + 1], ang = z[o + 2], rate = z[o + 3];
        bp_real y_out, y_rate, s, g0, gb, Pg, Pf, t_hat, ks, t_tilde;
        if (i == 0)
            bp_sliding_terms_axis1(pos, vel, ang, rate, lam, bp_cp, st);
        else
            bp_sliding_terms_axis2(pos, vel, ang, rate, lam, bp_cp, st);
{output}        s = (ref[6 * i + 1] - y_rate) + lam * (ref[6 * i] - y_out);
        if (i == 0) {
            bp_decoupled_axis1(pos, vel, ang, rate, 0, bp_cp, f);
            bp_decoupled_axis1(pos, vel, ang, rate, 1, bp_cp, fg);
        } else {
            bp_decoupled_axis2(pos, vel, ang, rate, 0, bp_cp, f);
            bp_decoupled_axis2(pos, vel, ang, rate, 1, bp_cp, fg);
        }
        g0 = fg[0] - f[0];
        gb = fg[1] - f[1];
        Pg = st[0] * g0 + st[1] * gb;
        Pf = st[0] * f[0] + st[1] * f[1];
        t_hat = -(ref[6 * i + 2] + lam * ref[6 * i + 1] + st[2] + Pf) / Pg;
        ks = k_bl * s;
        if (ks > bl_sat)
            ks = bl_sat;
        else if (ks < -bl_sat)
            ks = -bl_sat;
        t_tilde = -ks / Pg;
        u[i] = t_hat + t_tilde;
    }
}
"""

_GLOBAL_DECL = "    bp_real gl[4];\n    bp_ball_global(z, bp_cp, gl);\n"
_OUT_GLOBAL = ("        y_out = i == 0 ? gl[0] : gl[1];\n"
               "        y_rate = i == 0 ? gl[2] : gl[3];\n")
_OUT_PLATE = "        y_out = st[3];\n        y_rate = st[4];\n"

EST_NONE = """\
/* No estimator: the controller sees the measurement. */
static void bp_estimate(const bp_real y[8], bp_real xhat[8])
{
    int i;
    for (i = 0; i < 8; ++i)
        xhat[i] = y[i];
}
"""

_INIT = """\
    if (bp_s.k == 0) { /* the first measurement: measured slots as measured, the rest at rest */
        for (i = 0; i < 8; ++i) {
            bp_s.x[i] = bp_mask[i] ? y[i] : 0;
            bp_s.prev[i] = bp_s.x[i];
        }
    }
"""

NEW_FRAME = """\
/* Whether sample k is the first at or after a camera frame instant j / BP_CAMERA_RATE
 * (hardware/sensors.py new_camera_frame; in double precision whatever bp_real is). */
static int bp_new_frame(long k)
{
    if (k <= 0)
        return 1;
    return (long)floor((double)k * BP_SAMPLE_PERIOD * BP_CAMERA_RATE + 1e-9)
           > (long)floor((double)(k - 1) * BP_SAMPLE_PERIOD * BP_CAMERA_RATE + 1e-9);
}
"""

EST_FD = """\
/* Finite differences (hardware/estimators.py): positions as measured (optionally low-passed),
 * velocities by differencing successive samples (camera frames for the ball), then a
 * first-order low-pass. */
static void bp_estimate(const bp_real y[8], bp_real xhat[8])
{
    int i;
__INIT__    if (bp_s.k > 0) {
        const int new_frame = __NEW_FRAME__;
        bp_s.age += 1;
        for (i = 0; i < 8; i += 2) {
            const int camera = i == 0 || i == 4;
            bp_real dt, pos, raw;
            if (camera && !new_frame)
                continue;
            dt = camera ? BP_TS * bp_s.age : BP_TS;
            pos = bp_s.prev[i] + BP_FD_ALPHA_POS * (y[i] - bp_s.prev[i]);
            raw = (pos - bp_s.prev[i]) / dt;
            bp_s.x[i + 1] += BP_FD_ALPHA * (raw - bp_s.x[i + 1]);
            bp_s.x[i] = pos;
            bp_s.prev[i] = pos;
        }
        if (new_frame)
            bp_s.age = 0;
    }
    for (i = 0; i < 8; ++i)
        xhat[i] = bp_s.x[i];
}
"""

EST_KALMAN = """\
/* Steady-state Kalman filter (hardware/estimators.py): predict with the torques applied over
 * the last interval, update with the measured slots. */
static void bp_estimate(const bp_real y[8], bp_real xhat[8])
{
    int i, j;
__INIT__    if (bp_s.k > 0) {
        for (i = 0; i < 8; ++i) {
            bp_real acc = bp_kf_bd[2 * i] * bp_s.u_prev[0] + bp_kf_bd[2 * i + 1] * bp_s.u_prev[1];
            for (j = 0; j < 8; ++j)
                acc += bp_kf_ad[8 * i + j] * bp_s.x[j];
            bp_s.prev[i] = acc;
        }
        for (i = 0; i < 8; ++i) {
            bp_real acc = bp_s.prev[i];
            for (j = 0; j < BP_KF_NY; ++j) {
                const int s = bp_kf_idx[j];
                acc += bp_kf_k[BP_KF_NY * i + j] * (y[s] - bp_s.prev[s]);
            }
            bp_s.x[i] = acc;
        }
    }
    for (i = 0; i < 8; ++i)
        xhat[i] = bp_s.x[i];
}
"""

STEP = """\
void bp_init(void)
{
    int i, j;
    bp_s.k = 0;
    for (i = 0; i < 2; ++i) {
        bp_s.zi[i] = 0;
        bp_s.u_prev[i] = 0;
        bp_s.hold[i] = 0;
        for (j = 0; j <= BP_DELAY; ++j)
            bp_s.queue[j][i] = 0;
    }
__INIT_EST__}

void bp_step(const double measurement[BP_N_MEASUREMENT], double t, double torques[2])
{
    bp_real y[8], z[10], ref[12], u[2];
    const bp_real tr = (bp_real)t;
    int i;
    for (i = 0; i < 8; ++i)
        y[i] = (bp_real)measurement[i];
    bp_estimate(y, z);
    z[8] = bp_s.zi[0];
    z[9] = bp_s.zi[1];
    bp_setpoint(tr, ref);
    bp_law(z, ref, u);
    /* the integrals of the position errors, forward Euler over the sample period */
    bp_s.zi[0] += BP_TS * (ref[0] - z[0]);
    bp_s.zi[1] += BP_TS * (ref[6] - z[4]);
    /* the delay line: the command of sample k - BP_DELAY (zeros before) */
    {
        const long slot = bp_s.k % (BP_DELAY + 1);
        bp_s.queue[slot][0] = u[0];
        bp_s.queue[slot][1] = u[1];
        if (bp_s.k >= BP_DELAY) {
            const long out = (bp_s.k - BP_DELAY) % (BP_DELAY + 1);
            bp_s.hold[0] = bp_s.queue[out][0];
            bp_s.hold[1] = bp_s.queue[out][1];
        }
    }
    /* the actuator's saturation */
    for (i = 0; i < 2; ++i) {
        bp_real v = bp_s.hold[i];
        if (v > BP_TORQUE_MAX)
            v = BP_TORQUE_MAX;
        else if (v < -BP_TORQUE_MAX)
            v = -BP_TORQUE_MAX;
        bp_s.u_prev[i] = v;
        torques[i] = (double)v;
    }
    bp_s.k += 1;
}
"""


_SATURATION = """\
    /* the actuator's saturation */
    for (i = 0; i < 2; ++i) {
        bp_real v = bp_s.hold[i];
        if (v > BP_TORQUE_MAX)
            v = BP_TORQUE_MAX;
        else if (v < -BP_TORQUE_MAX)
            v = -BP_TORQUE_MAX;
        bp_s.u_prev[i] = v;
        torques[i] = (double)v;
    }
"""

_MOTOR_OUT = """\
    /* the torque command, not saturated (the simulation's dc_motor actuator takes it as it is),
     * and the motor voltages: the static inverse at the estimated plate rates z[3], z[7]
     * (hardware/actuators.py dc_motor_voltage), limited to +-V_max as dc_motor_torque does */
    for (i = 0; i < 2; ++i) {
        const bp_real cmd = bp_s.hold[i];
        const bp_real v_max = bp_ap[BP_AP_VMAX];
        bp_real v = bp_dc_motor_voltage(cmd, z[3 + 4 * i], bp_ap);
        if (v > v_max)
            v = v_max;
        else if (v < -v_max)
            v = -v_max;
        bp_s.u_prev[i] = cmd;
        torques[i] = (double)cmd;
        voltages[i] = (double)v;
    }
"""

_MOTOR_WRAPPER = """
void bp_step(const double measurement[BP_N_MEASUREMENT], double t, double torques[2])
{
    double voltages[2];
    bp_step_motor(measurement, t, torques, voltages);
}
"""


def _motor_step(step: str) -> str:
    """``bp_step_motor`` (torque command and motor voltages) and ``bp_step`` calling it."""
    old_sig = "void bp_step(const double measurement[BP_N_MEASUREMENT], double t, double torques[2])\n"
    new_sig = ("void bp_step_motor(const double measurement[BP_N_MEASUREMENT], double t, double torques[2],\n"
               "                   double voltages[2])\n")
    for old, new in ((old_sig, new_sig), (_SATURATION, _MOTOR_OUT)):
        if old not in step:  # pragma: no cover - guards the template
            raise AssertionError(f"bp_step template changed: {old!r}")
        step = step.replace(old, new)
    return step + _MOTOR_WRAPPER


def _motor_model(single: bool) -> str:
    """The motor's static inverse, translated from hardware/actuators.py."""
    return ("/* The DC motor's static inverse, translated from hardware/actuators.py (dc_motor_voltage). */\n"
            + translate(A.dc_motor_voltage, "bp_dc_motor_voltage", {"torque": "scalar", "rate": "scalar", "ap": "in"},
                        single) + "\n")


def state_fields(plan: Plan) -> list[tuple[str, str, int, str]]:
    """(C type, name, element count, what) of the controller's static state, in order."""
    f = [("long", "k", 1, "samples since bp_init"),
         ("bp_real", "zi", 2, "integrals of the position errors [m s]"),
         ("bp_real", "u_prev", 2, "torques applied over the last interval [N m]"),
         ("bp_real", "hold", 2, "command leaving the delay line [N m]"),
         ("bp_real", "queue", 2 * (plan.delay + 1), "delay line [N m]")]
    if plan.estimator != "none":
        f += [("bp_real", "x", 8, "state estimate"),
              ("bp_real", "prev", 8, "previous positions (finite differences) / prediction (Kalman)")]
    if plan.estimator == "finite_difference":
        f.append(("bp_real", "age", 1, "samples since the last camera frame"))
    return f + corbit.state_fields(plan)


def state_size(plan: Plan) -> int:
    """Doubles of ``bp_get_state`` / ``bp_set_state``."""
    return sum(n for _, _, n, _ in state_fields(plan))


def _state_io(plan: Plan) -> str:
    get, put = [], []
    for _, name, n, _ in state_fields(plan):
        if name == "k":
            get.append("    state[n++] = (double)bp_s.k;")
            put.append("    bp_s.k = (long)state[n++];")
        elif name == "age":
            get.append("    state[n++] = (double)bp_s.age;")
            put.append("    bp_s.age = (bp_real)state[n++];")
        elif name == "queue":
            get.append("    for (j = 0; j <= BP_DELAY; ++j)\n        for (i = 0; i < 2; ++i)\n"
                       "            state[n++] = (double)bp_s.queue[j][i];")
            put.append("    for (j = 0; j <= BP_DELAY; ++j)\n        for (i = 0; i < 2; ++i)\n"
                       "            bp_s.queue[j][i] = (bp_real)state[n++];")
        else:
            get.append(f"    for (i = 0; i < {n}; ++i)\n        state[n++] = (double)bp_s.{name}[i];")
            put.append(f"    for (i = 0; i < {n}; ++i)\n        bp_s.{name}[i] = (bp_real)state[n++];")
    head = "    int i, j, n = 0;\n"
    tail = "    (void)n;\n"
    return ("void bp_get_state(double state[BP_N_STATE])\n{\n" + head + "\n".join(get) + "\n" + tail + "}\n\n"
            "void bp_set_state(const double state[BP_N_STATE])\n{\n" + head + "\n".join(put) + "\n" + tail + "}\n")


def controller_c(plan: Plan, precision: str, source: str) -> str:
    single = precision == "f32"
    parts = [f"/* ballplate_controller.c - the exported controller (generated by `ballplate export`\n"
             f" * from {source}). Each function ports the compiled loop's code named beside it. */\n",
             "#include <math.h>\n\n", '#include "ballplate_controller.h"\n', '#include "ballplate_params.h"\n\n']
    members = []
    for ctype, name, n, what in state_fields(plan):
        dims = f"[{n}]" if name not in ("k", "age") else ""
        if name == "queue":
            dims = "[BP_DELAY + 1][2]"
        members.append(f"    {ctype} {name}{dims}; /* {what} */")
    parts.append("/* The controller's state (static: no allocation). */\nstatic struct {\n" + "\n".join(members)
                 + "\n} bp_s;\n\n")
    if plan.estimator != "none":
        mask = ", ".join("1" if m else "0" for m in plan.mask)
        parts.append(f"/* Measured slots of the measurement vector. */\nstatic const unsigned char bp_mask[8] = {{{mask}}};\n\n")
    if plan.uses_setpoint:
        parts.append(SETPOINT + "\n")
    if not plan.uses_setpoint:
        parts.append(corbit.law_c(plan, single))
    elif plan.law == "sliding_mode":
        parts.append(_sliding_model(plan, single))
        glob = plan.cp[12] > 0.5
        parts.append(LAW_SLIDING.replace("{global_decl}", _GLOBAL_DECL if glob else "")
                     .replace("{output}", _OUT_GLOBAL if glob else _OUT_PLATE))
    else:
        parts.append(LAW_INTEGRAL if plan.law == "integral" else LAW_FEEDFORWARD)
    parts.append("\n")
    if plan.dc_motor:
        parts.append(_motor_model(single))
    camera = plan.estimator != "none" and plan.camera_rate > 0
    if camera and plan.estimator == "finite_difference":
        parts.append(NEW_FRAME + "\n")
    if plan.estimator == "none":
        parts.append(EST_NONE)
        init_est = ""
    else:
        body = EST_FD if plan.estimator == "finite_difference" else EST_KALMAN
        body = body.replace("__INIT__", _INIT).replace("__NEW_FRAME__", "bp_new_frame(bp_s.k)" if camera else "1")
        parts.append(body)
        init_est = ("    for (i = 0; i < 8; ++i) {\n        bp_s.x[i] = 0;\n        bp_s.prev[i] = 0;\n    }\n"
                    + ("    bp_s.age = 0;\n" if plan.estimator == "finite_difference" else ""))
    step = STEP.replace("__INIT_EST__", init_est)
    if not plan.uses_setpoint:
        step = _orbit_step(step)
    if plan.dc_motor:
        step = _motor_step(step)
    parts.append("\n" + step)
    parts.append("\n" + _state_io(plan))
    return "".join(parts)


def _orbit_step(step: str) -> str:
    """``bp_step`` for an orbit law: no setpoint; the law gives the integral states' rates."""
    for old, new in (("bp_real y[8], z[10], ref[12], u[2];", "bp_real y[8], z[10], dz[2], u[2];"),
                     ("    bp_setpoint(tr, ref);\n    bp_law(z, ref, u);\n", "    bp_law(tr, z, u, dz);\n"),
                     ("/* the integrals of the position errors, forward Euler over the sample period */",
                      "/* the law's integral states, forward Euler over the sample period */"),
                     ("bp_s.zi[0] += BP_TS * (ref[0] - z[0]);", "bp_s.zi[0] += BP_TS * dz[0];"),
                     ("bp_s.zi[1] += BP_TS * (ref[6] - z[4]);", "bp_s.zi[1] += BP_TS * dz[1];")):
        if old not in step:  # pragma: no cover - guards the template
            raise AssertionError(f"bp_step template changed: {old!r}")
        step = step.replace(old, new)
    return step


def _sliding_model(plan: Plan, single: bool) -> str:
    """The model functions the sliding-mode law calls, translated from their Python source."""
    terms = {n: "scalar" for n in _SCALARS} | {"p": "in", "out": "out"}
    dec = {n: "scalar" for n in ("x", "xd", "b", "bd", "T")} | {"p": "in", "out": "out"}
    dec2 = {n: "scalar" for n in ("y", "yd", "c", "cd", "T")} | {"p": "in", "out": "out"}
    out = ["/* The plant terms the sliding-mode law uses, translated from model/_generated/plant_code.py\n"
           " * (sliding_terms_axis*, ball_global_*) and model/plant.py (decoupled_axis*). */\n"]
    out.append(translate(gen.sliding_terms_axis1, "bp_sliding_terms_axis1", terms, single) + "\n")
    out.append(translate(gen.sliding_terms_axis2, "bp_sliding_terms_axis2", terms, single) + "\n")
    out.append(translate(plant.decoupled_axis1, "bp_decoupled_axis1", dec, single) + "\n")
    out.append(translate(plant.decoupled_axis2, "bp_decoupled_axis2", dec2, single) + "\n")
    if plan.cp[12] > 0.5:
        fn = gen.ball_global_beta_outer if int(plan.cp[8]) == 0 else gen.ball_global_gamma_outer
        out.append(translate(fn, "bp_ball_global", {"s": "in", "p": "in", "out": "out"}, single) + "\n")
    return "".join(out)


def sources(plan: Plan, precision: str, source: str) -> dict[str, str]:
    """File name -> text of the controller's C sources."""
    return {
        "ballplate_controller.h": header(plan, precision, source),
        "ballplate_controller.c": controller_c(plan, precision, source),
        "ballplate_params.h": params_h(plan, precision, source),
        "ballplate_params.c": params_c(plan, precision, source),
    }


def memory(plan: Plan, precision: str) -> dict[str, int]:
    """Bytes of the constant tables, the static state and the stack of one bp_step call on a
    32-bit target (``long`` = 4 bytes, no padding beyond the members' alignment). The orbit
    laws add their tables' parts (``orbit_table``, ``transition_table``, ``qp_tables``, all in
    ``tables``) and orbit_mpc its static ``scratch``."""
    r = real_size(precision)
    tables = (plan.cp.size + (plan.sp.size if plan.uses_setpoint else 0)) * r
    if plan.estimator != "none":
        tables += 8  # bp_mask
    if plan.estimator == "kalman":
        tables += (64 + 16 + plan.K.size) * r + len(plan.meas_idx)
    tables += plan.ap.size * r  # dc_motor: the actuator vector
    n_real = sum(n for ctype, _, n, _ in state_fields(plan) if ctype == "bp_real")
    state = TARGET_LONG + n_real * r
    if r == 8 and TARGET_LONG % 8:
        state += 8 - TARGET_LONG % 8  # the doubles after k are 8-byte aligned
    if plan.uses_setpoint:
        harm = 2 * (plan.sp_mmax + 1) if plan.sp_mmax >= 0 else 0
        stack = (8 + 10 + 12 + 2 + harm) * r
    else:
        stack = (8 + 10 + 2 + 2 + corbit.stack_reals(plan)) * r
    if plan.law == "sliding_mode":
        stack += (5 + 2 + 2 + (4 if plan.cp[12] > 0.5 else 0)) * r
    out = {"tables": int(tables), "state": int(state), "stack": int(stack)}
    if not plan.uses_setpoint:
        o = plan.orbit
        out["orbit_table"] = (o["o_tr"] - o["o_orb"]) * r
        out["transition_table"] = o["n_tr"] * r
        if plan.law == "orbit_mpc":
            out["qp_tables"] = (plan.cp.size - o["o_hq"]) * r
            out["scratch"] = corbit.scratch_bytes(plan, r)
    return out
