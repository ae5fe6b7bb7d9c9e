"""The coupled model linearised along the planned orbit, and its periodic Riccati solution.

Everything here runs once per design (Python, with a few compiled helpers) and produces the
per-phase tables the online controller indexes:

* :func:`linearise` - A(t) = df/ds and B(t) = df/du of the coupled model (1.1) (or the linear
  model (1.19)-(1.20)) at a point of the orbit, by central differences of the compiled
  right-hand side;
* :func:`discretise_orbit` - the zero-order-hold discretisation over M sample phases of one
  period, A_k = expm(A(t_k + h/2) h), B_k = int_0^h expm(A s) ds B (the matrix exponential of the
  augmented matrix [[A, B], [0, 0]] h, linearised at the middle of each step);
* :func:`periodic_riccati` - the discrete Riccati recursion iterated backwards over periods
  until periodic, P_k = Q + A_k' P_{k+1} (A_k - B_k K_k), K_k = (R + B_k' P_{k+1} B_k)^{-1}
  B_k' P_{k+1} A_k with P_M = P_0 (Bittanti, Colaneri & De Nicolao, "The periodic Riccati
  equation", 1991);
* :func:`floquet_multipliers` - eigenvalues of the closed-loop monodromy matrix
  Phi = prod_k (A_k - B_k K_k) over one period (stable iff all |mu| < 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit

from ballplate_cli.control.optimal_tracking.table import reference_at
from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import AXLE_CODES, WS_SIZE, coupled_rhs_ws, linear_matrices


@njit(cache=True)
def _jacobian(s, u, p, axle, A, B):
    """Central differences of the coupled right-hand side (1.1) at (s, u) into A (8x8), B (8x2)."""
    ws = np.empty(WS_SIZE)
    fp = np.empty(8)
    fm = np.empty(8)
    sp = s.copy()
    up = u.copy()
    for j in range(8):
        h = 1e-6 * max(1.0, abs(s[j]))
        sp[j] = s[j] + h
        coupled_rhs_ws(sp, u, p, axle, fp, ws)
        sp[j] = s[j] - h
        coupled_rhs_ws(sp, u, p, axle, fm, ws)
        sp[j] = s[j]
        for i in range(8):
            A[i, j] = (fp[i] - fm[i]) / (2 * h)
    for j in range(2):
        h = 1e-6 * max(1.0, abs(u[j]))
        up[j] = u[j] + h
        coupled_rhs_ws(s, up, p, axle, fp, ws)
        up[j] = u[j] - h
        coupled_rhs_ws(s, up, p, axle, fm, ws)
        up[j] = u[j]
        for i in range(8):
            B[i, j] = (fp[i] - fm[i]) / (2 * h)


def linearise(state, torque, params: PlantParameters, axle_order: str = "beta_outer",
              model: str = "coupled") -> tuple[np.ndarray, np.ndarray]:
    """A = df/ds (8x8) [SI] and B = df/du (8x2) [SI / (N m)] of the design model at (s, u).

    Parameters
    ----------
    state : array_like (8,)
        State (1.2) [m, m/s, rad, rad/s per axis].
    torque : array_like (2,)
        Axle torques [N m].
    params : PlantParameters
    axle_order : {'beta_outer', 'gamma_outer'}
    model : {'coupled', 'linear'}
        ``coupled``: central differences of the nonlinear model (1.1); ``linear``: the constant
        matrices of (1.20).
    """
    if model == "linear":
        return linear_matrices(params, axle_order)
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    _jacobian(np.asarray(state, dtype=np.float64).copy(), np.asarray(torque, dtype=np.float64).copy(),
              params.vector(), AXLE_CODES[axle_order], A, B)
    return A, B


@dataclass(frozen=True)
class OrbitModel:
    """The orbit's linearisation on M sample phases t_k = k h, h = T_r / M.

    Attributes
    ----------
    h : float
        Sample step [s].
    x_ref : ndarray (M, 8)
        Orbit state at t_k.
    u_ref : ndarray (M, 2)
        Orbit torque at t_k [N m].
    Ac, Bc : ndarray (M, 8, 8), (M, 8, 2)
        Continuous-time Jacobians at the step midpoints t_k + h / 2.
    Ad, Bd : ndarray (M, 8, 8), (M, 8, 2)
        Their zero-order-hold discretisation over h.
    """

    h: float
    x_ref: np.ndarray
    u_ref: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray

    @property
    def phases(self) -> int:
        return self.x_ref.shape[0]


def discretise_orbit(orbit_table: np.ndarray, phases: int, params: PlantParameters,
                     axle_order: str = "beta_outer", model: str = "coupled") -> OrbitModel:
    """Linearise and discretise along the orbit (module docstring) on ``phases`` steps.

    Parameters
    ----------
    orbit_table : ndarray
        The orbit as :func:`ballplate_cli.control.optimal_tracking.table.reference_table` packs it.
    phases : int
        M, the number of sample phases per period (h = T_r / M).
    """
    period = float(orbit_table[1])
    M = int(phases)
    h = period / M
    x_ref = np.empty((M, 8))
    u_ref = np.empty((M, 2))
    Ac = np.empty((M, 8, 8))
    Bc = np.empty((M, 8, 2))
    Ad = np.empty((M, 8, 8))
    Bd = np.empty((M, 8, 2))
    xm = np.empty(8)
    um = np.empty(2)
    aug = np.zeros((10, 10))
    for k in range(M):
        reference_at(k * h, orbit_table, x_ref[k], u_ref[k])
        reference_at((k + 0.5) * h, orbit_table, xm, um)
        A, B = linearise(xm, um, params, axle_order, model)
        Ac[k], Bc[k] = A, B
        aug[:8, :8] = A * h
        aug[:8, 8:] = B * h
        E = scipy.linalg.expm(aug)
        Ad[k], Bd[k] = E[:8, :8], E[:8, 8:]
    return OrbitModel(h, x_ref, u_ref, Ac, Bc, Ad, Bd)


@dataclass(frozen=True)
class PeriodicRiccati:
    """The periodic solution of the discrete Riccati recursion along the orbit.

    Attributes
    ----------
    P : ndarray (M, 8, 8)
        Cost-to-go matrices P_k (P_M = P_0).
    K : ndarray (M, 2, 8)
        Time-varying LQR gains, du_k = -K_k dx_k [N m per SI state unit].
    sweeps : int
        Backward sweeps over the period until periodic.
    residual : float
        max_k ||P_k(last sweep) - P_k(sweep before)|| / ||P_k|| at the end.
    """

    P: np.ndarray
    K: np.ndarray
    sweeps: int
    residual: float


@njit(cache=True)
def _sweep(Ad, Bd, Q, R, P_end, P, K):
    """One backward sweep of the Riccati recursion from P_M = P_end; fills P (M+1) and K (M)."""
    M = Ad.shape[0]
    P[M] = P_end
    for k in range(M - 1, -1, -1):
        A = Ad[k]
        B = Bd[k]
        Pn = P[k + 1]
        PB = Pn @ B
        S = R + B.T @ PB
        Kk = np.linalg.solve(S, PB.T @ A)
        K[k] = Kk
        Pk = Q + A.T @ Pn @ (A - B @ Kk)
        P[k] = 0.5 * (Pk + Pk.T)


def periodic_riccati(model: OrbitModel, Q: np.ndarray, R: np.ndarray, tol: float = 1e-11,
                     max_sweeps: int = 200) -> PeriodicRiccati:
    """Iterate the discrete Riccati recursion backwards over periods until periodic.

    Parameters
    ----------
    model : OrbitModel
    Q : ndarray (8, 8)
        Stage weight of the state deviation (per step).
    R : ndarray (2, 2)
        Stage weight of the torque deviation (per step).
    tol : float
        Relative change of every P_k between two sweeps at which the solution is periodic.
    max_sweeps : int
        Raises RuntimeError when not periodic after this many sweeps.
    """
    M = model.phases
    P = np.empty((M + 1, 8, 8))
    K = np.empty((M, 2, 8))
    Ad = np.ascontiguousarray(model.Ad)
    Bd = np.ascontiguousarray(model.Bd)
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    R = np.ascontiguousarray(R, dtype=np.float64)
    P_end = Q.copy()
    prev = None
    for sweep in range(1, max_sweeps + 1):
        _sweep(Ad, Bd, Q, R, P_end, P, K)
        if prev is not None:
            scale = np.linalg.norm(P[:M], axis=(1, 2))
            residual = float(np.max(np.linalg.norm(P[:M] - prev, axis=(1, 2)) / scale))
            if residual < tol:
                return PeriodicRiccati(P[:M].copy(), K.copy(), sweep, residual)
        prev = P[:M].copy()
        P_end = P[0].copy()
    raise RuntimeError(f"periodic Riccati recursion not periodic after {max_sweeps} sweeps")


def closed_loop_monodromy(model: OrbitModel, K: np.ndarray) -> np.ndarray:
    """Phi = (A_{M-1} - B_{M-1} K_{M-1}) ... (A_0 - B_0 K_0), the closed loop over one period."""
    Phi = np.eye(8)
    for k in range(model.phases):
        Phi = (model.Ad[k] - model.Bd[k] @ K[k]) @ Phi
    return Phi


def floquet_multipliers(model: OrbitModel, K: np.ndarray) -> np.ndarray:
    """Eigenvalues of :func:`closed_loop_monodromy` (the closed loop is stable iff all |mu| < 1)."""
    return np.linalg.eigvals(closed_loop_monodromy(model, K))
