"""The C99 of the orbit laws: ``optimal_tracking`` and ``orbit_mpc``, ports of their compiled code.

Both track the periodic orbit (and the planned transition onto it) that the design stored in
``cp``, not the packed setpoint. The export writes that ``cp`` as the constant table ``bp_cp``
and the C code reads it at the same offsets the compiled law does (taken from ``cp``'s head by
:func:`ballplate_cli.export.plan.orbit_layout`), so nothing is re-derived or re-solved:

* the orbit lookup: ``control/optimal_tracking/table.py`` (``reference_at``,
  ``interpolate_rows``), ``transition.py`` (``transition_at``) and ``reference_loop.py``
  (``reference_signal``, ``blended_reference``);
* ``optimal_tracking``: ``control/optimal_tracking/controller.py`` (``law``, ``state_rate``):
  T = u_ref(t) + K [int e_p, e], the integral of the error to the stored reference;
* ``orbit_mpc``: ``control/orbit_mpc/controller.py`` (``command``, ``_held_torque``,
  ``_predict``) and ``qp.py`` (``box_qp``, ``_cholesky_solve``): the per-phase tables H, G and
  Kv of ``cp``, the same iteration cap and warm start. The warm start, the torques in flight
  and the counters, which the compiled law keeps in the writable tail of its ``cp``, are the C
  code's static state; its scratch is a static work area. The delay prediction integrates the
  coupled model: its mass matrix and forcing are translated into C from the code generated from
  the symbolic derivation (``model/_generated/plant_code.py``), the 4 x 4 solve is
  ``model/plant.py``'s ``solve4_inplace``.

Every expression keeps the compiled code's association, so in double precision the torques are
the loop's to rounding.
"""

from __future__ import annotations

import re

from ballplate_cli.export.plan import Plan
from ballplate_cli.export.pyc import translate
from ballplate_cli.model._generated import plant_code as gen

_FLOAT = re.compile(r"(?<![\w.])(\d+\.\d+(?:e[-+]?\d+)?)(?![\w.])")


def _reals(text: str, single: bool) -> str:
    """The template's floating literals as ``bp_real`` ones (an ``f`` suffix in single)."""
    return _FLOAT.sub(lambda m: m.group(1) + "f", text) if single else text


# --- the workspace of orbit_mpc's cp, which the C code keeps as its state -----------------------

def mpc_workspace_parts(plan: Plan) -> dict[str, tuple[int, int]]:
    """Name -> (offset in the workspace ``cp[o_ws:]``, count) of what the compiled law carries
    from one call to the next (``orbit_mpc.controller.command``'s layout): the previous phase
    and its validity, the counters, the warm start v and its active set, the torques in flight."""
    from ballplate_cli.control.orbit_mpc import controller as mpc

    n = 2 * plan.orbit["N"]
    # v, act, L (n^2), idx, b, cand, lo, hi, g, vu (n each), xr, xp, k1..k4, tmp (8 each), ur (2)
    o_inflight = mpc._W_V + 9 * n + n * n + 7 * 8 + 2
    parts = {"mpc_phase": (mpc._W_KPREV, 2), "mpc_stats": (mpc._W_SOLVES, 5),
             "mpc_v": (mpc._W_V, n), "mpc_act": (mpc._W_V + n, n)}
    if plan.orbit["delay"] > 0:
        parts["mpc_inflight"] = (o_inflight, 2 * plan.orbit["delay"])
    return parts


def state_fields(plan: Plan) -> list[tuple[str, str, int, str]]:
    """The orbit law's own static state (after the common fields of csource.state_fields)."""
    if plan.law != "orbit_mpc":
        return []
    what = {"mpc_phase": "phase of the last QP and 1 once there is one (warm start)",
            "mpc_stats": "counters: calls, active-set iterations, most in one call, cap hits, "
                         "constrained calls",
            "mpc_v": "last QP solution (warm start) [N m]",
            "mpc_act": "its active set (-1 lower, +1 upper bound, 0 free)",
            "mpc_inflight": "torques in flight (the delay prediction's) [N m]"}
    return [("bp_real", name, n, what[name]) for name, (_, n) in mpc_workspace_parts(plan).items()]


# --- the orbit lookup ------------------------------------------------------------------------

REFERENCE = """\
/* Between the table rows at offsets a (in src_a) and b (in src_b), at the fraction s of an
 * interval of h [s]: cubic Hermite positions, their derivative as rates, linear torques
 * (control/optimal_tracking/table.py interpolate_rows). */
static void bp_interpolate_rows(const bp_real *src_a, long a, const bp_real *src_b, long b, bp_real s,
                                bp_real h, bp_real out_x[8], bp_real out_u[2])
{
    int j;
    const bp_real s2 = s * s;
    const bp_real s3 = s * s2;
    const bp_real h00 = 2 * s3 - 3 * s2 + 1;
    const bp_real h10 = s3 - 2 * s2 + s;
    const bp_real h01 = -2 * s3 + 3 * s2;
    const bp_real h11 = s3 - s2;
    const bp_real d00 = (6 * s2 - 6 * s) / h;
    const bp_real d10 = 3 * s2 - 4 * s + 1;
    const bp_real d01 = (-6 * s2 + 6 * s) / h;
    const bp_real d11 = 3 * s2 - 2 * s;
    for (j = 0; j < 8; j += 2) {
        const bp_real p0 = src_a[a + 1 + j];
        const bp_real v0 = src_a[a + 2 + j];
        const bp_real p1 = src_b[b + 1 + j];
        const bp_real v1 = src_b[b + 2 + j];
        out_x[j] = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1;
        out_x[j + 1] = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1;
    }
    for (j = 0; j < 2; ++j)
        out_u[j] = (1 - s) * src_a[a + 9 + j] + s * src_b[b + 9 + j];
}

/* The periodic orbit at t (table.py reference_at): table [N, T_r, N rows of t, s (8), u (2)]. */
static void bp_orbit_at(bp_real t, bp_real out_x[8], bp_real out_u[2])
{
    const bp_real *tab = bp_cp + BP_ORB_O;
    const long n = (long)tab[0];
    const bp_real period = tab[1];
    const bp_real h = period / n;
    const bp_real tau = t - period * BP_FLOOR(t / period);
    long k = (long)(tau / h), k1;
    bp_real s;
    if (k >= n)
        k = n - 1;
    s = (tau - k * h) / h;
    k1 = k + 1 < n ? k + 1 : 0;
    bp_interpolate_rows(tab, 2 + 11 * k, tab, 2 + 11 * k1, s, h, out_x, out_u);
}
#if BP_TR_N > 0

/* The planned transition for 0 <= t < its length, then the orbit (transition.py transition_at). */
static void bp_reference(bp_real t, bp_real out_x[8], bp_real out_u[2])
{
    const bp_real *tr = bp_cp + BP_TR_O;
    const long n = (long)tr[0];
    const bp_real period = tr[1];
    bp_real h, s;
    long k;
    if (t >= period || t < 0) {
        bp_orbit_at(t, out_x, out_u);
        return;
    }
    h = period / n;
    k = (long)(t / h);
    if (k >= n)
        k = n - 1;
    s = (t - k * h) / h;
    if (k + 1 < n)
        bp_interpolate_rows(tr, 2 + 11 * k, tr, 2 + 11 * (k + 1), s, h, out_x, out_u);
    else
        bp_interpolate_rows(tr, 2 + 11 * k, bp_cp + BP_ORB_O, 2, s, h, out_x, out_u);
}
#else

/* The orbit blended from the initial state like (3.3) (reference_loop.py blended_reference). */
static void bp_reference(bp_real t, bp_real out_x[8], bp_real out_u[2])
{
    int j;
    const bp_real tau = bp_cp[BP_TAU_I];
    bp_orbit_at(t, out_x, out_u);
    if (tau > 0.0) {
        const bp_real w = BP_EXP(-t / tau);
        for (j = 0; j < 8; ++j)
            out_x[j] = out_x[j] * (1.0 - w) + bp_cp[BP_X0_O + j] * w;
        for (j = 0; j < 2; ++j)
            out_u[j] = out_u[j] * (1.0 - w);
    }
}
#endif
"""

LAW_OPTIMAL = """\
/* Stored optimal reference plus LQR feedback (control/optimal_tracking/controller.py law,
 * state_rate): u = u_ref(t) + K_i [int e_p, e], dz = the position errors to the reference. */
static void bp_law(bp_real t, const bp_real z[10], bp_real u[2], bp_real dz[2])
{
    int i, j;
    bp_real xr[8], ur[2];
    bp_reference(t, xr, ur);
    for (i = 0; i < 2; ++i) {
        const int k = BP_K_O + 5 * i;
        bp_real v = bp_cp[k] * z[8 + i];
        for (j = 0; j < 4; ++j)
            v += bp_cp[k + 1 + j] * (xr[4 * i + j] - z[4 * i + j]);
        u[i] = ur[i] + v;
    }
    dz[0] = xr[0] - z[0];
    dz[1] = xr[4] - z[4];
}
"""

# --- orbit_mpc -------------------------------------------------------------------------------

PLANT = """\
/* Solve the 4x4 system A a = b by Gaussian elimination with partial pivoting, A and b destroyed
 * (model/plant.py solve4_inplace). */
static void bp_solve4(bp_real A[16], bp_real b[4], bp_real out[4])
{
    int i, j, k, piv;
    bp_real big, tmp, f, acc;
    for (k = 0; k < 4; ++k) {
        piv = k;
        big = BP_FABS(A[4 * k + k]);
        for (i = k + 1; i < 4; ++i)
            if (BP_FABS(A[4 * i + k]) > big) {
                big = BP_FABS(A[4 * i + k]);
                piv = i;
            }
        if (piv != k) {
            for (j = 0; j < 4; ++j) {
                tmp = A[4 * k + j];
                A[4 * k + j] = A[4 * piv + j];
                A[4 * piv + j] = tmp;
            }
            tmp = b[k];
            b[k] = b[piv];
            b[piv] = tmp;
        }
        for (i = k + 1; i < 4; ++i) {
            f = A[4 * i + k] / A[4 * k + k];
            for (j = k; j < 4; ++j)
                A[4 * i + j] -= f * A[4 * k + j];
            b[i] -= f * b[k];
        }
    }
    for (i = 3; i >= 0; --i) {
        acc = b[i];
        for (j = i + 1; j < 4; ++j)
            acc -= A[4 * i + j] * out[j];
        out[i] = acc / A[4 * i + i];
    }
}

/* The coupled nonlinear model (1.1), ds/dt (model/plant.py coupled_rhs_ws). */
static void bp_coupled_rhs(const bp_real s[8], const bp_real u[2], const bp_real *p, bp_real out[8])
{
    bp_real M[16], F[4], acc[4];
    bp_mass_forcing(s, u, p, M, F);
    bp_solve4(M, F, acc);
    out[0] = s[1];
    out[1] = acc[0];
    out[2] = s[3];
    out[3] = acc[1];
    out[4] = s[5];
    out[5] = acc[2];
    out[6] = s[7];
    out[7] = acc[3];
}

/* xp = the design model's state BP_MPC_DELAY samples after t from z under the torques in
 * flight (RK4, two steps per sample); returns that time (orbit_mpc/controller.py _predict). */
static bp_real bp_predict(bp_real t, const bp_real z[10], bp_real xp[8])
{
    const bp_real *p = bp_cp + BP_MPC_O_PP;
    const bp_real ts = bp_cp[BP_MPC_TS_I];
    const bp_real hs = 0.5 * ts;
    bp_real k1[8], k2[8], k3[8], k4[8], tmp[8];
    int m, r, j;
    for (j = 0; j < 8; ++j)
        xp[j] = z[j];
    for (m = 0; m < BP_MPC_DELAY; ++m) {
        const bp_real *u = bp_s.mpc_inflight + 2 * m;
        for (r = 0; r < 2; ++r) {
            bp_coupled_rhs(xp, u, p, k1);
            for (j = 0; j < 8; ++j)
                tmp[j] = xp[j] + 0.5 * hs * k1[j];
            bp_coupled_rhs(tmp, u, p, k2);
            for (j = 0; j < 8; ++j)
                tmp[j] = xp[j] + 0.5 * hs * k2[j];
            bp_coupled_rhs(tmp, u, p, k3);
            for (j = 0; j < 8; ++j)
                tmp[j] = xp[j] + hs * k3[j];
            bp_coupled_rhs(tmp, u, p, k4);
            for (j = 0; j < 8; ++j)
                xp[j] += hs / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
    }
    return t + BP_MPC_DELAY * ts;
}
"""

MPC = """\
/* The MPC's scratch (static, not on the stack): Cholesky factor, free set, right-hand side,
 * candidate, bounds, linear term, unconstrained solution (orbit_mpc/controller.py command). */
static struct {
    bp_real L[BP_MPC_NV * BP_MPC_NV];
    int idx[BP_MPC_NV];
    bp_real b[BP_MPC_NV], cand[BP_MPC_NV], lo[BP_MPC_NV], hi[BP_MPC_NV], g[BP_MPC_NV], vu[BP_MPC_NV];
} bp_w;

/* ur = the mean of the reference torque over [t, t + span], Simpson's rule
 * (orbit_mpc/controller.py _held_torque). */
static void bp_held_torque(bp_real t, bp_real span, bp_real xr[8], bp_real ur[2])
{
    bp_real tmp[2], a0, a1, b0, b1;
    bp_reference(t, xr, tmp);
    a0 = tmp[0];
    a1 = tmp[1];
    bp_reference(t + 0.5 * span, xr, tmp);
    b0 = tmp[0];
    b1 = tmp[1];
    bp_reference(t + span, xr, tmp);
    ur[0] = (a0 + 4.0 * b0 + tmp[0]) / 6.0;
    ur[1] = (a1 + 4.0 * b1 + tmp[1]) / 6.0;
}

/* Solve H[idx, idx] x = b (first nf entries) by Cholesky into L; 0 when not positive definite
 * (orbit_mpc/qp.py _cholesky_solve). */
static int bp_cholesky_solve(const bp_real *H, int nf, bp_real *x)
{
    int i, j, m;
    bp_real s;
    bp_real *L = bp_w.L;
    for (i = 0; i < nf; ++i) {
        const int ii = bp_w.idx[i];
        for (j = 0; j <= i; ++j) {
            const int jj = bp_w.idx[j];
            s = H[BP_MPC_NV * ii + jj];
            for (m = 0; m < j; ++m)
                s -= L[i * nf + m] * L[j * nf + m];
            if (i == j) {
                if (s <= 0.0)
                    return 0;
                L[i * nf + i] = BP_SQRT(s);
            } else {
                L[i * nf + j] = s / L[j * nf + j];
            }
        }
    }
    for (i = 0; i < nf; ++i) {
        s = bp_w.b[i];
        for (m = 0; m < i; ++m)
            s -= L[i * nf + m] * x[m];
        x[i] = s / L[i * nf + i];
    }
    for (i = nf - 1; i >= 0; --i) {
        s = x[i];
        for (m = i + 1; m < nf; ++m)
            s -= L[m * nf + i] * x[m];
        x[i] = s / L[i * nf + i];
    }
    return 1;
}

/* min 1/2 v' H v + g' v subject to lo <= v <= hi, primal active set, warm-started from v and
 * act, at most BP_MPC_MAX_ITER iterations; returns the iterations, minus the cap when it was
 * reached (orbit_mpc/qp.py box_qp). */
static int bp_box_qp(const bp_real *H, bp_real *v, bp_real *act)
{
    const bp_real *g = bp_w.g, *lo = bp_w.lo, *hi = bp_w.hi;
    bp_real *cand = bp_w.cand;
    bp_real scale = 0, tol, s, alpha, side, d, r, worst, gr, viol;
    int i, j, a, it, nf, block, release;
    for (i = 0; i < BP_MPC_NV; ++i) {
        if (act[i] < 0.0)
            v[i] = lo[i];
        else if (act[i] > 0.0)
            v[i] = hi[i];
        else {
            if (v[i] <= lo[i])
                v[i] = lo[i];
            else if (v[i] >= hi[i])
                v[i] = hi[i];
        }
        if (BP_FABS(g[i]) > scale)
            scale = BP_FABS(g[i]);
    }
    tol = 1.0e-11 * (1.0 + scale);
    for (it = 0; it < BP_MPC_MAX_ITER; ++it) {
        nf = 0;
        for (i = 0; i < BP_MPC_NV; ++i)
            if (act[i] == 0.0)
                bp_w.idx[nf++] = i;
        if (nf > 0) {
            for (a = 0; a < nf; ++a) {
                i = bp_w.idx[a];
                s = -g[i];
                for (j = 0; j < BP_MPC_NV; ++j)
                    if (act[j] != 0.0)
                        s -= H[BP_MPC_NV * i + j] * v[j];
                bp_w.b[a] = s;
            }
            if (!bp_cholesky_solve(H, nf, cand))
                return -BP_MPC_MAX_ITER;
            alpha = 1.0;
            block = -1;
            side = 0.0;
            for (a = 0; a < nf; ++a) {
                i = bp_w.idx[a];
                d = cand[a] - v[i];
                if (cand[a] < lo[i] && d < 0.0) {
                    r = (lo[i] - v[i]) / d;
                    if (r < alpha) {
                        alpha = r;
                        block = i;
                        side = -1.0;
                    }
                } else if (cand[a] > hi[i] && d > 0.0) {
                    r = (hi[i] - v[i]) / d;
                    if (r < alpha) {
                        alpha = r;
                        block = i;
                        side = 1.0;
                    }
                }
            }
            if (alpha < 0.0)
                alpha = 0.0;
            for (a = 0; a < nf; ++a) {
                i = bp_w.idx[a];
                v[i] += alpha * (cand[a] - v[i]);
            }
            if (block >= 0) {
                act[block] = side;
                v[block] = side < 0.0 ? lo[block] : hi[block];
                continue;
            }
        }
        /* a full step: check the multipliers of the active bounds */
        worst = 0.0;
        release = -1;
        for (i = 0; i < BP_MPC_NV; ++i) {
            if (act[i] == 0.0)
                continue;
            gr = g[i];
            for (j = 0; j < BP_MPC_NV; ++j)
                gr += H[BP_MPC_NV * i + j] * v[j];
            viol = act[i] < 0.0 ? -gr : gr;
            if (viol > tol && viol > worst) {
                worst = viol;
                release = i;
            }
        }
        if (release < 0)
            return it + 1;
        act[release] = 0.0;
    }
    return -BP_MPC_MAX_ITER;
}

/* The MPC command (orbit_mpc/controller.py command): dx_0 = x_hat - x_ref(t'), the box QP of
 * phase k = round(t' / h) mod M, u = u_ref + dV_0, with t' = t + delay (the state predicted
 * there under the torques in flight). No controller states: dz = 0. */
static void bp_law(bp_real t, const bp_real z[10], bp_real u[2], bp_real dz[2])
{
    const bp_real h = bp_cp[BP_MPC_H_I], tmax = bp_cp[BP_MPC_TMAX_I], ts = bp_cp[BP_MPC_TS_I];
    bp_real *v = bp_s.mpc_v, *act = bp_s.mpc_act, *W = bp_s.mpc_stats;
    bp_real te, xp[8], xr[8], ur[2], tmp[2], sg, sk, c;
    const bp_real *Hk, *Gk, *Kk;
    long k, shift;
    int a, i, j, inside = 1, iters = 0;
#if BP_MPC_DELAY > 0
    if (t < 0.5 * ts) /* the first sample of a run: nothing in flight yet */
        for (j = 0; j < 2 * BP_MPC_DELAY; ++j)
            bp_s.mpc_inflight[j] = 0;
#if BP_MPC_PREDICT
    te = bp_predict(t, z, xp);
#else
    te = t + BP_MPC_DELAY * ts;
    for (j = 0; j < 8; ++j)
        xp[j] = z[j];
#endif
#else
    te = t;
    for (j = 0; j < 8; ++j)
        xp[j] = z[j];
#endif
    /* bounds from the reference torque's mean over each held move: ts for the first, h after */
    for (j = BP_MPC_N - 1; j >= 0; --j) {
        const bp_real t_a = j == 0 ? te : te + j * h;
        const bp_real span = j == 0 ? ts : h;
        bp_held_torque(t_a, span, xr, ur);
        for (i = 0; i < 2; ++i) {
            bp_w.lo[2 * j + i] = -tmax - ur[i];
            bp_w.hi[2 * j + i] = tmax - ur[i];
        }
    }
    bp_reference(te, xr, tmp);
    for (j = 0; j < 8; ++j)
        xp[j] -= xr[j]; /* dx_0; ur is the reference torque of the first move */
    k = (long)BP_FLOOR(te / h + 0.5) % BP_MPC_M;
    Hk = bp_cp + BP_MPC_O_H + k * BP_MPC_NV * BP_MPC_NV;
    Gk = bp_cp + BP_MPC_O_G + k * BP_MPC_NV * 8;
    Kk = bp_cp + BP_MPC_O_KV + k * BP_MPC_NV * 8;
    for (a = 0; a < BP_MPC_NV; ++a) {
        sg = 0.0;
        sk = 0.0;
        for (j = 0; j < 8; ++j) {
            sg += Gk[8 * a + j] * xp[j];
            sk += Kk[8 * a + j] * xp[j];
        }
        bp_w.g[a] = sg;
        bp_w.vu[a] = sk;
        if (sk < bp_w.lo[a] || sk > bp_w.hi[a])
            inside = 0;
    }
    if (inside) {
        for (a = 0; a < BP_MPC_NV; ++a) {
            v[a] = bp_w.vu[a];
            act[a] = 0.0;
        }
    } else {
        if (bp_s.mpc_phase[1] > 0.0)
            shift = ((k - (long)bp_s.mpc_phase[0]) % BP_MPC_M + BP_MPC_M) % BP_MPC_M;
        else
            shift = BP_MPC_N;
        if (shift >= BP_MPC_N) {
            for (a = 0; a < BP_MPC_NV; ++a) {
                v[a] = 0.0;
                act[a] = 0.0;
            }
        } else if (shift > 0) {
            for (a = 0; a < BP_MPC_NV - 2 * shift; ++a) {
                v[a] = v[a + 2 * shift];
                act[a] = act[a + 2 * shift];
            }
            for (a = BP_MPC_NV - 2 * shift; a < BP_MPC_NV; ++a) {
                v[a] = 0.0;
                act[a] = 0.0;
            }
        }
        iters = bp_box_qp(Hk, v, act);
        W[4] += 1.0;
        if (iters < 0)
            W[3] += 1.0;
    }
    bp_s.mpc_phase[0] = k;
    bp_s.mpc_phase[1] = 1.0;
    W[0] += 1.0;
    W[1] += iters < 0 ? -iters : iters;
    if ((iters < 0 ? -iters : iters) > W[2])
        W[2] = iters < 0 ? -iters : iters;
    for (i = 0; i < 2; ++i) {
        c = ur[i] + v[i];
        if (c > tmax)
            c = tmax;
        else if (c < -tmax)
            c = -tmax;
        u[i] = c;
    }
#if BP_MPC_DELAY > 0
    for (j = 0; j < 2 * (BP_MPC_DELAY - 1); ++j)
        bp_s.mpc_inflight[j] = bp_s.mpc_inflight[j + 2];
    bp_s.mpc_inflight[2 * (BP_MPC_DELAY - 1)] = u[0];
    bp_s.mpc_inflight[2 * (BP_MPC_DELAY - 1) + 1] = u[1];
#endif
    dz[0] = 0;
    dz[1] = 0;
}
"""


def params_h(plan: Plan) -> str:
    """The orbit law's sizes and offsets in ``bp_cp`` (from its head, as the compiled law reads them)."""
    o = plan.orbit
    lines = ["\n/* Offsets in bp_cp (read from its head): the orbit table, the planned transition (length\n"
             " * 0: none, the orbit blended from the initial state with time constant bp_cp[BP_TAU_I]). */",
             f"#define BP_ORB_O {o['o_orb']}", f"#define BP_TR_O {o['o_tr']}", f"#define BP_TR_N {o['n_tr']}",
             f"#define BP_TAU_I {o['i_tau']}", f"#define BP_X0_O {o['o_x0']}"]
    if plan.law == "optimal_tracking":
        lines += ["/* The LQR rows K1 (5), K2 (5). */", f"#define BP_K_O {o['o_k']}"]
    else:
        lines += ["/* The MPC: phases, horizon, QP size 2N, its iteration cap, the delay it predicts over\n"
                  " * (1: with the coupled model), offsets of the plant parameters and of the per-phase H\n"
                  " * (M x 2N x 2N), G and Kv (M x 2N x 8), row-major; positions of h, T_max, t_s. */",
                  f"#define BP_MPC_M {o['M']}", f"#define BP_MPC_N {o['N']}", f"#define BP_MPC_NV {2 * o['N']}",
                  f"#define BP_MPC_MAX_ITER {o['max_iter']}", f"#define BP_MPC_DELAY {o['delay']}",
                  f"#define BP_MPC_PREDICT {1 if o['predict'] else 0}",
                  f"#define BP_MPC_O_PP {o['o_pp']}", f"#define BP_MPC_O_H {o['o_hq']}",
                  f"#define BP_MPC_O_G {o['o_g']}", f"#define BP_MPC_O_KV {o['o_kv']}",
                  f"#define BP_MPC_H_I {o['i_h']}", f"#define BP_MPC_TMAX_I {o['i_tmax']}",
                  f"#define BP_MPC_TS_I {o['i_ts']}"]
    return "\n".join(lines) + "\n"


def law_c(plan: Plan, single: bool) -> str:
    """The C of the orbit law: the orbit lookup, then the law (and what it calls)."""
    parts = [_reals(REFERENCE, single), "\n"]
    if plan.law == "optimal_tracking":
        parts.append(_reals(LAW_OPTIMAL, single))
        return "".join(parts)
    if plan.orbit["predict"]:
        fn = gen.coupled_mass_forcing_beta_outer if plan.orbit["axle"] == 0 else gen.coupled_mass_forcing_gamma_outer
        parts.append("/* The coupled model's mass matrix and forcing M(q) q_dd = F(q, q_dot, u), translated from\n"
                     f" * model/_generated/plant_code.py ({fn.__name__}, generated from the symbolic derivation). */\n")
        parts.append(translate(fn, "bp_mass_forcing", {"s": "in", "u": "in", "p": "in", "M": "out:4", "F": "out"},
                               single) + "\n")
        parts.append(_reals(PLANT, single) + "\n")
    parts.append(_reals(MPC, single))
    return "".join(parts)


def scratch_bytes(plan: Plan, real: int) -> int:
    """Bytes of orbit_mpc's static scratch ``bp_w`` (4-byte int)."""
    if plan.law != "orbit_mpc":
        return 0
    n = 2 * plan.orbit["N"]
    return n * n * real + n * 4 + 6 * n * real


def stack_reals(plan: Plan) -> int:
    """Reals on the stack of the law's deepest call chain (about)."""
    if plan.law == "optimal_tracking":
        return 8 + 2 + 2 + 8 + 2 + 16  # xr, ur, dz; the lookup's locals
    reals = 8 + 8 + 2 + 2 + 2 + 8 + 8 + 16
    if plan.orbit["predict"]:
        reals += 5 * 8 + 16 + 4 + 4 + 8 + 80  # RK4 stages; M, F, acc; the generated code's temporaries
    return reals
