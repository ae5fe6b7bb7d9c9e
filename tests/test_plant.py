"""Numeric plant (ballplate_cli.model.plant): linearization, planar reductions, energy, symmetries.

Printed values of the thesis appear here only as *test references*; the library derives them.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import AXLE_ORDERS, random_input, random_state
from scipy.integrate import solve_ivp

from ballplate_cli.model import plant
from ballplate_cli.model.params import PlantParameters

# (1.20) as printed (its A has a spurious ninth column of zeros, dropped here).
A_PRINTED = np.zeros((8, 8))
A_PRINTED[0, 1] = A_PRINTED[2, 3] = A_PRINTED[4, 5] = A_PRINTED[6, 7] = 1.0
A_PRINTED[1, 0], A_PRINTED[1, 2] = -1.8786, 4.1026
A_PRINTED[3, 0], A_PRINTED[3, 2] = 20.2622, 31.3281
A_PRINTED[5, 4], A_PRINTED[5, 6] = -1.8786, -4.1026
A_PRINTED[7, 4], A_PRINTED[7, 6] = -20.2622, 31.3281
B_PRINTED = np.zeros((8, 2))
B_PRINTED[1, 0], B_PRINTED[3, 0] = -0.8511, 9.1798
B_PRINTED[5, 1], B_PRINTED[7, 1] = 0.8511, 9.1798

# ERRATA "facts that do hold": the same entries from the Table 1.1 values, to 4 decimals.
ERRATA_VALUES = {"A10": -1.8791, "A12": 4.1035, "B10": -0.8513,
                 "A30": 20.2674, "A32": 31.3176, "B30": 9.1822}

ACC = [1, 3, 5, 7]  # indices of x_dd, beta_dd, y_dd, gamma_dd in ds/dt


def _acc(model, s, u, p, order):
    return plant.rhs(model, s, u, p, order)[ACC]


# ---------------------------------------------------------------------------------------------
# 1. Linearization at the origin vs (1.20) and the ERRATA values
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_linear_matrices_match_printed_1_20(order, params):
    A, B = plant.linear_matrices(params, order)
    assert A.shape == (8, 8) and B.shape == (8, 2)
    for ref, got in ((A_PRINTED, A), (B_PRINTED, B)):
        nz = ref != 0
        rel = np.abs(got[nz] - ref[nz]) / np.abs(ref[nz])
        assert rel.max() < 5e-4, rel.max()
        assert np.abs(got[~nz]).max() < 1e-12
    # The sign pattern of (1.20) (ERRATA item 6: x_dd responds negatively to +T_beta).
    np.testing.assert_array_equal(np.sign(A), np.sign(A_PRINTED))
    np.testing.assert_array_equal(np.sign(B), np.sign(B_PRINTED))


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_linear_matrices_match_errata_values(order, params):
    A, B = plant.linear_matrices(params, order)
    got = {"A10": A[1, 0], "A12": A[1, 2], "B10": B[1, 0],
           "A30": A[3, 0], "A32": A[3, 2], "B30": B[3, 0]}
    for k, v in ERRATA_VALUES.items():
        assert abs(got[k] - v) < 1e-4, (k, got[k], v)
    # System 2 is the mirror of system 1 (1.24).
    np.testing.assert_allclose(A[5, [4, 6]], [A[1, 0], -A[1, 2]], rtol=1e-14)
    np.testing.assert_allclose(A[7, [4, 6]], [-A[3, 0], A[3, 2]], rtol=1e-14)
    np.testing.assert_allclose(B[[5, 7], 1], [-B[1, 0], B[3, 0]], rtol=1e-14)


def test_linear_matrices_follow_parameters():
    """The Jacobian is evaluated at the given parameters (not frozen at Table 1.1)."""
    A0, B0 = plant.linear_matrices(PlantParameters())
    A1, B1 = plant.linear_matrices(PlantParameters(m_p=5.0))
    assert abs(A1[3, 2] - A0[3, 2]) > 1.0
    assert abs(B1[3, 0] - B0[3, 0]) > 0.1


def test_axis_matrices_are_blocks(params):
    A, B = plant.linear_matrices(params)
    A1, B1, A2, B2 = plant.axis_matrices(params)
    np.testing.assert_array_equal(A1, A[:4, :4])
    np.testing.assert_array_equal(A2, A[4:, 4:])
    np.testing.assert_array_equal(B1, B[:4, 0])
    np.testing.assert_array_equal(B2, B[4:, 1])
    assert abs(B1[1] - (-0.8511)) / 0.8511 < 5e-4  # (1.23), ERRATA item 6


# ---------------------------------------------------------------------------------------------
# 2. Finite-difference Jacobians of the numeric right-hand sides equal the linear model
# ---------------------------------------------------------------------------------------------

def _fd_jacobian(model, order, params, h=1e-6):
    s0 = np.zeros(8)
    u0 = np.zeros(2)
    A = np.empty((8, 8))
    B = np.empty((8, 2))
    for j in range(8):
        e = np.zeros(8)
        e[j] = h
        A[:, j] = (plant.rhs(model, s0 + e, u0, params, order)
                   - plant.rhs(model, s0 - e, u0, params, order)) / (2 * h)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        B[:, j] = (plant.rhs(model, s0, u0 + e, params, order)
                   - plant.rhs(model, s0, u0 - e, params, order)) / (2 * h)
    return A, B


@pytest.mark.parametrize("order", AXLE_ORDERS)
@pytest.mark.parametrize("model", ["decoupled", "coupled"])
def test_finite_difference_jacobian_equals_linear_matrices(model, order, params):
    A, B = plant.linear_matrices(params, order)
    Afd, Bfd = _fd_jacobian(model, order, params)
    np.testing.assert_allclose(Afd, A, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(Bfd, B, rtol=1e-7, atol=1e-7)
    # origin is an equilibrium of every model
    assert np.abs(plant.rhs(model, np.zeros(8), np.zeros(2), params, order)).max() == 0.0


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_linear_model_rhs_is_A_s_plus_B_u(order, params):
    rng = np.random.default_rng(11)
    A, B = plant.linear_matrices(params, order)
    for _ in range(20):
        s, u = random_state(rng), random_input(rng)
        np.testing.assert_allclose(plant.rhs("linear", s, u, params, order), A @ s + B @ u,
                                   rtol=1e-13, atol=1e-13)


def test_rhs_rejects_unknown_model():
    with pytest.raises(ValueError, match="unknown plant model"):
        plant.rhs("quadratic", np.zeros(8), np.zeros(2))


# ---------------------------------------------------------------------------------------------
# 3. Planar reductions: the coupled model in a coordinate plane is the decoupled (1.15)/(1.16)
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
@pytest.mark.parametrize("axis", [1, 2])
def test_coupled_equals_decoupled_in_planes(axis, order, params):
    rng = np.random.default_rng(100 + axis)
    own = [0, 1, 2, 3] if axis == 1 else [4, 5, 6, 7]
    other = [4, 5, 6, 7] if axis == 1 else [0, 1, 2, 3]
    for _ in range(200):
        s = random_state(rng)
        s[other] = 0.0
        u = random_input(rng)
        u[2 - axis] = 0.0  # the other axle's torque
        ds = plant.rhs("coupled", s, u, params, order)
        ref = np.empty(2)
        if axis == 1:
            plant.decoupled_axis1(s[0], s[1], s[2], s[3], u[0], params.vector(), ref)
        else:
            plant.decoupled_axis2(s[4], s[5], s[6], s[7], u[1], params.vector(), ref)
        np.testing.assert_allclose(ds[[own[1], own[3]]], ref, rtol=1e-10, atol=1e-12)
        assert np.abs(ds[[other[1], other[3]]]).max() < 1e-12
        # kinematic rows
        np.testing.assert_array_equal(ds[[0, 2, 4, 6]], s[[1, 3, 5, 7]])
        # and plant.rhs('decoupled') is (1.15)/(1.16)
        np.testing.assert_allclose(plant.rhs("decoupled", s, u, params, order), ds,
                                   rtol=1e-10, atol=1e-12)


def test_decoupled_axis1_matches_1_11_and_1_13(params):
    """Residuals of the printed moment equations (1.11), (1.13) vanish at the computed accelerations."""
    rng = np.random.default_rng(5)
    r_b, m_b, z_b, z_p, m_p, I_p, g = (params.r_b, params.m_b, params.z_b, params.z_p,
                                       params.m_p, params.I_p, params.g)
    out = np.empty(2)
    for _ in range(50):
        x, xd, b, bd = random_state(rng)[:4]
        T = random_input(rng)[0]
        plant.decoupled_axis1(x, xd, b, bd, T, params.vector(), out)
        xdd, bdd = out
        r11 = g * np.sin(b) - (7 * xdd / 5 + bdd * (z_b + 2 * r_b / 5) - bd**2 * x)
        r13 = (T + g * m_b * x * np.cos(b) + g * m_b * z_b * np.sin(b) + g * m_p * z_p * np.sin(b)
               - bdd * (m_b * x**2 + 2 * m_b * r_b**2 / 5 + I_p + m_b * z_b**2 + m_p * z_p**2)
               - xdd * (m_b * z_b + 2 * m_b * r_b / 5) - 2 * bd * m_b * x * xd)
        assert abs(r11) < 1e-12 and abs(r13) < 1e-12


def test_decoupled_axis2_matches_1_12_and_1_14(params):
    rng = np.random.default_rng(6)
    r_b, m_b, z_b, z_p, m_p, I_p, g = (params.r_b, params.m_b, params.z_b, params.z_p,
                                       params.m_p, params.I_p, params.g)
    out = np.empty(2)
    for _ in range(50):
        y, yd, c, cd = random_state(rng)[4:]
        T = random_input(rng)[1]
        plant.decoupled_axis2(y, yd, c, cd, T, params.vector(), out)
        ydd, cdd = out
        r12 = g * np.sin(c) - (-7 * ydd / 5 + cdd * (z_b + 2 * r_b / 5) + cd**2 * y)
        r14 = (T + g * m_b * z_b * np.sin(c) + g * m_p * z_p * np.sin(c) - g * m_b * y * np.cos(c)
               - cdd * (m_b * y**2 + 2 * m_b * r_b**2 / 5 + I_p + m_b * z_b**2 + m_p * z_p**2)
               - ydd * (-m_b * z_b - 2 * m_b * r_b / 5) - 2 * cd * m_b * y * yd)
        assert abs(r12) < 1e-12 and abs(r14) < 1e-12


# ---------------------------------------------------------------------------------------------
# 4. Energy
# ---------------------------------------------------------------------------------------------

S0 = np.array([0.05, 0.02, 0.05, -0.03, -0.04, 0.01, -0.04, 0.02])


def _integrate(order, params, u, t_end, events=None, n=401):
    sol = solve_ivp(lambda t, s: plant.rhs("coupled", s, u, params, order), (0.0, t_end), S0,
                    method="DOP853", rtol=1e-12, atol=1e-12, events=events,
                    t_eval=np.linspace(0.0, t_end, n))
    assert sol.status in (0, 1), sol.message
    E = np.array([plant.energy(s, params, order) for s in sol.y.T])
    return sol, E


def _kinetic(s, params, order):
    """Kinetic energy = E(s) - E(s with rates zeroed) (the potential depends on q only)."""
    s0 = np.array(s, dtype=float)
    s0[[1, 3, 5, 7]] = 0.0
    return plant.energy(s, params, order) - plant.energy(s0, params, order)


def _on_plate_and_upright(t, s):
    return min(0.25 - abs(s[0]), 0.25 - abs(s[4]), 0.5 - abs(s[2]), 0.5 - abs(s[6]))


_on_plate_and_upright.terminal = True


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_energy_conserved_while_ball_on_plate(order, params):
    """Zero torque, from a tilted moving off-centre state, until the plate passes 0.5 rad.

    The open-loop plant is unstable (eigenvalues +-5.80 1/s): with zero torque the top-heavy plate
    falls over within about half a second from any non-trivial state, so a *sane* zero-torque
    trajectory cannot last 10 s (see the 10 s test below for the long run).
    """
    sol, E = _integrate(order, params, np.zeros(2), 2.0, events=_on_plate_and_upright, n=2001)
    t_exit = sol.t_events[0][0]
    assert 0.3 < t_exit < 1.0
    KE = np.array([_kinetic(s, params, order) for s in sol.y.T])
    assert KE.max() > 0.05  # a genuinely nonlinear motion, not a near-rest one
    drift = np.abs(E - E[0]).max()
    assert drift / abs(E[0]) < 1e-7
    assert drift / KE.max() < 1e-7


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_energy_conserved_10s_zero_torque(order, params):
    """Zero torque for 10 s: the plate tumbles and the ball runs far off the plate (the model has
    no plate edge), yet the energy of the equations of motion must stay constant."""
    sol, E = _integrate(order, params, np.zeros(2), 10.0)
    assert sol.t[-1] == 10.0
    drift = np.abs(E - E[0]).max()
    assert drift / abs(E[0]) < 1e-7
    KE = np.array([_kinetic(s, params, order) for s in sol.y.T])
    assert drift / KE.max() < 1e-7


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_energy_not_conserved_with_constant_torque_but_work_balances(order, params):
    """Negative control: a constant torque does work T_beta*dbeta + T_gamma*dgamma."""
    u = np.array([0.3, -0.2])
    sol, E = _integrate(order, params, u, 2.0, events=_on_plate_and_upright, n=2001)
    assert sol.t[-1] > 0.2
    drift = np.abs(E - E[0]).max() / abs(E[0])
    assert drift > 1e-4
    W = u[0] * (sol.y[2] - S0[2]) + u[1] * (sol.y[6] - S0[6])
    balance = np.abs(E - E[0] - W).max() / abs(E[0])
    assert balance < 1e-7


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_power_balance_at_random_states(order, params):
    """dE/dt = grad E . f(s, u) = T_beta beta_dot + T_gamma gamma_dot, pointwise."""
    rng = np.random.default_rng(21)
    h = 1e-6
    for _ in range(30):
        s, u = random_state(rng), random_input(rng)
        grad = np.empty(8)
        for j in range(8):
            e = np.zeros(8)
            e[j] = h
            grad[j] = (plant.energy(s + e, params, order) - plant.energy(s - e, params, order)) / (2 * h)
        f = plant.rhs("coupled", s, u, params, order)
        dEdt = grad @ f
        power = u[0] * s[3] + u[1] * s[7]
        scale = np.abs(grad * f).sum()
        assert abs(dEdt - power) < 1e-7 * scale, (dEdt, power, scale)


def test_energy_at_rest_is_potential(params):
    """E at the origin at rest = g (m_p z_p + m_b z_b); tilting the upright plate lowers it."""
    E0 = plant.energy(np.zeros(8), params)
    assert E0 == pytest.approx(params.g * (params.m_p * params.z_p + params.m_b * params.z_b), rel=1e-14)
    s = np.zeros(8)
    s[2] = 0.1
    assert plant.energy(s, params) == pytest.approx(E0 * np.cos(0.1), rel=1e-14)


# ---------------------------------------------------------------------------------------------
# 5. Mirror symmetries
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
@pytest.mark.parametrize("model", ["coupled", "decoupled"])
def test_mirror_symmetries(model, order, params):
    rng = np.random.default_rng(31)
    flip1 = np.array([-1, -1, -1, -1, 1, 1, 1, 1.0])
    flip2 = flip1[::-1].copy()
    for _ in range(100):
        s, u = random_state(rng), random_input(rng)
        a = _acc(model, s, u, params, order)
        a1 = _acc(model, s * flip1, u * [-1, 1], params, order)
        np.testing.assert_allclose(a1, a * [-1, -1, 1, 1], rtol=1e-11, atol=1e-12)
        a2 = _acc(model, s * flip2, u * [1, -1], params, order)
        np.testing.assert_allclose(a2, a * [1, 1, -1, -1], rtol=1e-11, atol=1e-12)


def test_axle_orders_differ_off_planes(params):
    """Which axle is base-fixed matters away from the coordinate planes (the option is not
    cosmetic), although both orders share the planar reductions and the linearization."""
    rng = np.random.default_rng(41)
    for _ in range(50):
        s, u = random_state(rng), random_input(rng)
        a = _acc("coupled", s, u, params, "beta_outer")
        b = _acc("coupled", s, u, params, "gamma_outer")
        assert np.abs(a - b).max() > 1e-6


# ---------------------------------------------------------------------------------------------
# 9. ERRATA item 7: I_pzz enters the coupled model only
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_I_pzz_matters_in_coupled_model(order, params):
    other = params.replace(I_pzz=5 * params.I_pzz_value)
    s = np.array([0.1, 0.2, 0.2, 1.5, -0.1, -0.2, -0.2, 1.5])
    u = np.array([0.4, -0.3])
    a = _acc("coupled", s, u, params, order)
    b = _acc("coupled", s, u, other, order)
    assert np.abs(a - b).max() > 1e-3 * np.abs(a).max()
    # energy too: the normal spin rate is -beta_dot sin(gamma) (beta_outer) / gamma_dot sin(beta)
    wn = -s[3] * np.sin(s[6]) if order == "beta_outer" else s[7] * np.sin(s[2])
    dE = plant.energy(s, other, order) - plant.energy(s, params, order)
    assert dE == pytest.approx(0.5 * (other.I_pzz_value - params.I_pzz_value) * wn**2, rel=1e-10)


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_I_pzz_irrelevant_in_planes_decoupled_and_linear(order, params):
    other = params.replace(I_pzz=5 * params.I_pzz_value)
    rng = np.random.default_rng(51)
    for _ in range(50):
        s, u = random_state(rng), random_input(rng)
        np.testing.assert_array_equal(plant.rhs("decoupled", s, u, params, order),
                                      plant.rhs("decoupled", s, u, other, order))
        for plane, k in (([4, 5, 6, 7], 1), ([0, 1, 2, 3], 0)):
            sp_, up = s.copy(), u.copy()
            sp_[plane] = 0.0
            up[k] = 0.0
            np.testing.assert_allclose(plant.rhs("coupled", sp_, up, params, order),
                                       plant.rhs("coupled", sp_, up, other, order),
                                       rtol=1e-12, atol=1e-13)
    A0, B0 = plant.linear_matrices(params, order)
    A1, B1 = plant.linear_matrices(other, order)
    np.testing.assert_array_equal(A0, A1)
    np.testing.assert_array_equal(B0, B1)


# ---------------------------------------------------------------------------------------------
# Coupling matters away from the planes
# ---------------------------------------------------------------------------------------------

def _coupled_vs_decoupled(order, params, torques):
    worst = np.zeros(4)
    for sb in (1, -1):
        for sg in (1, -1):
            for sx in (1, -1):
                for sy in (1, -1):
                    s = np.array([0.1 * sx, 0.1, 0.2 * sb, 0.5, 0.1 * sy, -0.1, 0.2 * sg, 0.5])
                    for u in torques:
                        a = _acc("coupled", s, u, params, order)
                        b = _acc("decoupled", s, u, params, order)
                        worst = np.maximum(worst, np.abs(a - b) / np.maximum(np.abs(a), np.abs(b)))
    return worst


@pytest.mark.parametrize("order", AXLE_ORDERS)
def test_coupling_matters_at_0_2_rad(order, params):
    """At |beta| = |gamma| = 0.2 rad, ball 0.1 m off-centre, the coupled accelerations differ
    from the decoupled ones by several per cent in every component (zero torque)."""
    worst = _coupled_vs_decoupled(order, params, [np.zeros(2)])
    assert worst.min() > 1e-2, worst
    # ... while near the origin they agree to first order
    s = 1e-4 * np.array([1, 1, 2, 5, 1, -1, 2, 5])
    a = _acc("coupled", s, np.zeros(2), params, order)
    b = _acc("decoupled", s, np.zeros(2), params, order)
    assert np.abs(a - b).max() < 1e-5 * np.abs(a).max()


@pytest.mark.parametrize("model", ["coupled", "decoupled", "linear"])
@pytest.mark.parametrize("axle_order", AXLE_ORDERS)
def test_each_model_component_computes_what_thesis_plant_computes(model, axle_order):
    """The loop's plant slot gets the model's own function (so a loop compiles one model, not
    four); on the same parameter vector it must give thesis_plant's derivative bit for bit."""
    import importlib

    from ballplate_cli.loop.scenario import make_scenario

    module, _, name = plant.PLANT_COMPONENTS[(model, axle_order)].partition(":")
    component = getattr(importlib.import_module(module), name)
    pp = plant.plant_vector(model, PlantParameters(), axle_order)
    rng = np.random.default_rng(7)
    for _ in range(50):
        x, u = random_state(rng), random_input(rng)
        want, got = np.empty(8), np.empty(8)
        plant.thesis_plant(x, u, pp, want)
        component(x, u, pp, got)
        assert np.array_equal(want, got)
    scn = make_scenario(kind="feedforward", model=model, axle_order=axle_order, period=6.0)
    assert scn.slots().plant == plant.PLANT_COMPONENTS[(model, axle_order)]


def test_inverse_torques_give_back_the_torques_of_the_models_own_motion():
    """The forward model (coupled right-hand side) and its inverse dynamics agree: at random
    states and torques, the accelerations the model gives need exactly those axle torques and no
    force on the ball's rows; another plant needs other torques for the same motion."""
    from ballplate_cli.model.plant import inverse_torques, rhs

    rng = np.random.default_rng(4)
    P0 = PlantParameters()
    for axle in ("beta_outer", "gamma_outer"):
        X = rng.normal(scale=[0.1, 0.3, 0.2, 1.0, 0.1, 0.3, 0.2, 1.0], size=(30, 8))
        U = rng.uniform(-1.33, 1.33, size=(30, 2))
        acc = np.array([rhs("coupled", x, u, P0, axle)[[1, 3, 5, 7]] for x, u in zip(X, U)])
        tau = inverse_torques(P0, X, acc, axle)
        np.testing.assert_allclose(tau[:, [1, 3]], U, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tau[:, [0, 2]], 0.0, atol=1e-12)
        heavier = inverse_torques(P0.replace(I_p=1.1 * P0.I_p), X, acc, axle)
        assert np.max(np.abs(heavier[:, [1, 3]] - U)) > 1e-3
