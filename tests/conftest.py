"""Shared fixtures for the plant tests.

The sympy derivations are ``lru_cache``d inside :mod:`ballplate_cli.model.derivation`; the lambdified
reference functions built here are session-scoped so every test module reuses them.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from ballplate_cli.model import derivation as d
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.state import STATE_NAMES

AXLE_ORDERS = d.AXLE_ORDERS
STATE_SYMS = sp.symbols(STATE_NAMES)
U_SYMS = (d.T_beta, d.T_gamma)

# Sampling ranges of the random-state tests: plate-frame positions within the plate (|x|, |y|
# up to 0.25 m), angles up to 0.5 rad, rates up to a few rad/s (m/s), torques up to 1.33 N m.
POS_MAX, VEL_MAX, ANG_MAX, RATE_MAX, TORQUE_MAX = 0.25, 1.0, 0.5, 3.0, 1.33


def random_state(rng: np.random.Generator) -> np.ndarray:
    lim = np.array([POS_MAX, VEL_MAX, ANG_MAX, RATE_MAX] * 2)
    return rng.uniform(-lim, lim)


def random_input(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-TORQUE_MAX, TORQUE_MAX, size=2)


def plain(expr, q, qd):
    """Dynamic symbols -> the plain state symbols named as codegen names them (rates first)."""
    x, xd, b, bd, y, yd, c, cd = STATE_SYMS
    rep = {qd[0]: xd, qd[1]: bd, qd[2]: yd, qd[3]: cd}
    rep_q = {q[0]: x, q[1]: b, q[2]: y, q[3]: c}
    return expr.subs(rep).subs(rep_q)


class SymbolicCoupled:
    """Numeric evaluation of a sympy M(q) qdd = F model by lambdify + numpy.linalg.solve."""

    def __init__(self, M, F, q, qd):
        M = plain(M, q, qd)
        F = plain(F, q, qd)
        left = (M.free_symbols | F.free_symbols) - set(STATE_SYMS) - set(U_SYMS) - set(d.PARAM_SYMBOLS)
        assert not left, f"unexpected symbols left after substitution: {left}"
        args = [STATE_SYMS, U_SYMS, d.PARAM_SYMBOLS]
        self._M = sp.lambdify(args, M, modules="numpy", cse=True)
        self._F = sp.lambdify(args, F, modules="numpy", cse=True)

    def accelerations(self, s, u, pvec):
        """[x_dd, beta_dd, y_dd, gamma_dd]."""
        M = np.asarray(self._M(s, u, pvec), dtype=float)
        F = np.asarray(self._F(s, u, pvec), dtype=float).reshape(4)
        return np.linalg.solve(M, F)


#: The test files that derive the model symbolically (the benchmark's sympy baseline too): one
#: pytest-xdist worker runs them all, so the (lru_cached) derivations are done once, not once per
#: worker. They are scheduled first: while one worker derives, the other compiles the kernels
#: (on a fresh clone both workers would otherwise start with tests that wait for one compile).
SYMBOLIC_FILES = ("tests/test_derivation.py", "tests/test_codegen.py", "tests/test_params.py",
                  "tests/test_bench.py")


def pytest_collection_modifyitems(session, config, items):
    """The benchmark's tests after the other symbolic files' (same order in every worker): the
    unit then starts with sympy only, and reaches the compiled kernels once the other worker
    has compiled them."""
    files = [it.nodeid.split("::")[0] for it in items]
    last = max((k for k, f in enumerate(files) if f in SYMBOLIC_FILES[:-1]), default=None)
    if last is not None:
        rank = {id(it): last + 0.5 if f == SYMBOLIC_FILES[-1] else k
                for k, (it, f) in enumerate(zip(items, files))}
        items.sort(key=lambda it: rank[id(it)])


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadfile`` with the symbolic test files as one unit, sent out first (see
    :data:`SYMBOLIC_FILES`)."""
    if config.getoption("dist") != "loadfile":
        return None
    from collections import OrderedDict

    from xdist.scheduler import LoadFileScheduling

    class SymbolicFirst(OrderedDict):
        def __setitem__(self, key, value):
            super().__setitem__(key, value)
            if key == SYMBOLIC_FILES[0]:
                self.move_to_end(key, last=False)

    class SymbolicFilesTogether(LoadFileScheduling):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.workqueue = SymbolicFirst()

        def _split_scope(self, nodeid: str) -> str:
            scope = super()._split_scope(nodeid)
            return SYMBOLIC_FILES[0] if scope in SYMBOLIC_FILES else scope

    return SymbolicFilesTogether(config, log)


@pytest.fixture(scope="session")
def params() -> PlantParameters:
    return PlantParameters()


@pytest.fixture(scope="session")
def kane_models():
    """{axle_order: CoupledModel} by Kane's method."""
    return {o: d.derive_coupled_kane(o) for o in AXLE_ORDERS}


@pytest.fixture(scope="session")
def kane_numeric(kane_models):
    """{axle_order: SymbolicCoupled} of the Kane model."""
    return {o: SymbolicCoupled(m.M, m.F, m.q, m.qd) for o, m in kane_models.items()}


@pytest.fixture(scope="session")
def newton_euler_numeric(kane_models):
    """{axle_order: SymbolicCoupled} of the independent Newton-Euler model."""
    out = {}
    for o, m in kane_models.items():
        M, F = d.derive_coupled_newton_euler(o)
        out[o] = SymbolicCoupled(M, F, m.q, m.qd)
    return out


@pytest.fixture(scope="session")
def linear_coupled_sym():
    """{axle_order: (A, B)} symbolic Jacobians of the coupled model."""
    return {o: d.linearize_coupled(o) for o in AXLE_ORDERS}

