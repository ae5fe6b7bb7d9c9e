"""Shipped generated numeric code (ballplate_cli.model._generated via ballplate_cli.model.plant) equals a
fresh symbolic derivation, and the generated file is reproducible."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import AXLE_ORDERS, STATE_SYMS, U_SYMS, plain, random_input, random_state

from ballplate_cli.model import codegen, plant
from ballplate_cli.model import derivation as d
from ballplate_cli.model.plant import AXLE_CODES

ARGS_S = [STATE_SYMS, d.PARAM_SYMBOLS]


@pytest.fixture(scope="module")
def pvec(params):
    # a non-default I_pzz so that a mix-up of the I_p / I_pzz slots would show
    return params.replace(I_pzz=0.123).vector()


def test_generated_file_is_reproducible():
    """codegen.generate_source() reproduces the shipped _generated/plant_code.py exactly."""
    src = codegen.generate_source()
    shipped = codegen.GENERATED_FILE.read_text()
    assert src == shipped
    compile(src, str(codegen.GENERATED_FILE), "exec")


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_rhs_equals_symbolic_kane(order, kane_numeric, pvec, params):
    rng = np.random.default_rng(71)
    p = params.replace(I_pzz=0.123)
    for _ in range(100):
        s, u = random_state(rng), random_input(rng)
        ref = kane_numeric[order].accelerations(s, u, pvec)
        got = plant.rhs("coupled", s, u, p, order)
        np.testing.assert_allclose(got[[1, 3, 5, 7]], ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(got[[0, 2, 4, 6]], s[[1, 3, 5, 7]])


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_energy_equals_symbolic(order, kane_models, pvec, params):
    m = kane_models[order]
    f = sp.lambdify(ARGS_S, plain(m.energy, m.q, m.qd), modules="numpy")
    p = params.replace(I_pzz=0.123)
    rng = np.random.default_rng(72)
    for _ in range(50):
        s = random_state(rng)
        assert plant.energy(s, p, order) == pytest.approx(float(f(s, pvec)), rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_ball_global_equals_symbolic(order, kane_models, pvec):
    m = kane_models[order]
    pos = sp.lambdify(ARGS_S, plain(m.ball_global, m.q, m.qd), modules="numpy")
    vel = sp.lambdify(ARGS_S, plain(m.ball_global_rate, m.q, m.qd), modules="numpy")
    rng = np.random.default_rng(73)
    out = np.empty(4)
    for _ in range(50):
        s = random_state(rng)
        plant.ball_global(s, pvec, AXLE_CODES[order], out)
        P = np.asarray(pos(s, pvec), dtype=float).ravel()
        V = np.asarray(vel(s, pvec), dtype=float).ravel()
        np.testing.assert_allclose(out, [P[0], P[1], V[0], V[1]], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_ball_global_geometry(order, params):
    """Independent check: at gamma = 0 the ball centre is R_y(beta) [x, y, z_b]."""
    out = np.empty(4)
    x, y, b = 0.1, -0.05, 0.3
    s = np.array([x, 0, b, 0, y, 0, 0, 0.0])
    plant.ball_global(s, params.vector(), AXLE_CODES[order], out)
    np.testing.assert_allclose(out[:2], [x * np.cos(b) + params.z_b * np.sin(b), y], rtol=1e-14)
    # rate at the origin pose is just the plate-frame velocity plus z_b times the tilt rates
    s = np.array([0, 0.2, 0, 0.5, 0, -0.1, 0, 0.7])
    plant.ball_global(s, params.vector(), AXLE_CODES[order], out)
    np.testing.assert_allclose(out[2:], [0.2 + params.z_b * 0.5, -0.1 - params.z_b * 0.7],
                               rtol=1e-14)


@pytest.mark.parametrize("axis", [1, 2])
def test_sliding_terms_equal_symbolic(axis, pvec):
    (p_, pd, a, ad, lam), yo, yod, P, h = d.sliding_output_terms(axis)
    args = [(p_, pd, a, ad, lam), d.PARAM_SYMBOLS]
    f = sp.lambdify(args, [P[0], P[1], h, yo, yod], modules="numpy")
    fn = plant.sliding_terms_axis1 if axis == 1 else plant.sliding_terms_axis2
    rng = np.random.default_rng(74 + axis)
    out = np.empty(5)
    for _ in range(50):
        v = rng.uniform([-0.25, -1, -0.5, -3, 0.5], [0.25, 1, 0.5, 3, 10])
        fn(v[0], v[1], v[2], v[3], v[4], pvec, out)
        ref = np.array(f(tuple(v), pvec), dtype=float)
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-14)
    # y1 = x cos(beta) + z_b sin(beta) (3.19); y2 its mirror
    fn(0.1, 0.0, 0.2, 0.0, 1.0, pvec, out)
    sign = 1 if axis == 1 else -1
    assert out[3] == pytest.approx(0.1 * np.cos(0.2) + sign * pvec[2] * np.sin(0.2), rel=1e-14)


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_linear_matrices_equal_symbolic(order, linear_coupled_sym, params):
    A, B = linear_coupled_sym[order]
    fA = sp.lambdify([d.PARAM_SYMBOLS], A, modules="numpy")
    fB = sp.lambdify([d.PARAM_SYMBOLS], B, modules="numpy")
    for p in (params, params.replace(m_b=0.3, z_b=0.1, I_p=0.05, g=9.80665)):
        An, Bn = plant.linear_matrices(p, order)
        np.testing.assert_allclose(An, np.array(fA(p.vector()), dtype=float), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(Bn, np.array(fB(p.vector()), dtype=float), rtol=1e-13, atol=1e-15)


def test_generated_code_uses_only_known_symbols(kane_models):
    """Nothing but state, input and parameter symbols survives the dynamic-symbol substitution."""
    allowed = set(STATE_SYMS) | set(U_SYMS) | set(d.PARAM_SYMBOLS)
    for m in kane_models.values():
        for expr in (m.M, m.F, m.energy, m.ball_global, m.ball_global_rate):
            rep, rep_q = codegen._plain(m)
            e = codegen._sub(expr, rep, rep_q)
            assert e.free_symbols <= allowed
            assert not e.atoms(sp.Derivative)
