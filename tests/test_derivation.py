"""Symbolic derivation (ballplate_cli.model.derivation): Kane vs Newton-Euler, linearizations,
decoupled input vector (ERRATA item 6), I_pzz (ERRATA item 7), sliding-mode output terms."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import AXLE_ORDERS, STATE_SYMS, plain, random_input, random_state
from sympy.physics import mechanics as me

from ballplate_cli.model import derivation as d
from ballplate_cli.model import plant


def _numeric_AB(A, B, params):
    sub = dict(zip(d.PARAM_SYMBOLS, params.vector()))
    An = np.array(A.subs(sub).evalf(), dtype=float)
    Bn = np.array(B.subs(sub).evalf(), dtype=float)
    return An, Bn


@pytest.fixture(scope="module")
def decoupled_AB(params):
    A, B = d.linearize_decoupled()
    return _numeric_AB(A, B, params)


# ---------------------------------------------------------------------------------------------
# 2. Decoupled linearization = coupled linearization
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_decoupled_linearization_equals_coupled(order, decoupled_AB, linear_coupled_sym, params):
    Ad, Bd = decoupled_AB
    A, B = plant.linear_matrices(params, order)
    np.testing.assert_allclose(Ad, A, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(Bd, B, rtol=1e-13, atol=1e-14)
    # and the symbolic coupled Jacobian, evaluated here, is the same
    Ac, Bc = _numeric_AB(*linear_coupled_sym[order], params)
    np.testing.assert_allclose(Ac, Ad, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(Bc, Bd, rtol=1e-13, atol=1e-14)


def test_decoupled_and_coupled_linearizations_equal_symbolically(linear_coupled_sym):
    Ad, Bd = d.linearize_decoupled()
    for order in AXLE_ORDERS:
        Ac, Bc = linear_coupled_sym[order]
        assert sp.simplify(Ac - Ad) == sp.zeros(8, 8)
        assert sp.simplify(Bc - Bd) == sp.zeros(8, 2)


# ---------------------------------------------------------------------------------------------
# 6. Kane's method and Newton-Euler agree
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_kane_equals_newton_euler(order, kane_numeric, newton_euler_numeric, params):
    rng = np.random.default_rng(61)
    pv = params.replace(I_pzz=0.11).vector()  # a non-default I_pzz exercises that term too
    worst = 0.0
    for _ in range(100):
        s, u = random_state(rng), random_input(rng)
        a = kane_numeric[order].accelerations(s, u, pv)
        b = newton_euler_numeric[order].accelerations(s, u, pv)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
        worst = max(worst, np.max(np.abs(a - b) / np.abs(b)))
    assert worst < 1e-9


def test_kane_mass_matrix_symmetric_positive_definite(kane_models, params):
    rng = np.random.default_rng(62)
    sub = dict(zip(d.PARAM_SYMBOLS, params.vector()))
    for order, m in kane_models.items():
        M = plain(m.M, m.q, m.qd).subs(sub)
        assert sp.simplify(M - M.T) == sp.zeros(4, 4)
        f = sp.lambdify([STATE_SYMS], M, modules="numpy")
        for _ in range(20):
            Mn = np.array(f(random_state(rng)), dtype=float)
            assert np.linalg.eigvalsh(Mn).min() > 0


# ---------------------------------------------------------------------------------------------
# 8. ERRATA item 6: the decoupled input vector g1 (1.17)
# ---------------------------------------------------------------------------------------------

def test_g1_second_entry_negative():
    g1 = d.decoupled_input_vector_g1()
    x = sp.Symbol("x")
    r_b, m_b, z_b, z_p, m_p, I_p = d.r_b, d.m_b, d.z_b, d.z_p, d.m_p, d.I_p
    D = (7 * m_b * x**2 + 2 * m_b * z_b**2 - 4 * m_b * r_b * z_b + 7 * m_p * z_p**2
         + 2 * m_b * r_b**2 + 7 * I_p)
    assert g1.shape == (4, 1)
    assert g1[0] == 0 and g1[2] == 0
    assert sp.simplify(g1[1] - (-(5 * z_b + 2 * r_b) / D)) == 0
    assert sp.simplify(g1[3] - 7 / D) == 0
    # the printed (positive) entry is wrong
    assert sp.simplify(g1[1] - (5 * z_b + 2 * r_b) / D) != 0


def test_g1_numeric_matches_B1(params):
    g1 = d.decoupled_input_vector_g1()
    sub = dict(zip(d.PARAM_SYMBOLS, params.vector()))
    sub[sp.Symbol("x")] = 0
    g1n = np.array(g1.subs(sub).evalf(), dtype=float).ravel()
    _, B1, _, _ = plant.axis_matrices(params)
    np.testing.assert_allclose(g1n, B1, rtol=1e-13, atol=1e-15)
    assert g1n[1] < 0
    assert abs(g1n[1] - (-0.8511)) / 0.8511 < 5e-4  # (1.23)
    assert abs(g1n[3] - 9.1798) / 9.1798 < 5e-4


def test_g1_matches_decoupled_rhs_torque_derivative(params):
    """g1(x1) at an off-centre state is the T_beta-derivative of plant.decoupled_axis1."""
    g1 = d.decoupled_input_vector_g1()
    sub = dict(zip(d.PARAM_SYMBOLS, params.vector()))
    sub[sp.Symbol("x")] = 0.2
    g1n = np.array(g1.subs(sub).evalf(), dtype=float).ravel()
    a0, a1 = np.empty(2), np.empty(2)
    plant.decoupled_axis1(0.2, 0.3, 0.1, -0.4, 0.0, params.vector(), a0)
    plant.decoupled_axis1(0.2, 0.3, 0.1, -0.4, 1.0, params.vector(), a1)
    np.testing.assert_allclose(a1 - a0, g1n[[1, 3]], rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# 9. ERRATA item 7: I_pzz, symbolically
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_I_pzz_enters_coupled_but_not_linear_or_decoupled(order, kane_models, linear_coupled_sym):
    m = kane_models[order]
    assert d.I_pzz in m.M.free_symbols
    assert d.I_pzz in m.energy.free_symbols
    A, B = linear_coupled_sym[order]
    assert d.I_pzz not in (A.free_symbols | B.free_symbols)
    for _, M, b in (d.decoupled_system1(), d.decoupled_system2()):
        assert d.I_pzz not in (M.free_symbols | b.free_symbols)
    # In the planes the I_pzz terms vanish identically.
    x, xd, b_, bd, y, yd, c, cd = STATE_SYMS
    M = plain(m.M, m.q, m.qd)
    F = plain(m.F, m.q, m.qd)
    for plane in ({y: 0, yd: 0, c: 0, cd: 0}, {x: 0, xd: 0, b_: 0, bd: 0}):
        Mp, Fp = M.subs(plane), F.subs(plane)
        dM = sp.simplify(sp.diff(Mp, d.I_pzz))
        dF = sp.simplify(sp.diff(Fp, d.I_pzz))
        assert dF == sp.zeros(4, 1)
        # the only I_pzz entry left is on the diagonal of the out-of-plane axle, which has no
        # forcing in the plane, so the accelerations do not depend on I_pzz
        assert all(dM[i, j] == 0 for i in range(4) for j in range(4) if i != j)


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_planar_reduction_is_1_15_symbolically(order, kane_models):
    """In the x-beta plane the coupled accelerations are exactly M1^{-1} b1 of (1.15)."""
    m = kane_models[order]
    x, xd, b_, bd, y, yd, c, cd = STATE_SYMS
    plane = {y: 0, yd: 0, c: 0, cd: 0, d.T_gamma: 0}
    M = plain(m.M, m.q, m.qd).subs(plane)
    F = plain(m.F, m.q, m.qd).subs(plane)
    idx = [0, 1]
    acc = M[idx, idx].LUsolve(F[idx, 0])
    assert all(sp.simplify(M[i, j]) == 0 for i in idx for j in (2, 3))
    (x1, xd1, b1_, bd1), M1, b1 = d.decoupled_system1()
    ref = M1.LUsolve(b1)
    assert sp.simplify(acc - ref) == sp.zeros(2, 1)


# ---------------------------------------------------------------------------------------------
# Sliding-mode output terms (ERRATA item 3)
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("axis", [1, 2])
def test_sliding_terms_reconstruct_output_second_derivative(axis):
    """s_dot - y_s_dd - lam y_s_d = -(y_dd + lam y_d) = h + P [pos_dd, ang_dd]."""
    (p, pd, a, ad, lam), yo, yod, P, h = d.sliding_output_terms(axis)
    t = me.dynamicsymbols._t
    pf, af = me.dynamicsymbols("pf af")
    sign = 1 if axis == 1 else -1
    y_t = pf * sp.cos(af) + sign * d.z_b * sp.sin(af)
    yd_t = y_t.diff(t)
    ydd_t = yd_t.diff(t)
    pdd, add = sp.symbols("pdd add")
    rep = {pf.diff(t, 2): pdd, af.diff(t, 2): add}
    rep1 = {pf.diff(t): pd, af.diff(t): ad}
    rep0 = {pf: p, af: a}
    ydd = ydd_t.subs(rep).subs(rep1).subs(rep0)
    yd_ = yd_t.subs(rep1).subs(rep0)
    assert sp.simplify(yod - yd_) == 0
    assert sp.simplify(yo - y_t.subs(rep0)) == 0
    lhs = h + P[0] * pdd + P[1] * add
    assert sp.simplify(lhs - (-(ydd + lam * yd_))) == 0
    # ERRATA item 3: no velocity-free "x sin(beta)" term in h
    assert sp.simplify(h.subs({pd: 0, ad: 0})) == 0
