"""The joint fallback of the identification: all stages of each player as one convex problem.

The backward pass fixes stage t+1 before it sees stage t, and a choice that is fine at t+1 can
leave no admissible cost at t.  P_t and zeta_t are linear in the unknowns, so the first-order
conditions of all stages together are linear equalities in (Q_t, lbar_t, R_{t-1})_t:
:func:`solve_joint` solves them per player (feasible whenever any admissible cost explains the
policy) and reports the stage residuals exactly as the backward pass does.
"""

from __future__ import annotations

import warnings

import numpy as np

from ...errors import SolverError
from ..evaluate import closed_loop
from ..game import AffineStrategy, LinearGaussianDynamics
from .options import IdentifyOptions
from .polish import clean_stage, polish_stage
from .stage_matrix import relative_residual, stage_matrices, theta_vector

__all__ = ["solve_joint"]


def solve_joint(
    dyn: LinearGaussianDynamics, st: AffineStrategy, opts: IdentifyOptions, kind: str
) -> dict:
    """All stages of each player at once: the fallback when the backward pass gets stuck.

    The backward pass fixes stage t+1 before it looks at stage t, and a choice that is fine at
    t+1 can leave no admissible cost at t.  But P_t = Q_t + F_t'P_{t+1}F_t + K_t'R_tK_t and the zeta
    recursion are *linear* in the unknowns, so the first-order conditions of all stages together
    are linear equalities in (Q_t, lbar_t, R_{t-1}, P_t, zeta_t)_t: one convex problem per player,
    feasible whenever any admissible cost explains the policy.  Solved as min sum ||theta_t||
    subject to the equalities (or, if that fails, min sum ||FOC residual_t|| + eps ||theta_t||),
    then polished stage by stage like the backward pass.  Its data enter bilinearly (F'PF), so it
    is built per call rather than as a DPP problem.
    """
    import cvxpy as cp

    F, beta = closed_loop(dyn, st)
    T, n, N, dims = dyn.T, dyn.n_states, dyn.n_players, dyn.input_dims
    tau = float(opts.tau)
    tau_bar = (
        float(opts.tau_bar) if opts.tau_bar is not None else tau / max(n - 1, max(dims) - 1, 1)
    )
    Qs, ls, Rs, statuses = [], [], [], []
    for i, m in enumerate(dims):
        Q = [cp.Variable((n, n), symmetric=True) for _ in range(T)]
        lb = [cp.Variable(n) for _ in range(T)]
        R = [cp.Variable((m, m), symmetric=True) for _ in range(T)]
        cons, resid, norms = [], [], []
        P_next = Z_next = None
        for t in range(T, 0, -1):
            k = t - 1
            if t == T:
                P_t, Z_t = Q[k], lb[k]
            else:
                Kt, at = st.K[i][t], st.alpha[i][t]
                P_t = Q[k] + F[t].T @ P_next @ F[t] + Kt.T @ R[t] @ Kt
                Z_t = lb[k] + F[t].T @ (Z_next - 2.0 * P_next @ beta[t]) + 2.0 * Kt.T @ R[t] @ at
            B, K, a = dyn.B[i][k], st.K[i][k], st.alpha[i][k]
            scale = 1.0 / max(
                1.0, np.linalg.norm(B) * max(1.0, np.linalg.norm(F[k]), np.linalg.norm(beta[k]))
            )
            e = (
                cp.hstack(
                    [
                        cp.vec(B.T @ P_t @ F[k] - R[k] @ K, order="F"),
                        R[k] @ a - B.T @ (0.5 * Z_t - P_t @ beta[k]),
                    ]
                )
                * scale
            )
            resid.append(cp.norm(e, 2))
            norms.append(
                cp.norm(cp.hstack([cp.vec(Q[k], order="F"), lb[k], cp.vec(R[k], order="F")]), 2)
            )
            cons_e = e == 0
            cons.append(cons_e)
            P_next, Z_next = P_t, Z_t
        sets = []
        for k in range(T):
            if kind == "box":
                sets += [cp.diag(Q[k]) >= tau, cp.diag(R[k]) >= tau]
                for X, d in ((Q[k], n), (R[k], m)):
                    if d > 1:
                        off = X - cp.diag(cp.diag(X))
                        sets += [off <= tau_bar, off >= -tau_bar]
            else:
                sets += [Q[k] >> 0, R[k] - tau * np.eye(m) >> 0]
        status = None
        for prob in (
            cp.Problem(cp.Minimize(sum(norms)), cons + sets),
            cp.Problem(cp.Minimize(sum(resid) + opts.regularization * sum(norms)), sets),
        ):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    prob.solve(solver=opts.solver, **(opts.solver_options or {}))
            except cp.SolverError:
                continue
            if prob.status in ("optimal", "optimal_inaccurate"):
                status = prob.status
                break
        if status is None:
            raise SolverError(
                f"identify: the joint problem of player {i} ({kind} constraints) has no solution "
                f"(solver {opts.solver})"
            )
        Qs.append([q.value for q in Q])
        ls.append([v.value for v in lb])
        Rs.append([r.value for r in R])
        statuses.append(status)
    # polish and measure stage by stage, exactly as the backward pass does
    Qo = [np.zeros((T, n, n)) for _ in range(N)]
    lo = [np.zeros((T, n)) for _ in range(N)]
    Ro = [np.zeros((T, m, m)) for m in dims]
    P = np.zeros((N, T + 1, n, n))
    zeta = np.zeros((N, T + 1, n))
    res, rel = np.zeros((T, N)), np.zeros((T, N))
    status = np.empty((T, N), dtype=object)
    for i in range(N):
        for t in range(T, 0, -1):
            k = t - 1
            M, Delta, Omega = stage_matrices(dyn, st, F, beta, Ro[i], P[i], zeta[i], i, t)
            Qi, Ri = clean_stage(Qs[i][k], Rs[i][k])
            li = ls[i][k]
            if opts.polish:
                Qi, li, Ri = polish_stage(M, Qi, li, Ri, kind, tau, tau_bar)
            th = theta_vector(Qi, li, Ri)
            Qo[i][k], lo[i][k], Ro[i][k] = Qi, li, Ri
            res[k, i], rel[k, i] = float(np.sum((M @ th) ** 2)), relative_residual(M, th)
            status[k, i] = statuses[i]
            P[i, t], zeta[i, t] = Qi + Delta, li + Omega
        K0, a0 = st.K[i][0], st.alpha[i][0]
        P[i, 0] = F[0].T @ P[i, 1] @ F[0] + K0.T @ Ro[i][0] @ K0
        zeta[i, 0] = F[0].T @ (zeta[i, 1] - 2.0 * P[i, 1] @ beta[0]) + 2.0 * K0.T @ Ro[i][0] @ a0
    return dict(
        Q=tuple(Qo),
        lbar=tuple(lo),
        R=tuple(Ro),
        P=P,
        zeta=zeta,
        res=res,
        rel=rel,
        status=status,
        kind=kind,
        method="joint",
    )
