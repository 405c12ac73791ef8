"""The stage problems of eq. (11) and the backward pass of Algorithm 1 (docs/derivations.md,
"Identification").

At each stage t = T..1 the N players' problems are separable: first the smallest exact
explanation, min ||theta|| s.t. M_t^i theta = 0 and the constraint set; if there is none, the
paper's QP with a tie-break, min ||M theta|| + eps ||theta|| on M scaled to unit norm.

:func:`~.backward.solve_stages` runs the pass.  For the PSD set it is, by default, the Newton pass
of :mod:`.newton_pass` (the exact problems by the semismooth Newton method of :mod:`.newton_psd`,
the conic solver only for the players it leaves unsolved).  Otherwise every stage goes to
:func:`conic_stage`: the exact problem as one cvxpy problem (:class:`StageProblem`, DPP with
``cp.Parameter`` data, compiled once per shape by :func:`stage_problem`; for the PSD set
directly with Clarabel, the players in one thread pool for the pass, :mod:`.direct_psd`), then the
paper's QP, each solution polished (:mod:`.polish`).  Every stage is folded into the earlier
stages' Delta, Omega (:class:`StageResults`).
"""

from __future__ import annotations

import warnings

import numpy as np

from ...errors import SolverError
from .direct_psd import solve_exact_psd
from .options import IdentifyOptions
from .polish import clean_stage, polish_stage
from .stage_matrix import relative_residual, theta_vector

__all__ = [
    "stage_problem",
    "conic_stage",
    "stage_failure",
    "stage_bounds",
    "StageResults",
    "uses_direct_psd",
    "uses_newton",
]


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


def uses_newton(opts: IdentifyOptions, kind: str) -> bool:
    """Whether the pass runs the Newton solver (:mod:`.newton_psd`): the PSD set with
    ``stage_solver="newton"`` (the default)."""
    return kind == "psd" and opts.stage_solver == "newton"


def uses_direct_psd(opts: IdentifyOptions, kind: str) -> bool:
    """Whether the exact PSD problems go to :mod:`.direct_psd` (Clarabel without cvxpy, players in
    parallel): for the PSD set with the default solver and no caller-given solver options."""
    return kind == "psd" and opts.solver.upper() == "CLARABEL" and not opts.solver_options


def stage_problem(n, dims, kind) -> StageProblem:
    key = (n, tuple(dims), kind)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = StageProblem(n, tuple(dims), kind)
    return _PROBLEMS[key]


def stage_bounds(opts: IdentifyOptions, n: int, dims) -> tuple[float, float]:
    """(tau, tau_bar) of the constraint sets: tau_bar defaults to tau / max(n - 1, max m - 1, 1)."""
    tau = float(opts.tau)
    if opts.tau_bar is not None:
        return tau, float(opts.tau_bar)
    return tau, tau / max(n - 1, max(dims) - 1, 1)


def conic_stage(Ms, n, dims, opts: IdentifyOptions, kind: str, t: int, pool=None):
    """One stage's problems by the conic solver: per player (rel, res, Q, lbar, R, status).

    First the smallest exact explanation (directly with Clarabel for the PSD set when
    :func:`uses_direct_psd`, else through cvxpy); where it leaves a player unexplained, the paper's
    QP with the tie-break; each solution cleaned, polished (``opts.polish``) and kept if its
    relative residual is the smaller.  Returns (None, status) when the paper's QP fails.

    Args:
        Ms: the players' stage matrices M_t^i (unnormalised).  dims: their input sizes.
        t: the stage (for messages).  pool: a :class:`~.direct_psd.StagePool` for the direct path.
    """
    tau, tau_bar = stage_bounds(opts, n, dims)
    problem = stage_problem(n, dims, kind)
    direct = uses_direct_psd(opts, kind)
    best = [None] * len(Ms)  # per player: (rel, res, Q, lbar, R, status)
    for exact in (True, False):
        if exact and direct:
            sol, stat = solve_exact_psd(Ms, n, dims, tau, pool=pool)
        else:
            sol, stat = problem.solve(
                Ms, tau, tau_bar, opts.regularization, opts.solver, opts.solver_options, exact
            )
        if sol is None:
            if exact:
                continue
            return None, stat
        for i, M in enumerate(Ms):
            Qi, li, Ri = sol[i]
            Qi, Ri = clean_stage(Qi, Ri)
            if opts.polish:
                Qi, li, Ri = polish_stage(M, Qi, li, Ri, kind, tau, tau_bar)
            th = theta_vector(Qi, li, Ri)
            r_rel = relative_residual(M, th)
            if best[i] is None or r_rel < best[i][0]:
                best[i] = (r_rel, float(np.sum((M @ th) ** 2)), Qi, li, Ri, stat)
        if max(b[0] for b in best) <= opts.residual_tol:
            break
    return best, None


def stage_failure(
    t: int, kind: str, status: str, opts: IdentifyOptions, players=None
) -> SolverError:
    """The error of a stage whose paper's QP ended without a solution: stage, set, status, solver."""
    who = "" if players is None else f", players {list(players)}"
    return SolverError(
        f"identify: the stage QP at t = {t} ({kind} constraints{who}) ended with status "
        f"{status!r} (solver {opts.solver})"
    )


class StageResults:
    """The arrays a backward pass fills (player i, array index k = t - 1), and the result dict of
    :func:`solve_stages`: Q, lbar, R, P (N, T+1, n, n), zeta (N, T+1, n), res, rel, status (T, N)."""

    def __init__(self, T, n, dims, kind, method):
        N = len(dims)
        self.Q = [np.zeros((T, n, n)) for _ in range(N)]
        self.lbar = [np.zeros((T, n)) for _ in range(N)]
        self.R = [np.zeros((T, m, m)) for m in dims]
        self.P = np.zeros((N, T + 1, n, n))
        self.zeta = np.zeros((N, T + 1, n))
        self.res = np.zeros((T, N))
        self.rel = np.zeros((T, N))
        self.status = np.empty((T, N), dtype=object)
        self.kind, self.method = kind, method

    def set(self, k, i, best, Delta, Omega):
        """Stage t = k + 1 of player i: best = (rel, res, Q, lbar, R, status), and the value parts."""
        self.rel[k, i], self.res[k, i], Qi, li, Ri, self.status[k, i] = best
        self.Q[i][k], self.lbar[i][k], self.R[i][k] = Qi, li, Ri
        self.P[i, k + 1] = Qi + Delta
        self.zeta[i, k + 1] = li + Omega

    def finish(self, F, beta, st) -> dict:
        """The values at t = 0 (no stage cost there) and the result dict."""
        for i in range(len(self.Q)):
            K0, a0, R0 = st.K[i][0], st.alpha[i][0], self.R[i][0]
            P1 = self.P[i, 1]
            self.P[i, 0] = F[0].T @ P1 @ F[0] + K0.T @ R0 @ K0
            self.zeta[i, 0] = F[0].T @ (self.zeta[i, 1] - 2.0 * P1 @ beta[0]) + 2.0 * K0.T @ R0 @ a0
        return self.as_dict()

    def as_dict(self) -> dict:
        return dict(
            Q=tuple(self.Q),
            lbar=tuple(self.lbar),
            R=tuple(self.R),
            P=self.P,
            zeta=self.zeta,
            res=self.res,
            rel=self.rel,
            status=self.status,
            kind=self.kind,
            method=self.method,
        )
