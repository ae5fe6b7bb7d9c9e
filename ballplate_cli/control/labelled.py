"""Labelled views of the linear plant model (1.20) and of a controller's gains and poles.

:func:`linear_model` gives A and B as pandas DataFrames indexed and labelled by the state names
of (1.2) and the inputs (1.3); :func:`controller_gains` the per-axis gain rows K1, K2 as Series
labelled by the components of the augmented per-axis state they multiply, with the closed-loop
poles of each axis; :meth:`LinearModel.to_state_space` the plant as a python-control
``StateSpace``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ballplate_cli.control.lqr import AUGMENTED_MODEL, closed_loop_poles, design_gains
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import linear_matrices
from ballplate_cli.model.state import STATE_NAMES

#: Plant inputs (1.3), the u-joint torques [N m].
INPUT_NAMES = ("T_beta", "T_gamma")


def sorted_eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``A`` sorted by real part, then imaginary part (as ``model --json``)."""
    ev = np.linalg.eigvals(A)
    return ev[np.lexsort((ev.imag, ev.real))]


def gain_components(kind: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names of the 5 components each gain row multiplies, for axis 1 (K1) and axis 2 (K2).

    ``integral`` (3.4): T_i = -K_i [int e_p, e_p, e_p_dot, theta, theta_dot];
    ``feedforward``/``feedforward_off`` (3.33): T_i = T_hat_i + K_i [int e_p, e_p, e_p_dot,
    e_theta, e_theta_dot]; e = setpoint minus response (Table 3.1).
    """
    if AUGMENTED_MODEL.get(kind) is None:
        from ballplate_cli.control import registry

        raise ValueError(f"{kind!r} has no gain rows; linear-gain controllers: "
                         f"{', '.join(registry.linear_gain_kinds())}")
    out = []
    for p, th in (("x", "beta"), ("y", "gamma")):
        if AUGMENTED_MODEL[kind] == "integral":
            out.append((f"int_e_{p}", f"e_{p}", f"e_{p}_dot", th, f"{th}_dot"))
        else:
            out.append((f"int_e_{p}", f"e_{p}", f"e_{p}_dot", f"e_{th}", f"e_{th}_dot"))
    return out[0], out[1]


@dataclass(frozen=True)
class LinearModel:
    """The linearized plant x_dot = A x + B u at the origin, (1.20), labelled.

    Attributes
    ----------
    A : pandas.DataFrame
        8 x 8, index and columns :data:`~ballplate_cli.model.state.STATE_NAMES` (row =
        derivative of that state) [1/s ...].
    B : pandas.DataFrame
        8 x 2, index :data:`~ballplate_cli.model.state.STATE_NAMES`, columns :data:`INPUT_NAMES`.
    params : PlantParameters
    axle_order : str
    """

    A: pd.DataFrame
    B: pd.DataFrame
    params: PlantParameters
    axle_order: str

    @property
    def eigenvalues(self) -> np.ndarray:
        """Open-loop eigenvalues of A [1/s], sorted by real then imaginary part."""
        return sorted_eigenvalues(self.A.to_numpy())

    def to_state_space(self):
        """The plant as ``control.StateSpace`` with C = I (outputs = states), D = 0."""
        import control

        return control.ss(self.A.to_numpy(), self.B.to_numpy(), np.eye(8), np.zeros((8, 2)),
                          states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                          outputs=list(STATE_NAMES), name="ballplate_linear")


@dataclass(frozen=True)
class ControllerGains:
    """A linear-gain controller's rows and its closed-loop poles (per-axis augmented model).

    Attributes
    ----------
    kind : str
    K1, K2 : pandas.Series
        Gain rows of axis 1 (T_beta, x-beta) and axis 2 (T_gamma, y-gamma), labelled by
        :func:`gain_components`; units N m per unit of the component.
    source : str
        ``"lqr"`` (designed from Q, R) or ``"explicit"``.
    poles_axis1, poles_axis2 : numpy.ndarray
        Eigenvalues of A_a - B_a K of each axis [1/s], sorted (3.7)/(3.39).
    """

    kind: str
    K1: pd.Series
    K2: pd.Series
    source: str
    poles_axis1: np.ndarray
    poles_axis2: np.ndarray

    @property
    def table(self) -> pd.DataFrame:
        """Both rows, index ``K1``, ``K2``; columns the axis-neutral component names."""
        absolute = AUGMENTED_MODEL.get(self.kind) == "integral"  # regulates the angle to zero
        cols = ["int_e_p", "e_p", "e_p_dot",
                "theta" if absolute else "e_theta",
                "theta_dot" if absolute else "e_theta_dot"]
        return pd.DataFrame([self.K1.to_numpy(), self.K2.to_numpy()], index=["K1", "K2"],
                            columns=cols)


def linear_model(params: PlantParameters | None = None, axle_order: str = "beta_outer") -> LinearModel:
    """Labelled A, B of (1.20) for ``params`` (Table 1.1 defaults when ``None``)."""
    params = params or PlantParameters()
    A, B = linear_matrices(params, axle_order)
    return LinearModel(pd.DataFrame(A, index=list(STATE_NAMES), columns=list(STATE_NAMES)),
                       pd.DataFrame(B, index=list(STATE_NAMES), columns=list(INPUT_NAMES)),
                       params, axle_order)


def controller_gains(kind: str, params: PlantParameters | None = None, Q=None, R=None, K1=None,
                     K2=None, axle_order: str = "beta_outer") -> ControllerGains:
    """Gains (LQR from Q (3.14), R (3.15) unless explicit) and closed-loop poles, labelled."""
    names1, names2 = gain_components(kind)
    gains = design_gains(kind, params, Q=Q, R=R, K1=K1, K2=K2, axle_order=axle_order)
    p1, p2 = closed_loop_poles(kind, gains, params, axle_order)
    return ControllerGains(kind, pd.Series(gains.K1, index=list(names1), name="K1"),
                           pd.Series(gains.K2, index=list(names2), name="K2"), gains.source,
                           p1[np.lexsort((p1.imag, p1.real))], p2[np.lexsort((p2.imag, p2.real))])
