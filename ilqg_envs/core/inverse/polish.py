"""Cleaning and polishing one stage's solution (Q (n, n), lbar (n,), R (m, m)).

:func:`clean_stage` makes the solver's Q and R exactly symmetric (and Q's eigenvalues >= 0);
:func:`polish_stage` takes one least-squares step onto {M_t^i theta = 0} on the coordinates not
held at a bound of the constraint set, kept only if it lowers the residual and keeps Q >= 0,
R > 0 (:func:`is_admissible`).
"""

from __future__ import annotations

import numpy as np

from .stage_matrix import theta_basis, theta_vector

__all__ = ["clean_stage", "polish_stage"]


def is_admissible(Q, R) -> bool:
    eq = np.linalg.eigvalsh(Q)
    er = np.linalg.eigvalsh(R)
    return eq.min() >= -1e-12 * max(1.0, abs(eq).max()) and er.min() > 1e-9 * max(
        1.0, abs(er).max()
    )


def polish_stage(M, Q, lb, R, kind, tau, tau_bar):
    """One least-squares step onto {M theta = 0} on the coordinates not held at a bound."""
    n, m = Q.shape[0], R.shape[0]
    D, pn, pm = theta_basis(n, m)
    sq = len(pn)
    Mred = M[:, :-1] @ D
    iq, jq = np.array(pn).T
    ir, jr = np.array(pm).T
    s = np.concatenate([Q[iq, jq], lb, R[ir, jr]])
    r0 = Mred @ s + M[:, -1]
    free = np.ones(s.size, dtype=bool)
    if kind == "box":
        eps = 1e-7 * max(1.0, tau)
        for off, pairs in ((0, pn), (sq + n, pm)):
            for c, (i, j) in enumerate(pairs):
                v = s[off + c]
                free[off + c] = not (
                    (i == j and v - tau <= eps) or (i != j and tau_bar - abs(v) <= eps)
                )
    if not free.any():
        return Q, lb, R
    delta = np.zeros_like(s)
    delta[free] = -np.linalg.lstsq(Mred[:, free], r0, rcond=None)[0]
    s1 = s + delta
    full = D @ s1
    Q1 = full[: n * n].reshape(n, n, order="F")
    lb1 = full[n * n : n * n + n]
    R1 = full[n * n + n :].reshape(m, m, order="F")
    if kind == "psd":
        w, V = np.linalg.eigh(Q1)
        if w.min() < 0:
            Q1 = (V * np.clip(w, 0.0, None)) @ V.T
            Q1 = 0.5 * (Q1 + Q1.T)
    if not is_admissible(Q1, R1):
        return Q, lb, R
    if np.linalg.norm(M @ theta_vector(Q1, lb1, R1)) < np.linalg.norm(r0):
        return Q1, lb1, R1
    return Q, lb, R


def clean_stage(Q, R):
    """Exactly symmetric copies, with Q's eigenvalues clipped at 0 if the solver left it at -1e-12."""
    Q = 0.5 * (Q + Q.T)
    R = 0.5 * (R + R.T)
    w, V = np.linalg.eigh(Q)
    if w.min() < 0:
        Q = (V * np.clip(w, 0.0, None)) @ V.T
        Q = 0.5 * (Q + Q.T)
    return Q, R
