"""KKT-residual inverse game (open-loop Nash stationarity in least squares; cf. Rothfuss et al. 2017).

Assume every player plays an *open-loop* Nash equilibrium: player i minimises
sum_k x_{k+1}'Q^i x_{k+1} + l^i'x_{k+1} + u_k^i'R^i u_k^i subject to x_{k+1} = A_k x_k + sum_j B_k^j u_k^j,
the others' input sequences fixed.  With costates lambda^i_{k+1} of the dynamics constraint the
stationarity conditions are (our eq. (2), no 1/2)

    lambda^i_T = 2 Q^i x_T + l^i,     lambda^i_k = 2 Q^i x_k + l^i + A_k' lambda^i_{k+1}   (k = T-1..1),
    2 R^i u_k^i + B_k^i' lambda^i_{k+1} = 0                                               (k = 0..T-1).

With costs linear in the weights theta^i of a basis (:mod:`ilqg_envs.irl.basis`) the costates
are linear in theta^i along the observed trajectory, so the input conditions are a linear
residual G^i theta^i, stacked over every episode and time.  With ``incomplete`` data the costate at
the last observed step is unknown: it is a free vector per episode, eliminated by projecting the
residual onto the orthogonal complement of its (episode-independent) columns.  Each player solves

    min ||G^i theta^i||^2   s.t.  the basis' bounds,  sum of the R-feature weights = their number

(the normalisation excludes the zero cost, which satisfies every condition), a small QP in cvxpy.
The data is feedback Nash, not open-loop: the residual is not zero at the true costs, and the
benchmark measures what that mis-specification costs.  States and inputs are the reconstructed
ones for noisy / partial data.
"""

from __future__ import annotations

import numpy as np

from ...errors import SolverError
from ..basis import CostBasis, cost_basis
from ._common import reconstruct, require_dataset


def residual_matrix(dyn, X: np.ndarray, U: np.ndarray, basis: CostBasis, i: int, terminal: bool):
    """Gram matrix G'G (K_i, K_i) of player i's input-stationarity residual in its basis weights.

    Args: dyn the dynamics; X (E, T_obs+1, n) states; U (E, T_obs, M) joint inputs; ``basis`` the
    parametrisation; ``terminal``: the trajectory reaches T (the costate's terminal condition is
    known), else the last observed costate is a free vector per episode, projected out.
    """
    E, T1, n = X.shape
    T_obs = T1 - 1
    s = dyn.input_slices[i]
    Qf, lf, Rf = basis.Q[i], basis.l[i], basis.R[i]  # (K, T, n, n), (K, T, n), (K, T, m, m)
    # lambda_j = Lam_j theta (Lam (E, n, K)); Psi_j maps the free last costate (n, n)
    grad = lambda j: 2.0 * np.einsum("kab,eb->eak", Qf[:, j - 1], X[:, j]) + lf[:, j - 1].T  # noqa: E731
    Lam = grad(T_obs) if terminal else np.zeros((E, n, Qf.shape[0]))
    Psi = np.eye(n)
    rows, rows_free = [], []
    for k in range(T_obs - 1, -1, -1):
        Bk = dyn.B[i][k]  # (n, m)
        G = np.einsum("nm,enp->emp", Bk, Lam) + 2.0 * np.einsum("kab,eb->eak", Rf[:, k], U[:, k, s])
        rows.append(G)
        rows_free.append(Bk.T @ Psi)
        if k >= 1:  # lambda_k = 2 Q x_k + l + A_k' lambda_{k+1}
            At = dyn.A[k].T
            Lam = np.einsum("nk,ekp->enp", At, Lam) + grad(k)
            Psi = At @ Psi
    G = np.concatenate(rows, axis=1)  # (E, T_obs m, K)
    if terminal:
        return np.einsum("erp,erq->pq", G, G)
    F = np.concatenate(rows_free, axis=0)  # (T_obs m, n)
    Qo, _ = np.linalg.qr(F)
    PG = G - np.einsum("rk,sk,esp->erp", Qo, Qo, G)
    return np.einsum("erp,erq->pq", PG, PG)


def _polish(Gram, th, lo, rf):
    """The exact equality-constrained least-squares solution on the weights not held at a bound.

    Kept only if it stays within the bounds and does not raise the residual (the conic solver's
    answer is accurate to its tolerance, ~1e-6; this step makes it exact on the active set).
    """
    fin = np.isfinite(lo)
    free = ~(fin & (th <= lo + 1e-7 * max(1.0, np.abs(th).max())))
    if not free[rf].any():
        return th
    a = np.zeros(th.size)
    a[rf] = 1.0
    idx = np.flatnonzero(free)
    Gf = Gram[np.ix_(idx, idx)]
    K = np.block([[Gf, a[idx, None]], [a[None, idx], np.zeros((1, 1))]])
    fixed = th.copy()
    fixed[idx] = 0.0
    rhs = np.concatenate([-Gram[idx] @ fixed, [len(rf) - a @ fixed]])
    try:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0][:-1]
    except np.linalg.LinAlgError:
        return th
    cand = fixed.copy()
    cand[idx] = sol
    if np.any(cand[fin] < lo[fin] - 1e-12) or cand @ Gram @ cand > th @ Gram @ th + 1e-15:
        return th
    return cand


def fit_theta(dataset, basis: str = "auto") -> tuple[np.ndarray, CostBasis]:
    """(the fitted weights theta, the :class:`~ilqg_envs.irl.basis.CostBasis`)."""
    import cvxpy as cp

    ds = require_dataset(dataset)
    B = cost_basis(ds, basis)
    X, U = reconstruct(ds)
    out = []
    for i in range(ds.n_players):
        Gram = residual_matrix(ds.dynamics, X, U, B, i, terminal=ds.T_obs == ds.T)
        Gram = Gram / max(np.abs(Gram).max(), 1e-300)
        w, V = np.linalg.eigh(0.5 * (Gram + Gram.T))
        L = (V * np.sqrt(np.clip(w, 0.0, None))).T
        K = B.sizes[i]
        th = cp.Variable(K)
        lo = B.lower[i]
        fin = np.isfinite(lo)
        rf = B.r_features(i)
        cons = [th[np.flatnonzero(fin)] >= lo[fin], cp.sum(th[rf]) == len(rf)]
        prob = cp.Problem(cp.Minimize(cp.sum_squares(L @ th)), cons)
        prob.solve(solver="CLARABEL")
        if prob.status not in ("optimal", "optimal_inaccurate") or th.value is None:
            raise SolverError(
                f"kkt_residual: the QP of player {i} ended with status {prob.status!r}"
            )
        out.append(_polish(Gram, np.maximum(np.asarray(th.value, float), lo), lo, rf))
    return np.concatenate(out), B


def fit(dataset, basis: str = "auto"):
    """:class:`QuadraticCosts` in the basis (default: ``cost_basis(dataset, "auto")``) minimising the open-loop KKT residual."""
    theta, B = fit_theta(dataset, basis)
    return B.costs(theta)
