"""Generalized Nash equilibrium of an LQG game with shared affine constraints on the mean.

Section II of the paper.  A game with shared constraints g(E x) = sum_k C[:, k] E[x_{k+1}] + d <= 0
and one shared dual lambda >= 0 has, by the KKT conditions (eq. (5)), the equilibria

    (K, alpha) = feedback Nash of the *unconstrained* game with lbar^i_k = l^i_k + C[:, k]' lambda,
    lambda >= 0,   g <= 0,   lambda' g = 0

(eq. (2) has the cost l'x with no factor 2, so the multiplier enters lbar unhalved).

**C~ and d~ exactly (eq. (8)).**  The gains K and the value matrices P do not depend on
the linear cost terms (nash.py); with K fixed, the offsets alpha and the linear value terms zeta are
*linear* in the linear terms, and the mean trajectory is affine in alpha.  So one backward pass
with a matrix of right-hand sides -- column 0 the game's own l (with mu0 driving the mean), column
1 + o the row C[o] given to every player (with zero initial mean) -- yields

    g(lambda) = C~ lambda + d~,   d~ = g at lambda = 0 (uses the game's l and mu0),
    C~[:, o]  = the change in g per unit lambda_o.

The recursion on those columns (our full zeta, see :mod:`ilqg_envs.core.nash`) is, for t = T-1..0,

    a_t = Phi_t^{-1} [1/2 B^i' Z^i_{t+1}]_i,        beta_t = sum_j B^j a^j_t,
    Z^i_t = F_t' (Z^i_{t+1} - 2 P^i_{t+1} beta_t) + 2 K^i' R^i a^i_t + L^i_{t-1}   (t >= 1),

with Z^i_T = L^i_{T-1}, and the mean columns mu_{t+1} = F_t mu_t - B_t a_t.  (The paper's printed
C~ = c'ZHG is twice this one and has three further slips, and its d~ assumes l = 0:
docs/derivations.md, "Where the printed formulas slip", items 1-4; the derivation is in
"The generalized Nash equilibrium: C~, d~ and the LCP".)

The LCP  lambda >= 0, -(C~ lambda + d~) >= 0, complementarity  is LCP(M = -C~, q = -d~); C~ is
in general neither symmetric nor definite (Remark 1), so it is solved exactly by Lemke's method
(:mod:`ilqg_envs.core.lcp`), with the MILP formulation as fallback.  The returned strategy is the
feedback Nash of the augmented game, and the residuals are measured on its exactly propagated mean
trajectory, independently of C~.

The independent certificate of a solution, each player's best response under the shared constraints
(used by ``nash_gap``), lives in :mod:`ilqg_envs.core.best_response`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, GameDimensionError, InfeasibleConstraintsError, SolverError

# constrained_best_response_costs lived here before best_response owned it; it stays importable from
# here (no cycle: best_response never imports gne)
from .best_response import constrained_best_response_costs  # noqa: F401
from .evaluate import expected_costs, propagate
from .game import AffineStrategy, LQGame, QuadraticCosts
from .lcp import MILP_NODE_LIMIT, LCPResult, infeasible_rows, solve_lcp
from .nash import NashSolution, solve_nash
from .threads import with_single_blas_thread
from .validation import require_constrained

__all__ = [
    "GNESolution",
    "GNELinearization",
    "solve_gne",
    "gne_linearization",
    "augmented_linear_terms",
    "ACTIVE_TOL",
]


#: A constraint row counts as active when g_o >= -ACTIVE_TOL * (1 + |d_o| + |C_o| |E x|_inf).
ACTIVE_TOL = 1e-8


def augmented_linear_terms(costs: QuadraticCosts, constraints, lam: np.ndarray) -> tuple:
    """lbar^i_k = l^i_k + C[:, k]' lambda for every player: tuple of N arrays (T, n)."""
    shift = np.einsum("o,otn->tn", lam, constraints.C)
    return tuple(l + shift for l in costs.l)


def _offset_response(
    game: LQGame, K_all: np.ndarray, P: np.ndarray, L: np.ndarray, mu0_cols: np.ndarray
):
    """Offsets and mean trajectories for r sets of linear terms with the gains fixed.

    The column recursion of docs/derivations.md, "The generalized Nash equilibrium: C~, d~ and the LCP".
    Everything that does not depend on the columns (Phi_t, F_t' and the masks that pick a player's
    input rows) is computed for all t before the loop; the loop body is a few (n x n) @ (n x r)
    products for all players at once and one (M x M) LAPACK solve with r right-hand sides per t.

    Args:
        K_all: (T, M, n) the gains (independent of linear terms).  P: (N, T+1, n, n) value matrices.
        L: (N, T, n, r) linear terms, column j one set (index k weights x_{k+1}).
        mu0_cols: (n, r) initial mean of each column.

    Returns:
        (a (T, M, r) offsets, mu (T+1, n, r) mean states) of each column.
    """
    from scipy.linalg.lapack import dgesv

    dyn, costs = game.dynamics, game.costs
    T, n, dims = dyn.T, dyn.n_states, dyn.input_dims
    B, M = dyn.B_all, dyn.B_all.shape[-1]
    N = len(dims)
    F = dyn.A - B @ K_all
    FT = np.swapaxes(F, -1, -2)
    R_all = costs.R_all
    r = L.shape[-1]
    own = np.repeat(np.eye(N), dims, axis=1)[
        :, :, None
    ]  # (N, M, 1): input row j belongs to player i
    BT = np.swapaxes(B, -1, -2)  # (T, M, n)
    # Phi_t = [B^i' P^i_{t+1} B_t]_i (block rows) + blkdiag(R_t), for every t at once
    BtP = np.concatenate(
        [BT[:, s] @ P[i, 1:] for i, s in enumerate(dyn.input_slices)], axis=1
    )  # (T, M, n)
    Phi = BtP @ B + R_all
    KT = np.swapaxes(K_all, -1, -2)  # (T, n, M)
    Z = L[:, T - 1].copy()  # (N, n, r)
    a = np.empty((T, M, r))
    for t in range(T - 1, -1, -1):
        Pn = P[:, t + 1]
        rhs = 0.5 * np.sum(own * (BT[t] @ Z), axis=0)  # (M, r): player i's rows from B^i' Z^i
        at = dgesv(Phi[t], rhs)[2]  # Phi_t is nonsingular: solve_nash checked it for these gains
        a[t] = at
        beta = B[t] @ at
        RA = own * (R_all[t] @ at)  # (N, M, r), player i's rows only
        Z = FT[t] @ (Z - 2.0 * (Pn @ beta)) + 2.0 * (KT[t] @ RA)
        if t >= 1:
            Z += L[:, t - 1]
    mu = np.empty((T + 1, n, r))
    mu[0] = mu0_cols
    for t in range(T):
        mu[t + 1] = F[t] @ mu[t] - B[t] @ a[t]
    return a, mu


def _constraint_response(C: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """sum_k C[:, k] mu[k]: (O, T, n) with (T, n, r) -> (O, r), over the (row, time) blocks of C that
    are not zero only (a shared constraint usually weighs one or a few time steps)."""
    O, r = C.shape[0], mu.shape[-1]
    g = np.zeros((O, r))
    used = np.any(C != 0.0, axis=2)  # (O, T)
    for k in np.flatnonzero(used.any(axis=0)):
        rows = np.flatnonzero(used[:, k])
        g[rows] += C[rows, k] @ mu[k]
    return g


@dataclass(frozen=True, eq=False)
class GNELinearization:
    """g(lambda) = C_tilde @ lambda + d_tilde (eq. (8)), exactly, for a constrained game.

    Attributes: C_tilde (O, O), d_tilde (O,), nash (the unconstrained equilibrium, lambda = 0),
    alpha_response (T, M, O) d alpha_t / d lambda, mean_response (T+1, n, O) d E[x_t] / d lambda.
    """

    C_tilde: np.ndarray
    d_tilde: np.ndarray
    nash: NashSolution
    alpha_response: np.ndarray
    mean_response: np.ndarray


def gne_linearization(game: LQGame) -> GNELinearization:
    """Exact C~ and d~ of a constrained game by one backward pass with 1 + O right-hand sides."""
    require_constrained(game)
    dyn, costs, cons = game.dynamics, game.costs, game.constraints
    base = solve_nash(game.replace(constraints=None))
    N, T, n, O = game.n_players, game.T, game.n_states, cons.n_constraints
    L = np.zeros((N, T, n, 1 + O))
    for i in range(N):
        L[i, :, :, 0] = costs.l[i]
    L[:, :, :, 1:] = np.moveaxis(cons.C, 0, -1)[None]
    mu0 = np.zeros((n, 1 + O))
    mu0[:, 0] = dyn.mu0
    a, mu = _offset_response(game, base.strategy.K_all, np.stack(base.P), L, mu0)
    g = _constraint_response(cons.C, mu[1:])
    return GNELinearization(g[:, 1:], g[:, 0] + cons.d, base, a[:, :, 1:], mu[:, :, 1:])


@dataclass(frozen=True, eq=False)
class GNESolution:
    """A generalized Nash equilibrium with one shared dual lambda (Section II).

    Attributes:
        strategy: the equilibrium :class:`AffineStrategy` (feedback Nash of the augmented game).
        lam: (O,) the shared dual lambda >= 0 (empty for an unconstrained game).
        constraint_values: (O,) g = sum_k C[:, k] E[x_{k+1}] + d at the equilibrium, from an exact
            propagation of ``strategy`` (not from C~).
        complementarity_residual: max_o |lambda_o g_o|.
        feasibility_residual: max(0, max_o g_o).
        active: (O,) bool, g_o >= -ACTIVE_TOL * scale_o.
        lbar: tuple of N arrays (T, n), the augmented linear terms l + C'lambda.
        C_tilde, d_tilde: the exact LCP data (eq. (8)), (O, O) and (O,).
        nash: :class:`NashSolution` of the augmented game (values P, zeta, c of lbar).
        expected_costs: (N,) each player's expected cost of eq. (2) with its true l.
        lcp: the :class:`~ilqg_envs.core.lcp.LCPResult` (method, status, pivots), or None.
    """

    strategy: AffineStrategy
    lam: np.ndarray
    constraint_values: np.ndarray
    complementarity_residual: float
    feasibility_residual: float
    active: np.ndarray
    lbar: tuple
    C_tilde: np.ndarray
    d_tilde: np.ndarray
    nash: NashSolution
    expected_costs: np.ndarray
    lcp: LCPResult | None


def row_scale(constraints, mean_states) -> np.ndarray:
    """(O,) the size of each row's terms, 1 + |d_o| + sum|C_o| max|E x|: the scale of its tolerances."""
    return (
        1.0
        + np.abs(constraints.d)
        + np.abs(constraints.C).sum(axis=(1, 2)) * np.abs(mean_states).max()
    )


def active_mask(constraints, mean_states, g, tol):
    """(O,) bool: row o counts as active when g_o >= -tol * row_scale_o."""
    return g >= -tol * row_scale(constraints, mean_states)


@with_single_blas_thread
def solve_gne(
    game: LQGame,
    method: str = "auto",
    active_tol: float = ACTIVE_TOL,
    milp_node_limit: int = MILP_NODE_LIMIT,
    milp_time_limit: float | None = None,
) -> GNESolution:
    """Generalized Nash equilibrium of a game with shared constraints (exact LCP on C~, d~).

    When -C~ is not a P-matrix the LCP, hence the generalized equilibrium with a shared dual, need
    not be unique; the one Lemke's method reaches is returned.  In degenerate games a row can be
    active with lambda_o = 0 (a tie); ``active`` marks it active all the same.  BLAS runs on one
    thread during the call (:mod:`ilqg_envs.core.threads`).

    Args:
        game: an :class:`LQGame`; without constraints the result is its Nash equilibrium with an
            empty lambda.
        method: LCP method: ``"auto"`` (default: Lemke, then the MILP if Lemke ends on a ray),
            ``"lemke"`` or ``"milp"`` (see :mod:`ilqg_envs.core.lcp`).
        active_tol: relative tolerance of the ``active`` mask.
        milp_node_limit: branch-and-bound nodes the MILP (fallback or ``method="milp"``) may
            explore; past it the MILP reports ``"node_limit"`` (deterministic, whatever the
            machine's load).
        milp_time_limit: seconds, or None (default) for none; reaching it raises
            :class:`~ilqg_envs.errors.SolverTimeoutError`.

    Returns:
        :class:`GNESolution`.

    Raises:
        InfeasibleConstraintsError: no lambda >= 0 meets the constraints; ``.rows`` lists the rows
            that cannot be met together.
        SolverError: the constraints can be met but no complementary lambda was found (the LCP
            method and status named, e.g. ``"node_limit"``).
        SolverTimeoutError: a ``milp_time_limit`` was given and reached.
        SingularSystemError: from the Nash solve.
    """
    if not isinstance(game, LQGame):
        raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
    if method not in ("auto", "lemke", "milp"):
        raise ConfigError(f"method: expected 'auto', 'lemke' or 'milp', found {method!r}")
    if not game.is_constrained:
        sol = solve_nash(game.replace(constraints=None))
        e = np.zeros(0)
        return GNESolution(
            sol.strategy,
            e,
            e,
            0.0,
            0.0,
            np.zeros(0, bool),
            tuple(game.costs.l),
            np.zeros((0, 0)),
            e,
            sol,
            sol.expected_costs,
            None,
        )
    lin = gne_linearization(game)
    Ct, dt = lin.C_tilde, lin.d_tilde
    milp_opts = dict(node_limit=milp_node_limit, time_limit=milp_time_limit)
    if method == "milp":
        lcp = solve_lcp(-Ct, -dt, method="milp", **milp_opts)
    else:
        lcp = solve_lcp(-Ct, -dt, method="lemke")
    if not lcp.success:
        rows = infeasible_rows(Ct, -dt, nonneg=True)
        if rows:
            raise InfeasibleConstraintsError(
                f"solve_gne: the shared constraints cannot be met by any lambda >= 0; rows {rows} "
                f"cannot hold together (LCP {lcp.method} ended with status {lcp.status!r})",
                rows,
            )
        if method == "auto":
            lcp = solve_lcp(-Ct, -dt, method="milp", **milp_opts)
        if not lcp.success:
            raise SolverError(
                f"solve_gne: the constraints are feasible but no complementary lambda was found "
                f"(LCP {lcp.method} status {lcp.status!r} after {lcp.iterations} "
                f"{'nodes' if lcp.method == 'milp' else 'pivots'}, complementarity "
                f"{lcp.complementarity:.3g})"
            )
    lam = lcp.z
    lbar = augmented_linear_terms(game.costs, game.constraints, lam)
    aug = game.replace(costs=game.costs.replace(l=lbar), constraints=None)
    nash = solve_nash(aug)
    mean = propagate(game, nash.strategy).mean_states
    g = game.constraints.values(mean)
    comp = float(np.max(np.abs(lam * g)))
    feas = float(max(0.0, g.max()))
    return GNESolution(
        strategy=nash.strategy,
        lam=lam,
        constraint_values=g,
        complementarity_residual=comp,
        feasibility_residual=feas,
        active=active_mask(game.constraints, mean, g, active_tol),
        lbar=lbar,
        C_tilde=Ct,
        d_tilde=dt,
        nash=nash,
        expected_costs=expected_costs(game, nash.strategy),
        lcp=lcp,
    )
