"""Best responses with the other players fixed, and the Nash gap they certify.

A strategy profile is an equilibrium when no player gains by deviating alone, so each player's
best response with the others held on their strategies is an independent check of every solver
in :mod:`ilqg_envs.core.nash` and :mod:`ilqg_envs.core.gne`:

* :func:`others_fixed`: player i's dynamics with the others on u^j = -K^j x - alpha^j,
  x_{t+1} = A^i_t x_t + B^i_t u^i_t + drift_t + w_t, A^i (T, n, n), drift (T, n).
* :func:`best_response_costs`: unconstrained games, (N,), one single-player LQ solve each
  (:func:`ilqg_envs.core.lqr.lqr_affine`, written independently of the game solver).
* :func:`constrained_best_response_costs`: games with shared constraints on the mean
  (eq. (3)), (N,): the covariance part by LQR and the mean part as a convex QP solved through
  its dual LCP (docs/derivations.md, "The constrained best response").
* :func:`nash_gap`: (N,) expected cost of eq. (2) minus the best-response cost, >= 0 up to
  round-off, about 0 at an equilibrium.
"""

from __future__ import annotations

import numpy as np

from ..errors import InfeasibleConstraintsError, SolverError
from .evaluate import expected_costs, propagate
from .game import AffineStrategy, LinearGaussianDynamics, LQGame
from .lcp import infeasible_rows, solve_lcp
from .lqr import lqr_affine
from .validation import check_game_strategy

__all__ = [
    "others_fixed",
    "best_response_costs",
    "constrained_best_response_costs",
    "nash_gap",
    "BEST_RESPONSE_CLARABEL",
    "FIT_TOL",
]


def others_fixed(dynamics: LinearGaussianDynamics, strategy: AffineStrategy, i: int):
    """Player i's dynamics with the other players on ``strategy``: x' = A_i x + B^i u^i + drift + w.

    Returns (A_i (T, n, n), drift (T, n)) with A_i = A - sum_{j != i} B^j K^j and
    drift = -sum_{j != i} B^j alpha^j.
    """
    others = np.ones(dynamics.B_all.shape[-1], dtype=bool)
    others[strategy.input_slices[i]] = False
    Bo = dynamics.B_all[..., others]
    return dynamics.A - Bo @ strategy.K_all[:, others], -np.einsum(
        "tnm,tm->tn", Bo, strategy.alpha_all[:, others]
    )


def best_response_costs(game: LQGame, strategy: AffineStrategy) -> np.ndarray:
    """(N,) each player's least expected cost over its own affine feedback, the others fixed.

    Unconstrained games only; an independent single-player LQ solve (:func:`lqr_affine`).
    """
    dyn, costs = game.dynamics, game.costs
    out = np.empty(game.n_players)
    for i in range(game.n_players):
        A_i, drift = others_fixed(dyn, strategy, i)
        out[i] = lqr_affine(
            A_i, dyn.B[i], costs.Q[i], costs.l[i], costs.R[i], dyn.W, dyn.mu0, dyn.Sigma0, drift
        )[2]
    return out


def nash_gap(game: LQGame, strategy: AffineStrategy) -> np.ndarray:
    """(N,) each player's expected cost minus its best unilateral-deviation cost (others fixed).

    Non-negative up to round-off, and about zero exactly at an equilibrium.  For games with
    shared constraints the best response must keep the expected state feasible (a convex QP in
    the player's offsets, :func:`constrained_best_response_costs`).
    """
    check_game_strategy(game, strategy)
    if game.is_constrained:
        return expected_costs(game, strategy) - constrained_best_response_costs(game, strategy)
    return expected_costs(game, strategy) - best_response_costs(game, strategy)


def _condensed_mean(A, drift, B, mu0):
    """Mean states mu_{k+1} = h_k + G_k v for x_{t+1} = A_t x_t + drift_t + B_t v_t, x_0 = mu0.

    Returns h (T, n) and G (T, n, T*m) (G_k's columns for v_j, j > k, are zero).
    """
    T, n, m = B.shape
    h = np.empty((T, n))
    G = np.zeros((T, n, T * m))
    prev_h, prev_G = mu0, np.zeros((n, T * m))
    for k in range(T):
        h[k] = A[k] @ prev_h + drift[k]
        G[k] = A[k] @ prev_G
        G[k][:, k * m : (k + 1) * m] = B[k]
        prev_h, prev_G = h[k], G[k]
    return h, G


#: Relative constraint violation of a profile treated as round-off by the best responses.
FIT_TOL = 1e-6

#: Clarabel settings of the best-response QPs: tight, because the Nash gap is a small difference
#: of two costs (with Clarabel's defaults the gap at an exact GNE is off by ~1e-7 relative).
BEST_RESPONSE_CLARABEL = dict(
    tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, tol_ktratio=1e-10
)


def constrained_best_response_costs(
    game: LQGame, strategy: AffineStrategy, solver: str = "CLARABEL", **solver_options
) -> np.ndarray:
    """(N,) each player's least expected cost over its own affine policy, the others fixed,
    subject to the shared constraints on the expected state.

    For fixed gains the cost splits into a mean part (the mean states and mean inputs) and a
    covariance part (the gains only), and the constraints act on the mean only.  Any mean input
    sequence is reachable through the offsets whatever the gains, so the best response is

        min over K^i of the covariance part   -- single-player LQR (:func:`lqr_affine`, zero mean)
      + min over mean inputs v of the mean part s.t. the constraints  -- a convex QP,

    solved exactly through its dual LCP by Lemke's method (:func:`_convex_qp_value`; robust where
    a player's feasible set collapses to a point, which trips interior-point solvers), with a
    polished cvxpy solve as the fallback.

    Args:
        game, strategy: the game (constrained or not) and the strategy every player follows.
        solver: a cvxpy solver name (default Clarabel, run with :data:`BEST_RESPONSE_CLARABEL`).
        **solver_options: passed to ``Problem.solve``.

    Raises:
        InfeasibleConstraintsError: some player cannot meet the constraints with the others' strategy
            fixed (names the player and the rows).
        SolverError: the QP solver did not reach an optimal status.
    """
    check_game_strategy(game, strategy)
    dyn, costs = game.dynamics, game.costs
    T, n = game.T, game.n_states
    cons = game.constraints if game.is_constrained else None
    mean_inputs = propagate(game, strategy).mean_inputs
    out = np.empty(game.n_players)
    for i in range(game.n_players):
        A_i, drift = others_fixed(dyn, strategy, i)
        Q, l, R = costs.Q[i], costs.l[i], costs.R[i]
        cov = lqr_affine(A_i, dyn.B[i], Q, np.zeros_like(l), R, dyn.W, np.zeros(n), dyn.Sigma0)[2]
        m = dyn.B[i].shape[-1]
        h, G = _condensed_mean(A_i, drift, dyn.B[i], dyn.mu0)
        H = np.einsum("tna,tnk,tkb->ab", G, Q, G)
        for k in range(T):
            H[k * m : (k + 1) * m, k * m : (k + 1) * m] += R[k]
        H = 0.5 * (H + H.T)
        f = np.einsum("tna,tn->a", G, 2.0 * np.einsum("tnk,tk->tn", Q, h) + l)
        c0 = float(np.einsum("tn,tnk,tk->", h, Q, h) + np.einsum("tn,tn->", l, h))
        Acon = bcon = None
        if cons is not None:
            Acon = np.einsum("otn,tna->oa", cons.C, G)
            bcon = -(np.einsum("otn,tn->o", cons.C, h) + cons.d)
            # A profile that meets the constraints only to round-off (a strategy fitted to data) keeps
            # its own point feasible: rows it violates by at most FIT_TOL (relative) are relaxed to
            # its values, so the best response is never worse than staying put.  Larger violations
            # are real and kept (the best response must repair them, or is infeasible).
            v0 = mean_inputs[i].reshape(-1)
            own = Acon @ v0
            slack = FIT_TOL * (1.0 + np.abs(bcon))
            bcon = np.where((own > bcon) & (own <= bcon + slack), own, bcon)
        try:
            value = _convex_qp_value(H, f, Acon, bcon)
            if (
                value is None
            ):  # the exact route did not certify a solution: an interior-point solve, polished
                value = _cvxpy_qp_value(H, f, Acon, bcon, i, solver, solver_options)
            if Acon is not None and np.all(Acon @ v0 <= bcon):
                stay = float(v0 @ H @ v0 + f @ v0)
                if value > stay + 1e-9 * (1.0 + abs(stay)):
                    raise SolverError(
                        f"constrained_best_response_costs: player {i}: the QP returned {value:.6g}, "
                        f"worse than the feasible current inputs ({stay:.6g})"
                    )
        except InfeasibleConstraintsError as exc:
            rows = infeasible_rows(Acon, bcon, nonneg=False)
            raise InfeasibleConstraintsError(
                f"constrained_best_response_costs: player {i} cannot meet the shared constraints with "
                f"the other players' strategies fixed; {_infeasible_rows_note(rows, str(exc))}",
                rows,
            ) from None
        out[i] = value + c0 + cov
    return out


#: What the QP routes below report when they find the constraints infeasible, in words.
_INFEASIBLE_BY = {
    "ray": "Lemke's method ended on a ray of the dual LCP",
    "infeasible": "the QP solver reported the problem infeasible",
}


def _infeasible_rows_note(rows: list[int], by: str) -> str:
    """The rows that cannot hold together or, when the Farkas test names none, what was found."""
    if rows:
        return f"rows {rows} cannot hold together"
    return (
        f"{_INFEASIBLE_BY.get(by, by)}, but the Farkas test finds no certificate beyond round-off, "
        "so no rows can be named: the constraints are at most marginally infeasible (e.g. a "
        "feasible set that shrinks to a point) or the verdict is numerical"
    )


def _convex_qp_value(H, f, A, b, feas_tol: float = 1e-9):
    """min v'Hv + f'v s.t. A v <= b (H positive definite), exactly, through its dual LCP.

    Derived in docs/derivations.md, "The constrained best response".

    With v = -(2H)^{-1}(f + A'mu) the KKT conditions are the LCP w = M mu + q >= 0, mu >= 0,
    mu'w = 0 with M = A (2H)^{-1} A' (positive semidefinite) and q = b + A (2H)^{-1} f, which
    Lemke's method solves exactly, and for a positive semidefinite M a ray proves infeasibility.
    ``b`` is relaxed by ``feas_tol (1 + |b|)`` so that a profile meeting the constraints only to
    round-off (a strategy fitted to data) keeps its feasible point.  Returns the optimal value, or
    None when the LCP route does not certify a solution (the caller then uses a QP solver); raises
    :class:`InfeasibleConstraintsError` (rows unnamed) on a proven-infeasible problem.
    """
    L = np.linalg.cholesky(2.0 * H)
    solve2H = lambda x: np.linalg.solve(L.T, np.linalg.solve(L, x))  # noqa: E731
    if A is None or A.shape[0] == 0:
        v = -solve2H(f)
        return float(v @ H @ v + f @ v)
    bt = b + feas_tol * (1.0 + np.abs(b))
    HiAt = solve2H(A.T)
    M = A @ HiAt
    q = bt + A @ solve2H(f)
    res = solve_lcp(0.5 * (M + M.T), q, method="lemke")
    if res.status == "ray_termination":
        raise InfeasibleConstraintsError("ray", None)
    if not res.success:
        return None
    v = -solve2H(f) - HiAt @ res.z
    if not np.all(A @ v <= bt + 1e-8 * (1.0 + np.abs(bt))):
        return None
    return float(v @ H @ v + f @ v)


def _cvxpy_qp_value(H, f, A, b, i, solver, solver_options) -> float:
    import cvxpy as cp

    Lh = np.linalg.cholesky(H)  # H is positive definite (R_k > 0)
    v = cp.Variable(H.shape[0])
    constraints = [] if A is None else [A @ v <= b]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(Lh.T @ v) + f @ v), constraints)
    status = _solve_with_fallback(prob, solver, solver_options)
    if status in ("infeasible", "infeasible_inaccurate"):
        raise InfeasibleConstraintsError("infeasible", None)
    if status not in ("optimal", "optimal_inaccurate"):
        raise SolverError(
            f"constrained_best_response_costs: player {i}: QP status {status!r} (solver {solver})"
        )
    return _polished_value(H, f, A, b, np.asarray(v.value))


def _solve_with_fallback(prob, solver, solver_options) -> str:
    """Solve with tight Clarabel settings (unless options are given), then with its defaults.

    The retry uses a fresh ``cp.Problem`` over the same expressions: after a failed solve cvxpy's
    cached solver state makes every later solve of the same object fail as well.
    """
    import cvxpy as cp

    attempts = (
        [dict(solver_options)]
        if solver_options or solver != "CLARABEL"
        else [dict(BEST_RESPONSE_CLARABEL), {}]
    )
    status = "solver_error"
    for opts in attempts:
        try:
            prob.solve(solver=solver, **opts)
        except cp.SolverError:
            prob = cp.Problem(prob.objective, prob.constraints)
            continue
        status = prob.status
        if status == "optimal" or status.startswith("infeasible"):
            break
        prob = cp.Problem(prob.objective, prob.constraints)
    return status


def _polished_value(H, f, A, b, v) -> float:
    """min v'Hv + f'v s.t. A v <= b, refined on the active set of the interior-point solution ``v``.

    Solves the KKT system [2H A_a'; A_a 0] [v; mu] = [-f; b_a] of the rows active at ``v``; the
    refined point is used when it is feasible with mu >= 0 (then it is the exact optimum).
    """

    def obj(x):
        return float(x @ H @ x + f @ x)

    k = H.shape[0]
    if A is None:
        return obj(np.linalg.solve(2.0 * H, -f))
    tol = 1e-7 * (1.0 + np.abs(b))
    act = (b - A @ v) <= tol
    Aa = A[act]
    KKT = np.block([[2.0 * H, Aa.T], [Aa, np.zeros((Aa.shape[0], Aa.shape[0]))]])
    sol = np.linalg.lstsq(KKT, np.concatenate([-f, b[act]]), rcond=None)[0]
    v1, mu = sol[:k], sol[k:]
    feasible = np.all(A @ v1 <= b + 1e-10 * (1.0 + np.abs(b)))
    if feasible and (mu.size == 0 or mu.min() >= -1e-9 * (1.0 + np.abs(mu).max())):
        return obj(v1)
    return obj(v)
