"""Single-player finite-horizon LQ control with an affine drift: the oracle for best responses.

Written independently of the game solver: the affine parts are absorbed by augmenting the
state with a constant, z = [x; 1], and the textbook homogeneous Riccati recursion is run on z.
Used by :func:`ilqg_envs.nash_gap` (a player's best response with the others fixed) and by the
tests (one-player games must equal LQR).
"""

from __future__ import annotations

import numpy as np

__all__ = ["lqr_affine"]


def lqr_affine(A, B, Q, l, R, W, mu0, Sigma0, drift=None):
    """Optimal affine feedback for x_{t+1} = A_t x_t + B_t u_t + drift_t + w_t and the cost of eq. (2).

    Args:
        A: (T, n, n).  B: (T, n, m).  Q: (T, n, n) and l: (T, n), index k weighting x_{k+1}.
        R: (T, m, m).  W: (T, n, n).  mu0: (n,).  Sigma0: (n, n).  drift: (T, n) or None.

    Returns:
        (K (T, m, n), alpha (T, m), cost): u_t = -K_t x_t - alpha_t, and its exact expected cost.
    """
    T, n, _ = A.shape
    m = B.shape[-1]
    drift = np.zeros((T, n)) if drift is None else drift
    Abar = np.zeros((T, n + 1, n + 1))
    Abar[:, :n, :n], Abar[:, :n, n], Abar[:, n, n] = A, drift, 1.0
    Bbar = np.zeros((T, n + 1, m))
    Bbar[:, :n] = B
    Qbar = np.zeros((T, n + 1, n + 1))  # z'Qbar z = x'Qx + l'x
    Qbar[:, :n, :n] = Q
    Qbar[:, :n, n] = Qbar[:, n, :n] = 0.5 * l
    S = Qbar[T - 1].copy()
    noise = 0.0
    K = np.zeros((T, m, n))
    alpha = np.zeros((T, m))
    for t in range(T - 1, -1, -1):
        noise += np.trace(S[:n, :n] @ W[t])
        G = np.linalg.solve(R[t] + Bbar[t].T @ S @ Bbar[t], Bbar[t].T @ S @ Abar[t])
        K[t], alpha[t] = G[:, :n], G[:, n]
        Acl = Abar[t] - Bbar[t] @ G
        S = Acl.T @ S @ Acl + G.T @ R[t] @ G + (Qbar[t - 1] if t >= 1 else 0.0)
        S = 0.5 * (S + S.T)
    z0 = np.append(mu0, 1.0)
    cost = z0 @ S @ z0 + np.trace(S[:n, :n] @ Sigma0) + noise
    return K, alpha, float(cost)
