"""The condensed MPC problem of one sample phase, and its compiled box-constrained QP solver.

Around the orbit, with deviations dx = x - x_ref and dv = u - u_ref, the prediction over N steps
of the linearised, discretised model (:mod:`.periodic`) is

    dx_{j+1} = A_{k+j} dx_j + B_{k+j} dv_j,    j = 0 .. N-1 (phases modulo M),

and the MPC problem at phase k and state deviation dx_0 is

    minimize    sum_{j=1}^{N-1} dx_j' Q dx_j + dx_N' P_{k+N} dx_N + sum_{j=0}^{N-1} dv_j' R dv_j
    subject to  -T_max - u_ref,i(t + j h) <= dv_{j,i} <= T_max - u_ref,i(t + j h),

with the terminal weight P from the periodic Riccati solution. Eliminating the states
(condensing, dX = S_x dx_0 + S_u dV) leaves the box-constrained QP

    minimize  1/2 dV' H_k dV + (G_k dx_0)' dV   subject to   lo <= dV <= hi,           (QP)

H_k = S_u' Qbar S_u + Rbar (2N x 2N, positive definite), G_k = S_u' Qbar S_x (2N x 8), both
precomputed per phase (:func:`condense`), and without active bounds its solution is
dV = Kv_k dx_0, Kv_k = -H_k^{-1} G_k, whose first move equals the periodic LQR's -K_k dx_0
(dynamic programming with the Riccati cost-to-go as terminal cost).

:func:`box_qp` solves (QP) exactly by a primal active-set method (Nocedal & Wright, Numerical
Optimization, 2nd ed., Algorithm 16.3, specialised to bounds): every iterate is feasible, each
iteration minimises over the free variables with a Cholesky factorisation, steps until the
first bound is hit, and frees the bound with the most negative multiplier when none is hit.
It is warm-started from the previous sample's solution and active set, and stops after
``max_iter`` iterations with the last (feasible) iterate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def condense(Ad, Bd, Q, R, P, N, H, G, Kv):
    """Fill H (M, 2N, 2N), G (M, 2N, 8) and Kv (M, 2N, 8) of (QP) for every phase k.

    Parameters
    ----------
    Ad, Bd : ndarray (M, 8, 8), (M, 8, 2)
        Discrete model along the orbit.
    Q : ndarray (8, 8)
        Stage weight of the state deviation.
    R : ndarray (2, 2)
        Stage weight of the torque deviation [1 / (N m)^2 in cost units].
    P : ndarray (M, 8, 8)
        Periodic Riccati cost-to-go (terminal weight P_{k+N}).
    N : int
        Horizon [steps].
    """
    M = Ad.shape[0]
    n = 2 * N
    for k in range(M):
        Su = np.zeros((8, n))
        Sx = np.eye(8)
        Hk = np.zeros((n, n))
        Gk = np.zeros((n, 8))
        for j in range(N):
            p = (k + j) % M
            Su = Ad[p] @ Su
            for r in range(8):
                Su[r, 2 * j] += Bd[p, r, 0]
                Su[r, 2 * j + 1] += Bd[p, r, 1]
            Sx = Ad[p] @ Sx
            W = Q if j < N - 1 else P[(k + N) % M]
            SW = Su.T @ W
            Hk += SW @ Su
            Gk += SW @ Sx
        for j in range(N):
            for a in range(2):
                for b in range(2):
                    Hk[2 * j + a, 2 * j + b] += R[a, b]
        Hk = 0.5 * (Hk + Hk.T)
        H[k] = Hk
        G[k] = Gk
        Kv[k] = -np.linalg.solve(Hk, Gk)


@njit(cache=True, inline="always")
def _cholesky_solve(H, idx, nf, L, b, x):
    """Solve H[idx, idx] x = b (first nf entries) by Cholesky into the flat scratch L.

    Returns False when the submatrix is not numerically positive definite."""
    for i in range(nf):
        ii = int(idx[i])
        for j in range(i + 1):
            jj = int(idx[j])
            s = H[ii, jj]
            for m in range(j):
                s -= L[i * nf + m] * L[j * nf + m]
            if i == j:
                if s <= 0.0:
                    return False
                L[i * nf + i] = math.sqrt(s)
            else:
                L[i * nf + j] = s / L[j * nf + j]
    for i in range(nf):  # forward: L y = b
        s = b[i]
        for m in range(i):
            s -= L[i * nf + m] * x[m]
        x[i] = s / L[i * nf + i]
    for i in range(nf - 1, -1, -1):  # back: L' x = y
        s = x[i]
        for m in range(i + 1, nf):
            s -= L[m * nf + i] * x[m]
        x[i] = s / L[i * nf + i]
    return True


@njit(cache=True)
def box_qp(H, g, lo, hi, v, act, max_iter, L, idx, b, cand):
    """Solve min 1/2 v' H v + g' v subject to lo <= v <= hi (module docstring) in place.

    Parameters
    ----------
    H : ndarray (n, n)
        Positive definite Hessian.
    g : ndarray (n,)
        Linear term.
    lo, hi : ndarray (n,)
        Bounds, lo <= hi.
    v : ndarray (n,)
        On entry the warm start (moved into the box), on exit the solution.
    act : ndarray (n,)
        On entry the guessed active set (-1 at lo, +1 at hi, 0 free), on exit the final one.
    max_iter : int
        Iteration cap.
    L, idx, b, cand : ndarray
        Scratch of n * n, n, n and n floats.

    Returns
    -------
    int
        Iterations used; negative (minus the cap) when the cap was reached (v is then the
        last iterate, feasible but not optimal).
    """
    n = g.shape[0]
    scale = 0.0
    for i in range(n):
        if act[i] < 0.0:
            v[i] = lo[i]
        elif act[i] > 0.0:
            v[i] = hi[i]
        else:
            if v[i] <= lo[i]:
                v[i] = lo[i]
            elif v[i] >= hi[i]:
                v[i] = hi[i]
        if abs(g[i]) > scale:
            scale = abs(g[i])
    tol = 1e-11 * (1.0 + scale)
    for it in range(max_iter):
        nf = 0
        for i in range(n):
            if act[i] == 0.0:
                idx[nf] = i
                nf += 1
        if nf > 0:
            for a in range(nf):
                i = int(idx[a])
                s = -g[i]
                for j in range(n):
                    if act[j] != 0.0:
                        s -= H[i, j] * v[j]
                b[a] = s
            if not _cholesky_solve(H, idx, nf, L, b, cand):
                return -max_iter
            alpha = 1.0
            block = -1
            side = 0.0
            for a in range(nf):
                i = int(idx[a])
                d = cand[a] - v[i]
                if cand[a] < lo[i] and d < 0.0:
                    r = (lo[i] - v[i]) / d
                    if r < alpha:
                        alpha, block, side = r, i, -1.0
                elif cand[a] > hi[i] and d > 0.0:
                    r = (hi[i] - v[i]) / d
                    if r < alpha:
                        alpha, block, side = r, i, 1.0
            if alpha < 0.0:
                alpha = 0.0
            for a in range(nf):
                i = int(idx[a])
                v[i] += alpha * (cand[a] - v[i])
            if block >= 0:
                act[block] = side
                v[block] = lo[block] if side < 0.0 else hi[block]
                continue
        # a full step: check the multipliers of the active bounds
        worst = 0.0
        release = -1
        for i in range(n):
            if act[i] == 0.0:
                continue
            gr = g[i]
            for j in range(n):
                gr += H[i, j] * v[j]
            viol = -gr if act[i] < 0.0 else gr  # lower bound: need gr >= 0; upper: gr <= 0
            if viol > tol and viol > worst:
                worst, release = viol, i
        if release < 0:
            return it + 1
        act[release] = 0.0
    return -max_iter
