"""CasADi expressions of the plant models, built from the same generated code as the numba plant.

The coupled model's generated function ``coupled_mass_forcing_*`` (M(q) q_dd = F(q, q_dot, u),
(1.1)) is plain Python using ``sin``, ``cos``, ``sqrt`` from :mod:`math`; re-binding those globals
to CasADi's gives the symbolic M and F without a second derivation. The linear model (1.19) uses
A and B from :func:`ballplate_cli.model.plant.linear_matrices`.
"""

from __future__ import annotations

import builtins
import types

import casadi as ca

from ballplate_cli.model._generated import plant_code as gen
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import linear_matrices


class _Sink:
    """Receives ``M[i, j] = ...`` / ``F[i] = ...`` assignments from the generated code."""

    def __init__(self):
        self.items = {}

    def __setitem__(self, key, value):
        self.items[key] = value


def _casadi_version(fn):
    glb = {"sin": ca.sin, "cos": ca.cos, "sqrt": ca.sqrt, "__builtins__": builtins}
    return types.FunctionType(fn.__code__, glb, fn.__name__)


_MF = {"beta_outer": _casadi_version(gen.coupled_mass_forcing_beta_outer),
       "gamma_outer": _casadi_version(gen.coupled_mass_forcing_gamma_outer)}


def implicit_residual(model: str, params: PlantParameters, axle_order: str) -> ca.Function:
    """CasADi function r(s[8], u[2], q_dd[4]) of the implicit dynamics, zero on the model.

    Coupled: r = M(q) q_dd - F(q, q_dot, u) of (1.1), q = [x, beta, y, gamma] (no matrix
    inverse, so the expressions and their derivatives stay small). Linear: r = q_dd - rows
    (x_dd, beta_dd, y_dd, gamma_dd) of A s + B u.
    """
    s = ca.SX.sym("s", 8)
    u = ca.SX.sym("u", 2)
    qdd = ca.SX.sym("qdd", 4)
    if model == "linear":
        A, B = linear_matrices(params, axle_order)
        acc = (ca.mtimes(ca.DM(A), s) + ca.mtimes(ca.DM(B), u))[[1, 3, 5, 7]]
        res = qdd - acc
    elif model == "coupled":
        M, F = _Sink(), _Sink()
        _MF[axle_order](s, u, ca.DM(params.vector()), M, F)
        Mm = ca.vertcat(*[ca.horzcat(*[M.items[(i, j)] for j in range(4)]) for i in range(4)])
        Fv = ca.vertcat(*[F.items[i] for i in range(4)])
        res = ca.mtimes(Mm, qdd) - Fv
    else:
        raise ValueError(f"unknown design model {model!r}")
    return ca.Function("implicit", [s, u, qdd], [res])
