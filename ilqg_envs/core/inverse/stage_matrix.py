"""The linear equations M_t^i theta = 0 of one stage of the identification (docs/derivations.md,
"The identifier's matrices M_t^i").

For player i and stage t = T..1 the unknowns are theta_t^i = [vec Q_t, lbar_t, vec R_{t-1}, 1]
(column-major vec, length n^2 + n + m^2 + 1).  :func:`stage_matrix` builds M_t^i
(m (n+1), n^2 + n + m^2 + 1) from the observed closed loop and the later stages' parts Delta_t,
Omega_t of the value (P_t = Q_t + Delta_t, zeta_t = lbar_t + Omega_t); :func:`stage_matrices`
computes those parts from the later stages' identified values.  :func:`theta_vector`,
:func:`relative_residual` and the symmetric coordinates (:func:`sym_basis`, :func:`theta_basis`)
are the vocabulary the stage solvers share.

With B = B^i_{t-1}, K = K^i_{t-1}, alpha = alpha^i_{t-1}, F = F_{t-1}, beta = beta_{t-1} and
S = F' kron B', the first-order conditions R_{t-1} K = B' P_t F and
R_{t-1} alpha = B' (1/2 zeta_t - P_t beta) read M_t^i theta_t^i = 0 with

    M_t^i = [ S                 0      -(K' kron I_m)       S vec(Delta_t)                 ]
            [ -(beta' kron B')  B'/2   -(alpha' kron I_m)   B' (1/2 Omega_t - Delta_t beta) ],

    Delta_t = F_t' P_{t+1} F_t + K_t' R_t K_t,
    Omega_t = F_t' zeta_{t+1} - 2 F_t' P_{t+1} beta_t + 2 K_t' R_t alpha_t,   Delta_T = Omega_T = 0.

The first block row is the paper's (Proposition 1); the second replaces the printed one, which
needs F_{t-1} invertible and carries B' where eq. (2)'s l'x needs B'/2 (docs/derivations.md,
"Where the printed formulas slip", items 1 and 5).  Symmetry of Q and R is imposed by the solvers'
variables.
"""

from __future__ import annotations

from functools import cache

import numpy as np

__all__ = ["stage_matrix", "stage_matrices", "theta_vector", "relative_residual", "theta_basis"]


def stage_matrix(F, beta, K, alpha, B, Delta, Omega) -> np.ndarray:
    """M_t^i (m (n+1), n^2 + n + m^2 + 1) acting on [vec Q_t, lbar_t, vec R_{t-1}, 1] (column-major vec).

    Args:
        F (n, n), beta (n,): the closed loop at t-1.  K (m, n), alpha (m,): player i's policy at t-1.
        B (n, m): B_{t-1}^i.  Delta (n, n), Omega (n,): the later stages' parts of P_t and zeta_t.
    """
    n, m = B.shape
    S = np.kron(F.T, B.T)
    top = np.hstack(
        [
            S,
            np.zeros((m * n, n)),
            -np.kron(K.T, np.eye(m)),
            (S @ Delta.reshape(-1, order="F"))[:, None],
        ]
    )
    bot = np.hstack(
        [
            -np.kron(beta[None, :], B.T),
            0.5 * B.T,
            -np.kron(alpha[None, :], np.eye(m)),
            (B.T @ (0.5 * Omega - Delta @ beta))[:, None],
        ]
    )
    return np.vstack([top, bot])


@cache
def sym_basis(k: int):
    """Duplication matrix D (k^2, k(k+1)/2) with vec(X) = D s for the upper-triangle coordinates s."""
    pairs = [(i, j) for j in range(k) for i in range(j + 1)]
    D = np.zeros((k * k, len(pairs)))
    for c, (i, j) in enumerate(pairs):
        D[i + j * k, c] = 1.0
        D[j + i * k, c] = 1.0
    D.flags.writeable = False
    return D, tuple(pairs)


@cache
def theta_basis(n: int, m: int):
    """D with [vec Q, lbar, vec R] = D [upper Q, lbar, upper R], and the two index pair lists."""
    Dn, pn = sym_basis(n)
    Dm, pm = sym_basis(m)
    sq, sr = len(pn), len(pm)
    D = np.zeros((n * n + n + m * m, sq + n + sr))
    D[: n * n, :sq] = Dn
    D[n * n : n * n + n, sq : sq + n] = np.eye(n)
    D[n * n + n :, sq + n :] = Dm
    D.flags.writeable = False
    return D, pn, pm


def theta_vector(Q, lb, R):
    return np.concatenate([Q.reshape(-1, order="F"), lb, R.reshape(-1, order="F"), [1.0]])


def relative_residual(M, th) -> float:
    """||M theta|| relative to the size of its terms, sum_j |theta_j| ||M[:, j]|| (so it is <= 1)."""
    terms = np.abs(th) @ np.linalg.norm(M, axis=0)
    return float(np.linalg.norm(M @ th) / max(terms, 1e-300))


def stage_matrices(dyn, st, F, beta, R, P, zeta, i, t):
    """(M_t^i, Delta_t, Omega_t) from the later stages' values P[t+1], zeta[t+1] and R[t] of player i."""
    n = dyn.n_states
    if t == dyn.T:
        Delta, Omega = np.zeros((n, n)), np.zeros(n)
    else:
        Kt, at, Rt = st.K[i][t], st.alpha[i][t], R[t]
        Delta = F[t].T @ P[t + 1] @ F[t] + Kt.T @ Rt @ Kt
        Omega = F[t].T @ (zeta[t + 1] - 2.0 * P[t + 1] @ beta[t]) + 2.0 * Kt.T @ Rt @ at
    k = t - 1
    return (
        stage_matrix(F[k], beta[k], st.K[i][k], st.alpha[i][k], dyn.B[i][k], Delta, Omega),
        Delta,
        Omega,
    )
