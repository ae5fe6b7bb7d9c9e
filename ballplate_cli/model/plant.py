"""Numeric plant models: coupled nonlinear (1.1)/(1.4), decoupled nonlinear (1.15)-(1.16), linear (1.19).

Every right-hand side takes the state ``s`` in the order (1.2)
``[x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot]``, the input ``u = [T_beta, T_gamma]``
(1.3) in N m, and the parameter vector ``p = PlantParameters.vector()``, and writes ``ds/dt``
into ``out``. They are numba-compiled (``cache=True``: the compile cost is paid once per machine
and kept in ``__pycache__``); the coupled model's code is generated from the symbolic derivation
(:mod:`ballplate_cli.model.codegen`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from ballplate_cli.model._generated import plant_code as gen
from ballplate_cli.model.params import FrictionParameters, PlantParameters

PLANT_MODELS = ("coupled", "decoupled", "linear")
AXLE_CODES = {"beta_outer": 0, "gamma_outer": 1}

_mf_beta = njit(cache=True)(gen.coupled_mass_forcing_beta_outer)
_mf_gamma = njit(cache=True)(gen.coupled_mass_forcing_gamma_outer)
_energy_beta = njit(cache=True)(gen.coupled_energy_beta_outer)
_energy_gamma = njit(cache=True)(gen.coupled_energy_gamma_outer)
_glob_beta = njit(cache=True)(gen.ball_global_beta_outer)
_glob_gamma = njit(cache=True)(gen.ball_global_gamma_outer)
_rhs_beta = njit(cache=True)(gen.coupled_rhs_beta_outer)
_rhs_gamma = njit(cache=True)(gen.coupled_rhs_gamma_outer)
sliding_terms_axis1 = njit(cache=True)(gen.sliding_terms_axis1)
sliding_terms_axis2 = njit(cache=True)(gen.sliding_terms_axis2)


@njit(cache=True)
def solve4_inplace(A, b, out):
    """Solve the 4x4 system A a = b by Gaussian elimination with partial pivoting (A, b destroyed)."""
    n = 4
    for k in range(n):
        piv = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                piv = i
        if piv != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[piv, j]
                A[piv, j] = tmp
            tmp = b[k]
            b[k] = b[piv]
            b[piv] = tmp
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            for j in range(k, n):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * out[j]
        out[i] = acc / A[i, i]


@njit(cache=True)
def solve4(M, F, out):
    """Solve the 4x4 system M a = F (inputs left unchanged)."""
    solve4_inplace(M.copy(), F.copy(), out)


#: Scratch floats the ``*_ws`` functions need (coupled model: M 16, F 4, accelerations 4).
WS_SIZE = 24


@njit(cache=True)
def coupled_rhs_ws(s, u, p, axle, out, ws):
    """Coupled nonlinear model (1.1): M(q) q_dd = F(q, q_dot, u), q = [x, beta, y, gamma].

    ``ws`` is a scratch array of at least ``WS_SIZE`` floats, so the inner loop allocates nothing.
    """
    M = ws[0:16].reshape((4, 4))
    F = ws[16:20]
    acc = ws[20:24]
    if axle == 0:
        _mf_beta(s, u, p, M, F)
    else:
        _mf_gamma(s, u, p, M, F)
    solve4_inplace(M, F, acc)
    out[0] = s[1]
    out[1] = acc[0]
    out[2] = s[3]
    out[3] = acc[1]
    out[4] = s[5]
    out[5] = acc[2]
    out[6] = s[7]
    out[7] = acc[3]


@njit(cache=True)
def coupled_rhs(s, u, p, axle, out):
    """Coupled nonlinear model (1.1) (allocating convenience form of :func:`coupled_rhs_ws`)."""
    coupled_rhs_ws(s, u, p, axle, out, np.empty(WS_SIZE))


@njit(cache=True)
def decoupled_axis1(x, xd, b, bd, T, p, out):
    """System 1 accelerations [x_dd, beta_dd] = M1^{-1} b1 (1.15), exactly as the thesis writes them."""
    r_b, m_b, z_b, z_p, m_p, I_p, g = p[0], p[1], p[2], p[3], p[4], p[5], p[7]
    m11 = 7.0 / 5.0
    m12 = z_b + 2.0 * r_b / 5.0
    m21 = m_b * z_b + 2.0 * m_b * r_b / 5.0
    m22 = m_b * x * x + m_b * z_b * z_b + m_p * z_p * z_p + 2.0 * m_b * r_b * r_b / 5.0 + I_p
    b1 = bd * bd * x + g * np.sin(b)
    b2 = (T + g * m_b * x * np.cos(b) + g * m_b * z_b * np.sin(b) + g * m_p * z_p * np.sin(b)
          - 2.0 * bd * m_b * x * xd)
    det = m11 * m22 - m12 * m21
    out[0] = (m22 * b1 - m12 * b2) / det
    out[1] = (-m21 * b1 + m11 * b2) / det


@njit(cache=True)
def decoupled_axis2(y, yd, c, cd, T, p, out):
    """System 2 accelerations [y_dd, gamma_dd] = M2^{-1} b2 (1.16), exactly as the thesis writes them."""
    r_b, m_b, z_b, z_p, m_p, I_p, g = p[0], p[1], p[2], p[3], p[4], p[5], p[7]
    m11 = 7.0 / 5.0
    m12 = -z_b - 2.0 * r_b / 5.0
    m21 = -m_b * z_b - 2.0 * m_b * r_b / 5.0
    m22 = m_b * y * y + m_b * z_b * z_b + m_p * z_p * z_p + 2.0 * m_b * r_b * r_b / 5.0 + I_p
    b1 = cd * cd * y - g * np.sin(c)
    b2 = (T + g * m_b * z_b * np.sin(c) + g * m_p * z_p * np.sin(c) - g * m_b * y * np.cos(c)
          - 2.0 * cd * m_b * y * yd)
    det = m11 * m22 - m12 * m21
    out[0] = (m22 * b1 - m12 * b2) / det
    out[1] = (-m21 * b1 + m11 * b2) / det


@njit(cache=True)
def decoupled_rhs_ws(s, u, p, out, ws):
    """Decoupled nonlinear model (1.5)-(1.6): two independent teeter-totters."""
    a = ws[0:2]
    decoupled_axis1(s[0], s[1], s[2], s[3], u[0], p, a)
    out[0] = s[1]
    out[1] = a[0]
    out[2] = s[3]
    out[3] = a[1]
    decoupled_axis2(s[4], s[5], s[6], s[7], u[1], p, a)
    out[4] = s[5]
    out[5] = a[0]
    out[6] = s[7]
    out[7] = a[1]


@njit(cache=True)
def decoupled_rhs(s, u, p, out):
    """Decoupled nonlinear model (allocating convenience form of :func:`decoupled_rhs_ws`)."""
    decoupled_rhs_ws(s, u, p, out, np.empty(2))


@njit(cache=True)
def linear_rhs(s, u, A, B, out):
    """Linear model (1.19): ds/dt = A s + B u."""
    for i in range(8):
        acc = B[i, 0] * u[0] + B[i, 1] * u[1]
        for j in range(8):
            acc += A[i, j] * s[j]
        out[i] = acc


@njit(cache=True)
def ball_global(s, p, axle, out):
    """Ball centre's base-frame [X, Y, X_dot, Y_dot] from the coupled model's geometry."""
    if axle == 0:
        _glob_beta(s, p, out)
    else:
        _glob_gamma(s, p, out)


@njit(cache=True)
def coupled_energy(s, p, axle):
    """Total mechanical energy [J] of the coupled model (kinetic + gravitational)."""
    if axle == 0:
        return _energy_beta(s, p)
    return _energy_gamma(s, p)


# ------------------------------------------------------------------------------------------
# The closed loop's plant slot: one calling convention, rhs(x, u, pp, dx)
# ------------------------------------------------------------------------------------------
# x: state (1.2), at least 8 floats (the loop passes its extended state; only x[0:8] is read),
# u: axle torques [T_beta, T_gamma] [N m], pp: the model's parameter vector
# (:func:`plant_vector`), dx: written with ds/dt (8). No arrays are created.

@njit(cache=True)
def coupled_beta_outer(x, u, pp, dx):
    """Coupled model (1.1), beta axle fixed to the base; unrolled Cholesky solve (generated)."""
    _rhs_beta(x, u, pp, dx)


@njit(cache=True)
def coupled_gamma_outer(x, u, pp, dx):
    """Coupled model (1.1), gamma axle fixed to the base (``plant.axle_order: gamma_outer``);
    unrolled Cholesky solve (generated)."""
    _rhs_gamma(x, u, pp, dx)


@njit(cache=True)
def decoupled(x, u, pp, dx):
    """Decoupled model (1.15)-(1.16): two independent teeter-totters (pp = params.vector())."""
    decoupled_resisted(x, u, pp, 0.0, 0.0, 0.0, 0.0, dx)


@njit(cache=True)
def decoupled_resisted(x, u, pp, r0, r1, r2, r3, dx):
    """Decoupled model (1.15)-(1.16) with resistive generalized forces r0..r3 on
    (x, beta, y, gamma) [N, N m, N, N m] (friction): the ball rows of (1.15)-(1.16) are divided by
    m_b, the plate rows are torques. With r = 0 exactly :func:`decoupled` (b - 0.0 is b)."""
    r_b, m_b, z_b, z_p, m_p, I_p, g = pp[0], pp[1], pp[2], pp[3], pp[4], pp[5], pp[7]
    m11 = 7.0 / 5.0
    k = z_b + 2.0 * r_b / 5.0
    for i in range(2):
        o = 4 * i
        sg = 1.0 if i == 0 else -1.0  # (1.16) mirrors (1.15): m12, m21 and the gravity terms
        q, qd, a, ad, T = x[o], x[o + 1], x[o + 2], x[o + 3], u[i]
        rq = r0 if i == 0 else r2
        ra = r1 if i == 0 else r3
        m12 = sg * k
        m21 = sg * m_b * k
        m22 = m_b * q * q + m_b * z_b * z_b + m_p * z_p * z_p + 2.0 * m_b * r_b * r_b / 5.0 + I_p
        b1 = ad * ad * q + sg * g * np.sin(a) - rq / m_b
        b2 = (T - ra + sg * g * m_b * q * np.cos(a) + g * m_b * z_b * np.sin(a) + g * m_p * z_p * np.sin(a)
              - 2.0 * ad * m_b * q * qd)
        det = m11 * m22 - m12 * m21
        dx[o] = qd
        dx[o + 1] = (m22 * b1 - m12 * b2) / det
        dx[o + 2] = ad
        dx[o + 3] = (-m21 * b1 + m11 * b2) / det


@njit(cache=True)
def linear(x, u, pp, dx):
    """Linear model (1.19): pp = [unused (9), A (8x8 row-major), B (8x2 row-major)]."""
    for i in range(8):
        acc = pp[73 + 2 * i] * u[0] + pp[73 + 2 * i + 1] * u[1]
        for j in range(8):
            acc += pp[9 + 8 * i + j] * x[j]
        dx[i] = acc


#: Model codes of :func:`thesis_plant` (pp[8]).
PLANT_CODES = {("coupled", "beta_outer"): 0, ("coupled", "gamma_outer"): 1,
               ("decoupled", "beta_outer"): 2, ("decoupled", "gamma_outer"): 2,
               ("linear", "beta_outer"): 3, ("linear", "gamma_outer"): 3}


@njit(cache=True)
def thesis_plant(x, u, pp, dx):
    """The loop's default plant slot: the thesis's models, chosen by the code pp[8].

    pp = [params.vector() (8), code, A (64), B (16)] (:func:`plant_vector`): code 0/1 the coupled
    model (1.1) with the beta/gamma axle outer, 2 the decoupled model (1.15)-(1.16), 3 the linear
    model (1.19). One branch per call keeps one compiled loop for every model.
    """
    code = pp[8]
    if code == 0.0:
        _rhs_beta(x, u, pp, dx)
    elif code == 1.0:
        _rhs_gamma(x, u, pp, dx)
    elif code == 2.0:
        decoupled(x, u, pp, dx)
    else:
        linear(x, u, pp, dx)


#: The plant slot's component of each model and axle order: the model's own right-hand side,
#: so that a loop compiles only the model it simulates (:func:`thesis_plant`, which picks the
#: model by pp[8] at run time, compiles all four into every loop that uses it). Each computes
#: exactly what :func:`thesis_plant` computes for that model; pp is :func:`plant_vector`'s.
PLANT_COMPONENTS = {
    ("coupled", "beta_outer"): f"{__name__}:coupled_beta_outer",
    ("coupled", "gamma_outer"): f"{__name__}:coupled_gamma_outer",
    ("decoupled", "beta_outer"): f"{__name__}:decoupled",
    ("decoupled", "gamma_outer"): f"{__name__}:decoupled",
    ("linear", "beta_outer"): f"{__name__}:linear",
    ("linear", "gamma_outer"): f"{__name__}:linear",
}


def plant_vector(model: str, params: PlantParameters, axle_order: str = "beta_outer") -> np.ndarray:
    """Parameter vector of :func:`thesis_plant` for ``model`` and ``axle_order``."""
    if (model, axle_order) not in PLANT_CODES:
        raise ValueError(f"unknown plant model/axle order {model!r}/{axle_order!r}")
    A, B = linear_matrices(params, axle_order)
    return np.concatenate([params.vector(), [PLANT_CODES[(model, axle_order)]], A.ravel(), B.ravel()])


#: Length of :func:`plant_vector`; the friction plant's parameters follow it.
PP_SIZE = 8 + 1 + 64 + 16
#: Offsets in the friction plant's vector: friction (FrictionParameters.vector(), 7), then the
#: inverse mass matrix at the origin (4x4 row-major, q = x, beta, y, gamma) for the linear model.
PP_FRICTION = PP_SIZE
PP_MINV = PP_SIZE + 7
_RES_BETA = njit(cache=True)(gen.coupled_rhs_resisted_beta_outer)
_RES_GAMMA = njit(cache=True)(gen.coupled_rhs_resisted_gamma_outer)


@njit(cache=True)
def friction_forces(x, pp):
    """Resistive generalized forces (r_x, r_beta, r_y, r_gamma) [N, N m, N, N m] at state x:
    the friction of :class:`~ballplate_cli.model.params.FrictionParameters` (pp from
    :func:`friction_plant_vector`). Their power -(r . q_dot) is never positive."""
    o = PP_FRICTION
    w_s = pp[o + 4]
    rb = pp[o] * x[3] + pp[o + 2] * math.tanh(x[3] / w_s)
    rg = pp[o + 1] * x[7] + pp[o + 3] * math.tanh(x[7] / w_s)
    c = pp[o + 5] * pp[1] * pp[7]  # c_rr m_b g [N]
    v_s = pp[o + 6]
    speed = math.hypot(x[1], x[5])
    k = c * math.tanh(speed / v_s) / speed if speed > 0.0 else c / v_s
    return k * x[1], rb, k * x[5], rg


@njit(cache=True)
def thesis_plant_friction(x, u, pp, dx):
    """Plant slot: :func:`thesis_plant` with axle friction and the ball's rolling resistance
    (:class:`~ballplate_cli.model.params.FrictionParameters`; pp from :func:`friction_plant_vector`).

    The friction forces enter the equations of motion as generalized forces: the coupled and
    decoupled models subtract them from their forcing before the solve, the linear model adds
    -M(0)^-1 r to its accelerations (M(0): the coupled mass matrix at the origin, so with r on the
    axles only this is exactly -B r). With zero friction the result equals :func:`thesis_plant`'s.
    """
    rx, rb, ry, rg = friction_forces(x, pp)
    code = pp[8]
    if code == 0.0:
        _RES_BETA(x, u, pp, rx, rb, ry, rg, dx)
    elif code == 1.0:
        _RES_GAMMA(x, u, pp, rx, rb, ry, rg, dx)
    elif code == 2.0:
        decoupled_resisted(x, u, pp, rx, rb, ry, rg, dx)
    else:
        linear(x, u, pp, dx)
        m = PP_MINV
        for i in range(4):
            j = m + 4 * i
            dx[2 * i + 1] -= pp[j] * rx + pp[j + 1] * rb + pp[j + 2] * ry + pp[j + 3] * rg


def mass_matrix(params: PlantParameters, axle_order: str = "beta_outer", state=None) -> np.ndarray:
    """The coupled model's 4x4 mass matrix M(q) (q = x, beta, y, gamma) at ``state`` (default:
    the origin)."""
    _check_axle(axle_order)
    s = np.zeros(8) if state is None else np.asarray(state, dtype=np.float64)
    M, F = np.zeros((4, 4)), np.zeros(4)
    fn = gen.coupled_mass_forcing_beta_outer if axle_order == "beta_outer" else gen.coupled_mass_forcing_gamma_outer
    fn(s, np.zeros(2), params.vector(), M, F)
    return M


def inverse_torques(params: PlantParameters, states: np.ndarray, accelerations: np.ndarray,
                    axle_order: str = "beta_outer") -> np.ndarray:
    """Generalized forces the coupled model needs for the given motion: M(q) q_dd - F(q, q_dot)
    of (1.1) with no torque, at each state (N, 8) and accelerations (N, 4) of
    q = (x, beta, y, gamma). Columns 1 and 3 are the axle torques T_beta, T_gamma [N m]; columns
    0 and 2 (the ball's rows, which no actuator drives) are zero exactly when the motion is the
    model's own. Returns (N, 4)."""
    _check_axle(axle_order)
    states = np.ascontiguousarray(states, dtype=np.float64)
    acc = np.ascontiguousarray(accelerations, dtype=np.float64)
    out = np.empty((states.shape[0], 4))
    _inverse_loop(states, acc, params.vector(), axle_order == "gamma_outer", out)
    return out


@njit(cache=True)
def _inverse_loop(states, acc, p, gamma_outer, out):
    M = np.zeros((4, 4))
    F = np.zeros(4)
    u0 = np.zeros(2)
    for k in range(states.shape[0]):
        if gamma_outer:
            _mf_gamma(states[k], u0, p, M, F)
        else:
            _mf_beta(states[k], u0, p, M, F)
        for i in range(4):
            v = -F[i]
            for j in range(4):
                v += M[i, j] * acc[k, j]
            out[k, i] = v


def friction_plant_vector(model: str, params: PlantParameters, friction: FrictionParameters,
                          axle_order: str = "beta_outer") -> np.ndarray:
    """Parameter vector of :func:`thesis_plant_friction`: :func:`plant_vector`, the friction
    parameters, the inverse mass matrix at the origin."""
    minv = np.linalg.inv(mass_matrix(params, axle_order))
    return np.concatenate([plant_vector(model, params, axle_order), friction.vector(), minv.ravel()])


# ------------------------------------------------------------------------------------------
# Python-level API
# ------------------------------------------------------------------------------------------

def _check_axle(axle_order: str) -> None:
    if axle_order not in AXLE_CODES:
        raise ValueError(f"axle_order must be one of {', '.join(AXLE_CODES)}, got {axle_order!r}")


def linear_matrices(params: PlantParameters | None = None, axle_order: str = "beta_outer"):
    """A (8x8) and B (8x2) of (1.20): the exact Jacobian of the coupled model at the origin.

    Computed by generated code from the symbolic Jacobian (:func:`derivation.linearize_coupled`),
    evaluated at ``params``.
    """
    _check_axle(axle_order)
    A, B = _linear_matrices(params or PlantParameters(), axle_order)
    return A.copy(), B.copy()


@functools.lru_cache(maxsize=64)
def _linear_matrices(params: PlantParameters, axle_order: str):
    # (a run builds them several times from the same parameters: gains, filters, estimator)
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    fn = gen.linear_AB_beta_outer if axle_order == "beta_outer" else gen.linear_AB_gamma_outer
    fn(params.vector(), A, B)
    return A, B


def axis_matrices(params: PlantParameters | None = None, axle_order: str = "beta_outer"):
    """Per-axis (A1, B1, A2, B2) of (1.21)-(1.24); B1, B2 are length-4 vectors."""
    A, B = linear_matrices(params, axle_order)
    return A[:4, :4].copy(), B[:4, 0].copy(), A[4:, 4:].copy(), B[4:, 1].copy()


def rhs(model: str, state, u, params: PlantParameters | None = None, axle_order: str = "beta_outer") -> np.ndarray:
    """Evaluate ds/dt of one plant model at one state (convenience wrapper, not for inner loops):
    :func:`coupled_rhs`, :func:`decoupled_rhs` or :func:`linear_rhs`."""
    if model not in PLANT_MODELS:
        raise ValueError(f"unknown plant model {model!r}; allowed: {', '.join(PLANT_MODELS)}")
    _check_axle(axle_order)
    params = params or PlantParameters()
    s = np.asarray(state, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    out = np.empty(8)
    if model == "coupled":
        coupled_rhs(s, u, params.vector(), AXLE_CODES[axle_order], out)
    elif model == "decoupled":
        decoupled_rhs(s, u, params.vector(), out)
    else:
        A, B = linear_matrices(params, axle_order)
        linear_rhs(s, u, A, B, out)
    return out


def energy(state, params: PlantParameters | None = None, axle_order: str = "beta_outer") -> float:
    _check_axle(axle_order)
    params = params or PlantParameters()
    return float(coupled_energy(np.asarray(state, dtype=np.float64), params.vector(), AXLE_CODES[axle_order]))
