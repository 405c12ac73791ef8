"""The stage problems of eq. (11) and the backward pass of Algorithm 1 (docs/derivations.md,
"Identification").

At each stage t = T..1 the N players' problems are separable and solved as one cvxpy problem
(:class:`StageProblem`, DPP with ``cp.Parameter`` data, compiled once per shape by
:func:`stage_problem`; the exact PSD problems by default directly with Clarabel, the players in
parallel, :mod:`.direct_psd`): first the smallest exact explanation, min ||theta|| s.t. M_t^i theta = 0
and the constraint set; if there is none, the paper's QP with a tie-break,
min ||M theta|| + eps ||theta|| on M scaled to unit norm.  :func:`solve_stages` runs the pass,
polishes each stage (:mod:`.polish`) and folds it into the earlier stages' Delta, Omega.
"""

from __future__ import annotations

import warnings

import numpy as np

from ...errors import SolverError
from ..evaluate import closed_loop
from ..game import AffineStrategy, LinearGaussianDynamics
from .direct_psd import default_threads, solve_exact_psd
from .options import IdentifyOptions
from .polish import clean_stage, polish_stage
from .stage_matrix import relative_residual, stage_matrices, theta_vector

__all__ = ["stage_problem", "solve_stages", "uses_direct_psd"]


#: The compiled stage problems, one per (n, input sizes, constraint set).  Only the compilation
#: (cvxpy's parameter maps) is reused: every solve starts cold (:func:`solve_options`).
_PROBLEMS: dict = {}


class StageProblem:
    """All N players' stage problems at one t as separable cvxpy problems with Parameter data.

    Why two problems: docs/derivations.md, "Identification".

    Two problems share the variables and parameters:

    * ``exact``: min sum_i ||theta_i|| s.t. M_i theta_i = 0 and the constraint set -- the smallest
      cost that explains the stage exactly (a bounded, well-posed conic problem);
    * ``penalty``: the paper's QP, min sum_i ||M_i theta_i|| + eps ||theta_i|| s.t. the constraint set,
      used when no exact solution exists (noisy or unexplainable policies).
    """

    def __init__(self, n: int, dims: tuple, kind: str):
        import cvxpy as cp

        self.kind = kind
        self.tau = cp.Parameter(nonneg=True)
        self.tau_bar = cp.Parameter(nonneg=True)
        self.reg = cp.Parameter(nonneg=True)
        self.vars, self.params = [], []
        norms, residuals, cons, equalities = 0, 0, [], []
        for m in dims:
            rows = m * (n + 1)
            Q = cp.Variable((n, n), symmetric=True)
            lb = cp.Variable(n)
            R = cp.Variable((m, m), symmetric=True)
            Mh, mc = cp.Parameter((rows, n * n + n + m * m)), cp.Parameter(rows)
            theta = cp.hstack([cp.vec(Q, order="F"), lb, cp.vec(R, order="F")])
            e = Mh @ theta + mc
            residuals = residuals + cp.norm(e, 2)
            norms = norms + cp.norm(theta, 2)
            equalities.append(e == 0)
            if kind == "box":
                cons += [cp.diag(Q) >= self.tau, cp.diag(R) >= self.tau]
                for X, k in ((Q, n), (R, m)):
                    if k > 1:
                        off = X - cp.diag(cp.diag(X))
                        cons += [off <= self.tau_bar, off >= -self.tau_bar]
            else:
                cons += [Q >> 0, R - self.tau * np.eye(m) >> 0]
            self.vars.append((Q, lb, R))
            self.params.append((Mh, mc))
        self.exact = cp.Problem(cp.Minimize(norms), cons + equalities)
        self.penalty = cp.Problem(cp.Minimize(residuals + self.reg * norms), cons)
        self.problem = self.penalty
        assert self.exact.is_dcp(dpp=True) and self.penalty.is_dcp(dpp=True), (
            "stage problems must be DPP"
        )

    def solve(self, Ms, tau, tau_bar, reg, solver, solver_options, exact: bool):
        import cvxpy as cp

        self.tau.value, self.tau_bar.value, self.reg.value = tau, tau_bar, reg
        for (Mh, mc), M in zip(self.params, Ms):
            M = M / max(np.linalg.norm(M), 1e-300)
            Mh.value, mc.value = M[:, :-1], M[:, -1]
        problem = self.exact if exact else self.penalty
        try:
            with (
                warnings.catch_warnings()
            ):  # "solution may be inaccurate": the status says it, we report it
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, **solve_options(solver_options))
        except cp.SolverError as exc:
            return None, f"solver_error: {exc}"
        status = problem.status
        if status not in ("optimal", "optimal_inaccurate"):
            return None, status
        return [(Q.value, lb.value, R.value) for Q, lb, R in self.vars], status


def solve_options(solver_options) -> dict:
    """Keyword arguments of ``Problem.solve`` for a cached problem: the caller's, with ``warm_start=False``.

    cvxpy keeps the solver object of a problem between solves and, with its default
    ``warm_start=True``, updates it in place (Clarabel keeps the first data's equilibration and
    settings, SCS its last iterate), so a cached problem's answer would depend on what it solved
    before.  Without a warm start every solve builds its solver from this call's data alone.
    """
    return {**(solver_options or {}), "warm_start": False}


def uses_direct_psd(opts: IdentifyOptions, kind: str) -> bool:
    """Whether the exact PSD problems go to :mod:`.direct_psd` (Clarabel without cvxpy, players in
    parallel): for the PSD set with the default solver and no caller-given solver options."""
    return kind == "psd" and opts.solver.upper() == "CLARABEL" and not opts.solver_options


def stage_problem(n, dims, kind) -> StageProblem:
    key = (n, tuple(dims), kind)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = StageProblem(n, tuple(dims), kind)
    return _PROBLEMS[key]


def solve_stages(
    dyn: LinearGaussianDynamics,
    st: AffineStrategy,
    opts: IdentifyOptions,
    kind: str,
    fail_fast: bool = False,
) -> dict | None:
    """Backward over t: the N stage QPs with one constraint set, polishing, the fold into Delta, Omega.

    With ``fail_fast`` return None at the first stage some player's QP does not explain.
    """
    F, beta = closed_loop(dyn, st)
    T, n, N, dims = dyn.T, dyn.n_states, dyn.n_players, dyn.input_dims
    tau = float(opts.tau)
    tau_bar = (
        float(opts.tau_bar) if opts.tau_bar is not None else tau / max(n - 1, max(dims) - 1, 1)
    )
    problem = stage_problem(n, dims, kind)
    direct = uses_direct_psd(opts, kind)
    threads = default_threads(N) if opts.threads is None else opts.threads
    Q = [np.zeros((T, n, n)) for _ in range(N)]
    lbar = [np.zeros((T, n)) for _ in range(N)]
    R = [np.zeros((T, m, m)) for m in dims]
    P = np.zeros((N, T + 1, n, n))
    zeta = np.zeros((N, T + 1, n))
    res = np.zeros((T, N))
    rel = np.zeros((T, N))
    status = np.empty((T, N), dtype=object)
    for t in range(T, 0, -1):
        k = t - 1
        Ms, parts = [], []
        for i in range(N):
            M, Delta, Omega = stage_matrices(dyn, st, F, beta, R[i], P[i], zeta[i], i, t)
            Ms.append(M)
            parts.append((Delta, Omega))
        best = [None] * N  # per player: (rel, res, Q, lbar, R, status)
        # first the smallest exact explanation; if there is none, the paper's QP with the tie-break
        for exact in (True, False):
            if exact and direct:
                sol, stat = solve_exact_psd(Ms, n, dims, tau, threads)
            else:
                sol, stat = problem.solve(
                    Ms, tau, tau_bar, opts.regularization, opts.solver, opts.solver_options, exact
                )
            if sol is None:
                if exact:
                    continue
                if fail_fast:
                    return None
                raise SolverError(
                    f"identify: the stage QP at t = {t} ({kind} constraints) ended with status "
                    f"{stat!r} (solver {opts.solver})"
                )
            for i in range(N):
                Qi, li, Ri = sol[i]
                Qi, Ri = clean_stage(Qi, Ri)
                if opts.polish:
                    Qi, li, Ri = polish_stage(Ms[i], Qi, li, Ri, kind, tau, tau_bar)
                th = theta_vector(Qi, li, Ri)
                r_rel = relative_residual(Ms[i], th)
                if best[i] is None or r_rel < best[i][0]:
                    best[i] = (r_rel, float(np.sum((Ms[i] @ th) ** 2)), Qi, li, Ri, stat)
            if max(b[0] for b in best) <= opts.residual_tol:
                break
        for i in range(N):
            rel[k, i], res[k, i], Qi, li, Ri, status[k, i] = best[i]
            Q[i][k], lbar[i][k], R[i][k] = Qi, li, Ri
            Delta, Omega = parts[i]
            P[i, t] = Qi + Delta
            zeta[i, t] = li + Omega
        if fail_fast and rel[k].max() > opts.residual_tol:
            return None
    for i in range(N):
        K0, a0 = st.K[i][0], st.alpha[i][0]
        P[i, 0] = F[0].T @ P[i, 1] @ F[0] + K0.T @ R[i][0] @ K0
        zeta[i, 0] = F[0].T @ (zeta[i, 1] - 2.0 * P[i, 1] @ beta[0]) + 2.0 * K0.T @ R[i][0] @ a0
    return dict(
        Q=tuple(Q),
        lbar=tuple(lbar),
        R=tuple(R),
        P=P,
        zeta=zeta,
        res=res,
        rel=rel,
        status=status,
        kind=kind,
        method="backward",
    )
