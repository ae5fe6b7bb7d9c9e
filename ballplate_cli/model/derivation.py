"""Symbolic derivation of the ball-and-plate models (thesis Section 1.1).

This module is the *source* of the numbers the simulator uses; it is slow (sympy) and is run
only by :mod:`ballplate_cli.model.codegen`, which writes fast numeric code to ``_generated/``, and by
the tests, which check that the shipped generated code still matches a fresh derivation.

Geometry and conventions
------------------------
* ``N`` is the base frame, ``N.z`` up. The u-joint centre ``O`` is fixed.
* ``axle_order="beta_outer"`` (default): the beta axle is fixed to the base along ``N.y``; a
  massless gimbal ``B`` turns by beta about it, and the plate ``P`` turns by gamma about the
  gimbal's ``B.x``:  R = R_y(beta) R_x(gamma).  The plate's angular velocity then has the
  normal component -beta_dot sin(gamma) (ERRATA item 7).
  ``axle_order="gamma_outer"``: the gamma axle is base-fixed along ``N.x``:
  R = R_x(gamma) R_y(beta).
* Plate CG at ``z_p P.z`` from ``O``; ball centre at ``x P.x + y P.y + z_b P.z`` (x, y are the
  ball's plate-frame coordinates). Positive beta rolls the ball toward +x; positive gamma rolls it
  toward -y, as in (1.11)-(1.12).
* The ball is a solid sphere that rolls without slip and does not spin about the plate normal
  relative to the plate; no damping, no rolling friction. Its angular velocity is written from
  the constraint, omega_ball = omega_P + (-y_dot/r_b) P.x + (x_dot/r_b) P.y, and used directly in
  Kane's method (the rolling constraint is nonholonomic; it is never substituted into a
  Lagrangian).
* Torques: T_beta about the beta axle, T_gamma about the gamma axle.

State order everywhere: [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot]; u = [T_beta, T_gamma].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import sympy as sp
from sympy.physics import mechanics as me

AXLE_ORDERS = ("beta_outer", "gamma_outer")

# Parameter symbols, named as in Table 1.1.
r_b, m_b, z_b, z_p, m_p, I_p, I_pzz, g = sp.symbols("r_b m_b z_b z_p m_p I_p I_pzz g", positive=True)
PARAM_SYMBOLS = (r_b, m_b, z_b, z_p, m_p, I_p, I_pzz, g)
T_beta, T_gamma = sp.symbols("T_beta T_gamma")


@dataclass
class CoupledModel:
    """Coupled nonlinear model (1.1)/(1.4) in mass-matrix form M(q) qdd = F(q, qd, u).

    ``q = [x, beta, y, gamma]`` (dynamic symbols), ``qd`` their rates; the generalized speeds
    are the coordinate rates. ``energy`` is total mechanical energy, ``ball_global`` the ball
    centre's base-frame position [X, Y, Z] and ``ball_global_rate`` its time derivative.
    """

    q: list
    qd: list
    M: sp.Matrix
    F: sp.Matrix
    energy: sp.Expr
    ball_global: sp.Matrix
    ball_global_rate: sp.Matrix
    axle_order: str


def _frames(axle_order: str):
    x, beta, y, gamma = me.dynamicsymbols("x beta y gamma")
    xd, betad, yd, gammad = me.dynamicsymbols("x beta y gamma", 1)
    N = me.ReferenceFrame("N")
    if axle_order == "beta_outer":
        B = N.orientnew("B", "Axis", (beta, N.y))
        P = B.orientnew("P", "Axis", (gamma, B.x))
        B.set_ang_vel(N, betad * N.y)
        P.set_ang_vel(B, gammad * B.x)
        outer_axis, inner_axis = N.y, B.x
        outer_torque, inner_torque = T_beta, T_gamma
    elif axle_order == "gamma_outer":
        B = N.orientnew("B", "Axis", (gamma, N.x))
        P = B.orientnew("P", "Axis", (beta, B.y))
        B.set_ang_vel(N, gammad * N.x)
        P.set_ang_vel(B, betad * B.y)
        outer_axis, inner_axis = N.x, B.y
        outer_torque, inner_torque = T_gamma, T_beta
    else:
        raise ValueError(f"axle_order must be one of {AXLE_ORDERS}, got {axle_order!r}")
    O = me.Point("O")
    O.set_vel(N, 0)
    Pcg = O.locatenew("Pcg", z_p * P.z)
    G = O.locatenew("G", x * P.x + y * P.y + z_b * P.z)
    Pcg.v2pt_theory(O, N, P)
    G.set_vel(P, xd * P.x + yd * P.y)
    G.v1pt_theory(O, N, P)
    w_ball = P.ang_vel_in(N) + (-yd / r_b) * P.x + (xd / r_b) * P.y
    return dict(
        q=[x, beta, y, gamma], qd=[xd, betad, yd, gammad], N=N, B=B, P=P, O=O, Pcg=Pcg, G=G,
        w_ball=w_ball, outer_axis=outer_axis, inner_axis=inner_axis,
        outer_torque=outer_torque, inner_torque=inner_torque,
    )


def _mass_forcing_from_equations(eqs, qdd):
    """Split equations linear in ``qdd`` into M qdd = F."""
    eqs = sp.Matrix(eqs)
    M = eqs.jacobian(qdd)
    F = -(eqs - M * sp.Matrix(qdd)).subs({a: 0 for a in qdd})
    return M, F


def _energy_and_outputs(fr) -> tuple[sp.Expr, sp.Matrix, sp.Matrix]:
    N, P, G, Pcg, O = fr["N"], fr["P"], fr["G"], fr["Pcg"], fr["O"]
    I_plate = me.inertia(P, I_p, I_p, I_pzz)
    wP = P.ang_vel_in(N)
    wb = fr["w_ball"]
    vG = G.vel(N)
    vP = Pcg.vel(N)
    Ib = sp.Rational(2, 5) * m_b * r_b**2
    KE = (m_p * vP.dot(vP) / 2 + wP.dot(I_plate.dot(wP)) / 2
          + m_b * vG.dot(vG) / 2 + Ib * wb.dot(wb) / 2)
    PE = m_p * g * Pcg.pos_from(O).dot(N.z) + m_b * g * G.pos_from(O).dot(N.z)
    rG = G.pos_from(O)
    glob = sp.Matrix([rG.dot(N.x), rG.dot(N.y), rG.dot(N.z)])
    t = me.dynamicsymbols._t
    # not simplified: sp.simplify took ~5 s an axle order and shortened it by 8 % (168 -> 155
    # operations), which the generated code's common-subexpression elimination does not need
    return KE + PE, glob, glob.diff(t)


@functools.lru_cache(maxsize=None)
def derive_coupled_kane(axle_order: str = "beta_outer") -> CoupledModel:
    """Coupled nonlinear model by Kane's method (sympy.physics.mechanics.KanesMethod)."""
    fr = _frames(axle_order)
    q, qd = fr["q"], fr["qd"]
    N, B, P = fr["N"], fr["B"], fr["P"]
    u = me.dynamicsymbols("u1:5")
    kd = [qd[i] - u[i] for i in range(4)]
    sub_u = {qd[i]: u[i] for i in range(4)}

    # Velocities written in the speeds u.
    Pcg = me.Point("Pcg_k")
    Pcg.set_pos(fr["O"], z_p * P.z)
    wP = P.ang_vel_in(N).subs(sub_u)
    plate_frame = P
    plate_frame.set_ang_vel(N, wP)
    G = fr["G"]
    G.set_vel(N, G.vel(N).subs(sub_u))
    fr["Pcg"].set_vel(N, fr["Pcg"].vel(N).subs(sub_u))
    # The ball's orientation never enters (a uniform sphere); only its angular velocity does.
    ball_frame = P.orientnew("Ball", "Axis", (0, P.z))
    ball_frame.set_ang_vel(N, fr["w_ball"].subs(sub_u))
    B.set_ang_vel(N, B.ang_vel_in(N).subs(sub_u))

    plate = me.RigidBody("plate", fr["Pcg"], P, m_p, (me.inertia(P, I_p, I_p, I_pzz), fr["Pcg"]))
    Ib = sp.Rational(2, 5) * m_b * r_b**2
    ball = me.RigidBody("ball", G, ball_frame, m_b, (me.inertia(ball_frame, Ib, Ib, Ib), G))
    loads = [
        (fr["Pcg"], -m_p * g * N.z),
        (G, -m_b * g * N.z),
        # Outer torque acts base -> gimbal; inner torque gimbal -> plate (reaction on the gimbal).
        (B, fr["outer_torque"] * fr["outer_axis"] - fr["inner_torque"] * fr["inner_axis"]),
        (P, fr["inner_torque"] * fr["inner_axis"]),
    ]
    km = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=kd)
    km.kanes_equations([plate, ball], loads)
    ud = [sp.diff(ui, me.dynamicsymbols._t) for ui in u]
    back = {u[i]: qd[i] for i in range(4)}
    back_d = {ud[i]: sp.diff(qd[i], me.dynamicsymbols._t) for i in range(4)}
    M = km.mass_matrix.subs(back)
    F = km.forcing.subs(back_d).subs(back)
    # Restore the q-rate form of the velocities for the energy expression.
    fr2 = _frames(axle_order)
    energy, glob, glob_rate = _energy_and_outputs(fr2)
    return CoupledModel(q=q, qd=qd, M=sp.Matrix(M), F=sp.Matrix(F), energy=energy,
                        ball_global=glob, ball_global_rate=glob_rate, axle_order=axle_order)


@functools.lru_cache(maxsize=None)
def derive_coupled_newton_euler(axle_order: str = "beta_outer") -> tuple[sp.Matrix, sp.Matrix]:
    """The same coupled model by vector Newton-Euler balances, independently of Kane's method.

    Four scalar balances:

    1-2. Ball, moments about the contact point C, plate-frame x and y components
         (the unknown contact force has no moment about C; a drilling torque that keeps the
         ball from spinning about the normal has no x or y component):
         r_CG x (-m_b g N.z) = r_CG x m_b a_G + d/dt(I_b omega_ball).
    3.   Plate + ball + massless gimbal, moments about O along the base-fixed axle.
    4.   Plate + ball, moments about O along the inner axle.

    Returns ``(M, F)`` with M qdd = F in q = [x, beta, y, gamma].
    """
    fr = _frames(axle_order)
    t = me.dynamicsymbols._t
    qd = fr["qd"]
    qdd = [sp.diff(v, t) for v in qd]
    N, P, O, G, Pcg = fr["N"], fr["P"], fr["O"], fr["G"], fr["Pcg"]
    Ib = sp.Rational(2, 5) * m_b * r_b**2
    aG = G.pos_from(O).dt(N).dt(N)
    aP = Pcg.pos_from(O).dt(N).dt(N)
    wb = fr["w_ball"]
    Hdot_ball_G = Ib * wb.dt(N)
    wP = P.ang_vel_in(N)
    I_plate = me.inertia(P, I_p, I_p, I_pzz)
    Hdot_plate_cg = (I_plate.dot(wP)).dt(N)
    grav = -g * N.z
    rCG = r_b * P.z
    ball_lhs = rCG.cross(m_b * grav)
    ball_rhs = rCG.cross(m_b * aG) + Hdot_ball_G
    eq1 = (ball_rhs - ball_lhs).dot(P.x)
    eq2 = (ball_rhs - ball_lhs).dot(P.y)

    rOG = G.pos_from(O)
    rOP = Pcg.pos_from(O)
    moment_grav = rOG.cross(m_b * grav) + rOP.cross(m_p * grav)
    Hdot_O = rOG.cross(m_b * aG) + Hdot_ball_G + rOP.cross(m_p * aP) + Hdot_plate_cg
    eq3 = (Hdot_O - moment_grav).dot(fr["outer_axis"]) - fr["outer_torque"]
    eq4 = (Hdot_O - moment_grav).dot(fr["inner_axis"]) - fr["inner_torque"]
    M, F = _mass_forcing_from_equations([eq1, eq2, eq3, eq4], qdd)
    return M, F


# ---------------------------------------------------------------------------------------------
# Decoupled "teeter-totter" models (1.11)-(1.18), written as the thesis writes them.
# ---------------------------------------------------------------------------------------------

def decoupled_system1():
    """(1.15): M1 [x_dd, beta_dd] = b1 for system 1 (x, beta). Returns (syms, M1, b1)."""
    x, xd, b, bd = sp.symbols("x x_dot beta beta_dot")
    M1 = sp.Matrix([
        [sp.Rational(7, 5), z_b + 2 * r_b / 5],
        [m_b * z_b + 2 * m_b * r_b / 5, m_b * x**2 + m_b * z_b**2 + m_p * z_p**2 + 2 * m_b * r_b**2 / 5 + I_p],
    ])
    b1 = sp.Matrix([
        bd**2 * x + g * sp.sin(b),
        T_beta + g * m_b * x * sp.cos(b) + g * m_b * z_b * sp.sin(b) + g * m_p * z_p * sp.sin(b)
        - 2 * bd * m_b * x * xd,
    ])
    return (x, xd, b, bd), M1, b1


def decoupled_system2():
    """(1.16): M2 [y_dd, gamma_dd] = b2 for system 2 (y, gamma). Returns (syms, M2, b2)."""
    y, yd, c, cd = sp.symbols("y y_dot gamma gamma_dot")
    M2 = sp.Matrix([
        [sp.Rational(7, 5), -z_b - 2 * r_b / 5],
        [-m_b * z_b - 2 * m_b * r_b / 5, m_b * y**2 + m_b * z_b**2 + m_p * z_p**2 + 2 * m_b * r_b**2 / 5 + I_p],
    ])
    b2 = sp.Matrix([
        cd**2 * y - g * sp.sin(c),
        T_gamma + g * m_b * z_b * sp.sin(c) + g * m_p * z_p * sp.sin(c) - g * m_b * y * sp.cos(c)
        - 2 * cd * m_b * y * yd,
    ])
    return (y, yd, c, cd), M2, b2


def decoupled_input_vector_g1() -> sp.Matrix:
    """g1 of (1.17) from M1^{-1}, with ERRATA item 6's sign: [0, -(5 z_b + 2 r_b)/D, 0, 7/D]."""
    (x, xd, b, bd), M1, b1 = decoupled_system1()
    acc = M1.LUsolve(b1)
    gx = sp.simplify(sp.diff(acc[0], T_beta))
    gb = sp.simplify(sp.diff(acc[1], T_beta))
    return sp.Matrix([0, gx, 0, gb])


# ---------------------------------------------------------------------------------------------
# Linearization (1.19)-(1.24)
# ---------------------------------------------------------------------------------------------

def _state_order_accelerations(M, F, q, qd):
    """Rows of A and B in state order from M qdd = F at the origin (exact symbolic Jacobian)."""
    zero = {v: 0 for v in list(q) + list(qd)}
    zero.update({T_beta: 0, T_gamma: 0})
    M0 = M.subs(zero)
    dFdq = F.jacobian(list(q)).subs(zero)
    dFdqd = F.jacobian(list(qd)).subs(zero)
    dFdu = F.jacobian([T_beta, T_gamma]).subs(zero)
    F0 = F.subs(zero)
    assert sp.simplify(F0) == sp.zeros(4, 1), "origin is not an equilibrium"
    M0inv = M0.inv()
    return M0inv * dFdq, M0inv * dFdqd, M0inv * dFdu


@functools.lru_cache(maxsize=None)
def linearize_coupled(axle_order: str = "beta_outer") -> tuple[sp.ImmutableMatrix, sp.ImmutableMatrix]:
    """A (8x8) and B (8x2) of (1.19)-(1.20), symbolic in the parameters, state order (1.2).

    Derived once per process (the code generator and the tests share it), hence immutable."""
    model = derive_coupled_kane(axle_order)
    t = me.dynamicsymbols._t
    # Replace dynamic symbols by plain symbols for differentiation.
    qs = sp.symbols("q0:4")
    qds = sp.symbols("qd0:4")
    rep = {}
    for i in range(4):
        rep[model.qd[i]] = qds[i]
    for i in range(4):
        rep[model.q[i]] = qs[i]
    M = model.M.subs(rep)
    F = model.F.subs(rep)
    del t
    Aq, Aqd, Bu = _state_order_accelerations(M, F, qs, qds)
    A, B = _assemble_AB(Aq, Aqd, Bu)
    return sp.ImmutableMatrix(A), sp.ImmutableMatrix(B)


def _assemble_AB(Aq, Aqd, Bu):
    """Assemble the 8x8 A and 8x2 B from acceleration Jacobians in q = [x, beta, y, gamma]."""
    A = sp.zeros(8, 8)
    B = sp.zeros(8, 2)
    pos_idx = [0, 2, 4, 6]  # x, beta, y, gamma in the state vector
    vel_idx = [1, 3, 5, 7]
    for i in range(4):
        A[pos_idx[i], vel_idx[i]] = 1
        for j in range(4):
            A[vel_idx[i], pos_idx[j]] = sp.simplify(Aq[i, j])
            A[vel_idx[i], vel_idx[j]] = sp.simplify(Aqd[i, j])
        for k in range(2):
            B[vel_idx[i], k] = sp.simplify(Bu[i, k])
    return A, B


def linearize_decoupled() -> tuple[sp.Matrix, sp.Matrix]:
    """A and B of (1.20) by linearizing the decoupled model (1.15)-(1.16) instead."""
    (x, xd, b, bd), M1, b1 = decoupled_system1()
    (y, yd, c, cd), M2, b2 = decoupled_system2()
    M = sp.zeros(4, 4)
    F = sp.zeros(4, 1)
    # q = [x, beta, y, gamma]
    M[0:2, 0:2] = M1
    M[2:4, 2:4] = M2
    F[0:2, 0] = b1
    F[2:4, 0] = b2
    Aq, Aqd, Bu = _state_order_accelerations(M, F, (x, b, y, c), (xd, bd, yd, cd))
    return _assemble_AB(Aq, Aqd, Bu)


# ---------------------------------------------------------------------------------------------
# Sliding-mode output terms (3.19)-(3.25), ERRATA item 3
# ---------------------------------------------------------------------------------------------

def sliding_output_terms(axis: int):
    """P_i and h_i of (3.23)-(3.25) for the decoupled output of axis 1 (x) or 2 (y).

    y1 = x cos(beta) + z_b sin(beta) (3.19); y2 = y cos(gamma) - z_b sin(gamma), its mirror
    (the decoupled global y position of the ball). With s = e_dot + lam e, e = y_s - y_out:
    s_dot = y_s_dd + lam y_s_d + h(x_i, lam) + P [pos_dd, ang_dd].

    Returns (symbols (pos, pos_d, ang, ang_d, lam), y_out, y_out_rate, P (1x2), h).
    """
    p, pd, a, ad, lam = sp.symbols("p p_dot a a_dot lam")
    pdd, add = sp.symbols("p_ddot a_ddot")
    if axis == 1:
        yo = p * sp.cos(a) + z_b * sp.sin(a)
    elif axis == 2:
        yo = p * sp.cos(a) - z_b * sp.sin(a)
    else:
        raise ValueError("axis must be 1 or 2")
    yod = sp.diff(yo, p) * pd + sp.diff(yo, a) * ad
    yodd = sp.diff(yod, p) * pd + sp.diff(yod, pd) * pdd + sp.diff(yod, a) * ad + sp.diff(yod, ad) * add
    # s_dot = y_s_dd - y_dd + lam (y_s_d - y_d)
    P = sp.Matrix([[-sp.diff(yodd, pdd), -sp.diff(yodd, add)]])
    h = sp.expand(-(yodd - sp.diff(yodd, pdd) * pdd - sp.diff(yodd, add) * add) - lam * yod)
    return (p, pd, a, ad, lam), yo, yod, P, h
