"""LQR gain design shared by the linear-gain controllers (Chapter 3): (3.4)-(3.15), (3.39)-(3.55).

The laws themselves live one module per controller (:mod:`.integral`, :mod:`.sliding_mode`,
:mod:`.feedforward`); this module holds the augmented per-axis models and the LQR design.

Each axis is controlled separately (x-beta with K1, y-gamma with K2), as in the thesis.

* ``integral`` - FSFB with integral action (3.4)-(3.15): T_i = -K_i [int e_p, e_p, e_p_dot, th, th_dot].
* ``sliding_mode`` - SISO sliding mode (3.16)-(3.32) (no gain rows; see :mod:`.sliding_mode`).
* ``feedforward`` - FSFB with feed-forward (3.33)-(3.55): T_i = T_hat_i + K_i e_i,
  e_i = [int e_p, e_p, e_p_dot, e_th, e_th_dot], T_hat from (3.47) (ERRATA item 2).
* ``feedforward_off`` - Section 3.3.3: the same law with T_hat = 0 (consistent setpoint kept).

Gains come from LQR on the augmented per-axis model, computed here from the plant's linear
model; they are never typed in.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ballplate_cli.model.params import PlantParameters
from ballplate_cli.model.plant import axis_matrices

#: The laws this module designs gains for -> the augmented model their LQR uses (None: no gain
#: rows). Which controllers exist, and which show gain rows, is the registry's (:mod:`.registry`).
AUGMENTED_MODEL = {"integral": "integral", "sliding_mode": None, "feedforward": "feedforward",
                   "feedforward_off": "feedforward"}

#: Q (3.14) and R (3.15) as tuned in the thesis (design inputs, not results).
THESIS_Q_DIAG = (2.5e7, 1e8, 1e6, 0.5836, 0.1111)
THESIS_R = 93.8262


def integral_augmented(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_1a, B_1a of (3.6)-(3.8) for the state [int e_p, e_p, e_p_dot, th, th_dot].

    With e_p = p_s - p: d(e_p_dot)/dt = p_s_dd - (a21 p + a23 th + b2 T) gives row three
    [0, a21, 0, -a23, 0] and input -b2; th_dd = a41 (p_s - e_p) + a43 th + b4 T gives row five
    [0, -a41, 0, a43, 0] and input b4 (the setpoint terms form S_1 x_1s, (3.9)).
    """
    Aa = np.zeros((5, 5))
    Aa[0, 1] = 1.0
    Aa[1, 2] = 1.0
    Aa[2, 1] = A[1, 0]
    Aa[2, 3] = -A[1, 2]
    Aa[3, 4] = 1.0
    Aa[4, 1] = -A[3, 0]
    Aa[4, 3] = A[3, 2]
    Ba = np.array([0.0, 0.0, -B[1], 0.0, B[3]])
    return Aa, Ba


def feedforward_augmented(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_1a, B_1a of (3.39)-(3.40): the absolute augmented model [int p, p, p_dot, th, th_dot]."""
    Aa = np.zeros((5, 5))
    Aa[0, 1] = 1.0
    Aa[1:, 1:] = A
    Ba = np.concatenate([[0.0], B])
    return Aa, Ba


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: float) -> np.ndarray:
    """Continuous-time LQR gain K (u = -K x) minimizing int x'Qx + u'Ru; B is a vector."""
    B = np.asarray(B, dtype=float).reshape(-1, 1)
    Rm = np.atleast_2d(np.asarray(R, dtype=float))
    X = scipy.linalg.solve_continuous_are(A, B, Q, Rm)
    return np.linalg.solve(Rm, B.T @ X).ravel()


def _as_Q(Q) -> np.ndarray:
    Q = np.asarray(Q, dtype=float)
    return np.diag(Q) if Q.ndim == 1 else Q


@dataclass(frozen=True)
class Gains:
    """Per-axis gain rows K1, K2 (5 each) and where they came from."""

    K1: np.ndarray
    K2: np.ndarray
    source: str  # "lqr" or "explicit"

    def matrix(self) -> np.ndarray:
        return np.vstack([self.K1, self.K2])


def design_gains(kind: str, params: PlantParameters | None = None, Q=None, R=None, K1=None, K2=None,
                 axle_order: str = "beta_outer") -> Gains:
    """Gains for a linear-gain controller: explicit K1/K2, or LQR with Q/R (thesis (3.14)-(3.15)).

    ``integral`` uses (3.7)/(3.8) and reproduces (3.12)/(3.13); ``feedforward`` and
    ``feedforward_off`` use (3.39)/(3.40) and reproduce (3.53)/(3.54). ``sliding_mode`` has no
    gain rows (returns zeros).
    """
    if kind not in AUGMENTED_MODEL:
        raise ValueError(f"unknown controller kind {kind!r}; allowed: {', '.join(AUGMENTED_MODEL)}")
    if AUGMENTED_MODEL[kind] is None:
        return Gains(np.zeros(5), np.zeros(5), "none")
    if K1 is not None and K2 is not None:
        return Gains(np.asarray(K1, float), np.asarray(K2, float), "explicit")
    Qm = _as_Q(THESIS_Q_DIAG if Q is None else Q)
    Rv = THESIS_R if R is None else float(R)
    Ka, Kb = _lqr_gains_cached(AUGMENTED_MODEL[kind],
                               params or PlantParameters(), tuple(map(tuple, Qm)), Rv, axle_order)
    return Gains(np.array(Ka), np.array(Kb), "lqr")


@functools.lru_cache(maxsize=256)
def _lqr_gains_cached(family: str, params: PlantParameters, Q: tuple, R: float, axle_order: str):
    """LQR rows for both axes; cached because every run of a sweep redesigns the same gains."""
    A1, B1, A2, B2 = axis_matrices(params, axle_order)
    aug = integral_augmented if family == "integral" else feedforward_augmented
    Qm = np.array(Q)
    return tuple(lqr(*aug(A1, B1), Qm, R)), tuple(lqr(*aug(A2, B2), Qm, R))


def closed_loop_poles(kind: str, gains: Gains, params: PlantParameters | None = None,
                      axle_order: str = "beta_outer") -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of A_a - B_a K for each axis [1/s]."""
    A1, B1, A2, B2 = axis_matrices(params, axle_order)
    aug = integral_augmented if AUGMENTED_MODEL.get(kind) == "integral" else feedforward_augmented
    out = []
    for (A, B), K in (((A1, B1), gains.K1), ((A2, B2), gains.K2)):
        Aa, Ba = aug(A, B)
        out.append(np.linalg.eigvals(Aa - np.outer(Ba, K)))
    return out[0], out[1]
