"""The forward solvers as they were when the identifier's speed goals were set: the benchmarks'
fixed denominators.

``solve_nash`` and ``solve_gne`` below are verbatim copies of ``ilqg_envs.core.nash.solve_nash``
and ``ilqg_envs.core.gne.solve_gne`` at commit 295ebba, with what they run (the Riccati recursion,
C~ and d~, Lemke's method); only the imports are adapted, and ``solve_lcp`` is Lemke's method or
the library's MILP.  The goals "identify at most 20x one solve_nash" and "... 20x one solve_gne"
are ratios to these, so a faster forward solver does not move them; the benchmarks print the
ratio to the current solvers beside it.  Do not edit them: an improvement belongs in the library.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from ilqg_envs.core.evaluate import expected_costs, propagate
from ilqg_envs.core.game import AffineStrategy, LQGame
from ilqg_envs.core.gne import (
    ACTIVE_TOL,
    GNELinearization,
    GNESolution,
    active_mask,
    augmented_linear_terms,
)
from ilqg_envs.core.lcp import LCPResult, infeasible_rows, lcp_milp
from ilqg_envs.core.nash import MAX_CONDITION, NashSolution
from ilqg_envs.core.threads import with_single_blas_thread
from ilqg_envs.core.validation import require_constrained, require_unconstrained
from ilqg_envs.errors import (
    ConfigError,
    GameDimensionError,
    InfeasibleConstraintsError,
    InvalidGameError,
    SingularSystemError,
    SolverError,
)

__all__ = ["solve_nash", "solve_gne", "lemke"]


def solve_lcp(M, q, method: str = "lemke", **options) -> LCPResult:
    """Lemke's method (frozen below) or the library's MILP."""
    return lemke(M, q) if method == "lemke" else lcp_milp(M, q, **options)


def _check_lcp(M, q):
    try:
        M = np.asarray(M, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidGameError(f"M, q: expected real arrays ({exc})") from None
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise GameDimensionError(f"M: expected a square matrix (n, n), found shape {M.shape}")
    if q.shape != (M.shape[0],):
        raise GameDimensionError(f"q: expected shape ({M.shape[0]},), found {q.shape}")
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(q))):
        which = "M" if not np.all(np.isfinite(M)) else "q"
        raise InvalidGameError(f"{which}: expected finite values, found NaN or inf")
    return M, q


def lcp_residuals(M, q, z) -> tuple[np.ndarray, float, float]:
    """(w = M z + q, complementarity max|z_i w_i|, feasibility max(0, -min z, -min w))."""
    w = M @ z + q
    if z.size == 0:
        return w, 0.0, 0.0
    comp = float(np.max(np.abs(z * w)))
    feas = float(max(0.0, -z.min(), -w.min()))
    return w, comp, feas


def _result(M, q, z, status, method, iterations, basis=None) -> LCPResult:
    w, comp, feas = lcp_residuals(M, q, z)
    return LCPResult(z, w, status, method, int(iterations), comp, feas, basis)


def _lexmin_rows(
    cand: np.ndarray,
    col: np.ndarray,
    tab: np.ndarray,
    key_cols,
    tie: float,
    prefer: int | None = None,
) -> int:
    """Lexicographic minimum ratio test over rows ``cand`` (all with col > 0).

    The keys are the tableau columns ``key_cols`` in order, [rhs, B^{-1}[:, 0], ...] (read from the
    tableau, no solve); ties in a key (within ``tie`` relative) are broken by the next, so a key is
    only read while rows still tie.  ``prefer`` (the row of z0) wins any tie in the first key.
    """
    for k, c in enumerate(key_cols):
        ratios = tab[cand, c] / col[cand]
        mn = ratios.min()
        cand = cand[ratios <= mn + tie * max(1.0, abs(mn))]
        if k == 0 and prefer is not None and prefer in cand:
            return int(prefer)
        if cand.size == 1:
            return int(cand[0])
    return int(cand[0])


def _pivot(tab: np.ndarray, r: int, c: int) -> None:
    """One Gauss-Jordan pivot on (r, c), in place: O(rows x columns), touching only the rows that change."""
    tab[r] /= tab[r, c]
    col = tab[:, c].copy()
    col[r] = 0.0
    rows = np.flatnonzero(col)
    if rows.size == col.size:
        tab -= np.outer(col, tab[r])
    elif rows.size:
        tab[rows] -= np.outer(col[rows], tab[r])


def _resolve_basis(M: np.ndarray, q: np.ndarray, basis: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """z of the final basis recomputed from the original data (z0 nonbasic), on the z-part only.

    The basis matrix B has the columns e_j of the basic w_j (j in W) and -M[:, s] of the basic z_s
    (s in S), so B x_B = q splits: the rows outside W give the |S| x |S| system
    M[R, S] z_S = -q_R (R = the rows outside W), and w_W = q_W + M[W, S] z_S needs no solve.  This
    is the full n x n solve B x_B = q reduced exactly, at the cost of |S|^3 instead of n^3 (and no
    multithreaded BLAS call on a large matrix).  ``rhs`` (the tableau's, unscaled) is the fallback
    if that block is singular.
    """
    n = q.size
    zmask = (basis >= n) & (basis < 2 * n)
    S = basis[zmask] - n
    z = np.zeros(n)
    if S.size == 0:
        return z
    in_w = np.zeros(n, dtype=bool)
    in_w[basis[basis < n]] = True
    R = np.flatnonzero(~in_w)
    try:
        if R.size != S.size:
            raise np.linalg.LinAlgError
        z[S] = np.linalg.solve(M[np.ix_(R, S)], -q[R])
    except np.linalg.LinAlgError:
        z[S] = rhs[zmask]
    return np.maximum(z, 0.0)


def lemke(
    M, q, max_iter: int | None = None, pivot_tol: float = 1e-11, tie_tol: float = 1e-10
) -> LCPResult:
    """Lemke's algorithm with the lexicographic anti-cycling rule (see the module docstring).

    Args:
        M: (n, n) any real square matrix.  q: (n,).
        max_iter: pivot limit (default 50 (n + 1)).
        pivot_tol: entries of the entering column at most this (relative to the column's
            largest entry) are treated as zero in the ratio test.
        tie_tol: relative tolerance for ties in the lexicographic ratio test.

    Returns:
        :class:`LCPResult`; ``status`` is ``"solved"``, ``"ray_termination"`` or ``"max_iterations"``.
    """
    M, q = _check_lcp(M, q)
    n = q.size
    if n == 0 or np.all(q >= 0):
        return _result(M, q, np.zeros(n), "solved", "trivial", 0)
    max_iter = 50 * (n + 1) if max_iter is None else int(max_iter)
    scale = max(1.0, float(np.abs(M).max()), float(np.abs(q).max()))
    # tableau columns: w (0..n-1) | z (n..2n-1) | z0 (2n) | rhs (2n+1);  I w - M z - e z0 = q
    tab = np.zeros((n, 2 * n + 2))
    tab[:, :n] = np.eye(n)
    tab[:, n : 2 * n] = -M / scale
    tab[:, 2 * n] = -1.0
    tab[:, 2 * n + 1] = q / scale
    basis = np.arange(n)
    z0 = 2 * n

    # z0 enters; the leaving row is the lexicographic minimum of the rows of [q, I]
    rows = np.arange(n)
    key_cols = [2 * n + 1, *range(n)]
    r = _lexmin_rows(rows, np.ones(n), tab, key_cols, tie_tol)
    leaving = basis[r]
    _pivot(tab, r, z0)
    basis[r] = z0
    status = "max_iterations"
    it = 1
    while it < max_iter:
        entering = (
            leaving + n if leaving < n else leaving - n
        )  # complement of the variable that left
        col = tab[:, entering]
        cmax = np.abs(col).max()
        cand = np.flatnonzero(col > pivot_tol * max(cmax, 1e-300))
        if cand.size == 0:
            status = "ray_termination"
            break
        z0_row = np.flatnonzero(basis == z0)
        prefer = int(z0_row[0]) if z0_row.size else None
        r = _lexmin_rows(cand, col, tab, key_cols, tie_tol, prefer)
        leaving = basis[r]
        _pivot(tab, r, entering)
        basis[r] = entering
        it += 1
        if leaving == z0:
            status = "solved"
            break

    z = np.zeros(n)
    if status == "solved":
        z = _resolve_basis(M, q, basis, tab[:, 2 * n + 1] * scale)
    else:
        zmask = (basis >= n) & (basis < 2 * n)
        z[basis[zmask] - n] = np.maximum(tab[zmask, 2 * n + 1] * scale, 0.0)
    return _result(M, q, z, status, "lemke", it, tuple(int(b) for b in basis))


def _solve(Phi, rhs, t):
    """Solve Phi X = rhs: one system (2-D) straight with LAPACK, a batch (3-D) with numpy."""
    try:
        if Phi.ndim == 2:
            lu, piv, X, info = _dgesv(Phi, rhs)
            if info > 0:
                raise np.linalg.LinAlgError
            return X
        return np.linalg.solve(Phi, rhs)
    except np.linalg.LinAlgError:
        cond = float(np.max(np.linalg.cond(Phi, 1)))
        raise SingularSystemError(
            f"solve_nash: the stacked matrix Phi_t is singular at t = {t} (condition number {cond:.3g})",
            t=t,
            condition_number=cond,
        ) from None


def riccati_backward(A, B_all, Q, l, R_all, W, input_dims, max_condition: float = MAX_CONDITION):
    """The coupled Riccati recursion on stacked arrays with a leading batch axis b.

    Args:
        A: (b, T, n, n).  B_all: (b, T, n, M), players' B side by side.
        Q: (b, N, T, n, n), index k weights x_{k+1}.  l: (b, N, T, n).
        R_all: (b, T, M, M) block diagonal.  W: (b, T, n, n).
        input_dims: (m_1, ..., m_N), summing to M.

    Returns:
        dict with K (b, T, M, n), alpha (b, T, M), P (b, N, T+1, n, n), zeta (b, N, T+1, n),
        c (b, N, T+1), cond (b, T) condition numbers of Phi_t in the 1-norm
        (||Phi||_1 ||Phi^-1||_1, from the same LU factorisation as the solve).

    Raises:
        SingularSystemError: Phi_t singular or with condition number above ``max_condition``.
    """
    b, T, n, _ = A.shape
    M = B_all.shape[-1]
    N = len(input_dims)
    n1 = n + 1
    starts = np.concatenate([[0], np.cumsum(input_dims)[:-1]]).astype(int)
    own = np.repeat(
        np.eye(N), input_dims, axis=1
    )  # (N, M): own[i, j] = 1 if input row j is player i's
    # Augmented form (the same recursion, fewer operations; docs/derivations.md, "The coupled Riccati
    # recursion"): with z = [x; 1] each player's value is
    # z' V z, V = [[P, zeta/2], [zeta'/2, c]]; the closed loop is z' = Ft z with
    # Ft = [[A - B K, -B alpha], [0, 1]] = At - Bt X, X = [K | alpha]; so
    #     V_t = Qt_t + Ft' V_{t+1} Ft + X^i' R^i X^i,   Qt = [[Q, l/2], [l'/2, 0]]
    # (plus tr(P_{t+1} W_t) in c, added after the loop), and the stacked first-order conditions
    # Phi X = [B^i' P^i A | 1/2 B^i' zeta^i]_i are blockdiag(B^i') [V^i_{1:n, :}]_i [B A 0; 0 0 1].
    Bd = np.zeros((b, T, M, N * n))  # blockdiag(B_t^1', ..., B_t^N'), (M, N n)
    for i, (s0, m) in enumerate(zip(starts, input_dims)):
        Bd[:, :, s0 : s0 + m, i * n : (i + 1) * n] = np.swapaxes(B_all[..., s0 : s0 + m], -1, -2)
    BAe = np.zeros((b, T, n1, M + n1))  # [[B, A, 0], [0, 0, 1]]
    BAe[..., :n, :M], BAe[..., :n, M : M + n], BAe[..., n, M + n] = B_all, A, 1.0
    At = np.zeros((b, T, n1, n1))
    At[..., :n, :n], At[..., n, n] = A, 1.0
    Bt_ = np.zeros((b, T, n1, M))
    Bt_[..., :n, :] = B_all
    Qt = np.zeros((b, N, T, n1, n1))
    Qt[..., :n, :n] = Q
    Qt[..., :n, n] = Qt[..., n, :n] = 0.5 * l

    V = np.empty((b, N, T + 1, n1, n1))
    X_all = np.empty((b, T, M, n1))
    Phi_all = np.empty((b, T, M, M))
    Phi_inv = np.empty((b, T, M, M))  # for the 1-norm condition numbers, solved with the same LU
    eye = np.broadcast_to(np.eye(M), (b, M, M)) if b > 1 else np.eye(M)
    V[:, :, T] = Qt[:, :, T - 1]
    # A batch of one runs on 2-D arrays (faster numpy paths); per-t views are taken once, up front.
    sq = (lambda x: x[0]) if b == 1 else (lambda x: x)
    lead = () if b == 1 else (b,)
    per_t = lambda x, axis=1: list(np.moveaxis(sq(x), axis - (b == 1), 0))  # noqa: E731
    Bd_l, BAe_l, R_l, At_l, Bt_l = (per_t(x) for x in (Bd, BAe, R_all, At, Bt_))
    Qt_l, V_l = per_t(Qt, 2), per_t(V, 2)
    X_l, Phi_l, Inv_l = per_t(X_all), per_t(Phi_all), per_t(Phi_inv)
    ownT = own[:, None, :]  # (N, 1, M)
    sw = lambda x: np.swapaxes(x, -1, -2)  # noqa: E731

    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported below, as an error
        for t in range(T - 1, -1, -1):
            Vn = V_l[t + 1]  # (..., N, n1, n1)
            H = Bd_l[t] @ (
                Vn[..., :n, :].reshape(lead + (N * n, n1)) @ BAe_l[t]
            )  # [B'PB | B'PA | B'zeta/2]
            Phi = H[..., :M] + R_l[t]
            Phi_l[t][...] = Phi
            Y = _solve(Phi, np.concatenate((H[..., M:], eye), axis=-1), t)
            X = Y[..., :n1]  # (..., M, n + 1) = [K | alpha]
            X_l[t][...] = X
            Inv_l[t][...] = Y[..., n1:]
            Ft = (At_l[t] - Bt_l[t] @ X)[..., None, :, :]
            XRX = (sw(X)[..., None, :, :] * ownT) @ (R_l[t] @ X)[
                ..., None, :, :
            ]  # (..., N, n1, n1)
            Vt = sw(Ft) @ Vn @ Ft + XRX
            if t >= 1:
                Vt += Qt_l[t - 1]
            V_l[t][...] = 0.5 * (Vt + sw(Vt))

    K, alpha = X_all[..., :n], X_all[..., n]
    P = V[..., :n, :n]
    zeta = 2.0 * V[..., :n, n]
    # the noise enters only the constants: c_t += sum_{s >= t} tr(P_{s+1} W_s)
    noise = np.einsum("bitnk,btkn->bit", P[:, :, 1:], W)
    c = V[..., n, n].copy()
    c[:, :, :T] += np.cumsum(noise[:, :, ::-1], axis=2)[:, :, ::-1]

    for name, arr, t_axis in (
        ("P", P, 2),
        ("zeta", zeta, 2),
        ("c", c, 2),
        ("K", K, 1),
        ("alpha", alpha, 1),
    ):
        if not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))
            t_bad = int(
                bad[:, t_axis].max()
            )  # the recursion runs backward: the first failure is the latest t
            raise SolverError(
                f"solve_nash: the Riccati recursion overflowed ({name} is not finite at t = {t_bad}); "
                "the game is too unstable for this horizon or badly scaled"
            )
    norm1 = lambda x: np.abs(x).sum(axis=-2).max(axis=-1)  # noqa: E731
    cond = norm1(Phi_all) * norm1(Phi_inv)  # condition numbers in the 1-norm, (b, T)
    if not np.all(cond <= max_condition):
        bad = np.argwhere(~(cond <= max_condition))[0]
        raise SingularSystemError(
            f"solve_nash: the stacked matrix Phi_t is badly conditioned at t = {int(bad[1])} "
            f"(condition number {cond[tuple(bad)]:.3g} > {max_condition:.0e})"
            + (f" in game {int(bad[0])} of the batch" if b > 1 else ""),
            t=int(bad[1]),
            condition_number=float(cond[tuple(bad)]),
        )
    return dict(
        K=np.ascontiguousarray(K),
        alpha=np.ascontiguousarray(alpha),
        P=np.ascontiguousarray(P),
        zeta=np.ascontiguousarray(zeta),
        c=c,
        cond=cond,
    )


def _value_costs(P0, zeta0, c0, mu0, Sigma0):
    """J^i = mu0'P_0 mu0 + tr(P_0 Sigma0) + zeta_0'mu0 + c_0, batched: P0 (b, N, n, n) -> (b, N)."""
    return (
        np.einsum("bn,bink,bk->bi", mu0, P0, mu0)
        + np.einsum("bink,bkn->bi", P0, Sigma0)
        + np.einsum("bin,bn->bi", zeta0, mu0)
        + c0
    )


def _to_solution(arrays, costs, cond, input_dims) -> NashSolution:
    offs = np.concatenate([[0], np.cumsum(input_dims)]).astype(int)
    K, alpha = arrays["K"][0], arrays["alpha"][0]
    strategy = AffineStrategy(
        [K[:, offs[i] : offs[i + 1]] for i in range(len(input_dims))],
        [alpha[:, offs[i] : offs[i + 1]] for i in range(len(input_dims))],
    )
    N = len(input_dims)
    return NashSolution(
        strategy=strategy,
        P=tuple(arrays["P"][0, i] for i in range(N)),
        zeta=tuple(arrays["zeta"][0, i] for i in range(N)),
        c=tuple(arrays["c"][0, i] for i in range(N)),
        expected_costs=np.asarray(costs, dtype=float),
        condition_numbers=np.asarray(cond, dtype=float),
    )


def _stack_games(games: Sequence[LQGame]):
    """The games' arrays with a leading batch axis (np.array on nested sequences: one call each)."""
    g0 = games[0]
    N = g0.n_players
    A = np.array([g.dynamics.A for g in games])
    B_all = np.concatenate([np.array([g.dynamics.B[i] for g in games]) for i in range(N)], axis=-1)
    Q = np.array([g.costs.Q for g in games])
    l = np.array([g.costs.l for g in games])
    R_all = np.array([g.costs.R_all for g in games])
    W = np.array([g.dynamics.W for g in games])
    mu0 = np.array([g.dynamics.mu0 for g in games])
    S0 = np.array([g.dynamics.Sigma0 for g in games])
    return A, B_all, Q, l, R_all, W, mu0, S0


def solve_nash(game: LQGame, max_condition: float = MAX_CONDITION) -> NashSolution:
    """Feedback Nash equilibrium of an unconstrained LQG game (one stacked solve per t).

    Args:
        game: an :class:`LQGame` without shared constraints (use ``solve_gne`` otherwise).
        max_condition: largest accepted condition number of the stacked matrix Phi_t.

    Returns:
        :class:`NashSolution` with the strategy, the value terms and the expected costs.

    Raises:
        ConstrainedGameError: the game has shared constraints.
        SingularSystemError: Phi_t is singular or badly conditioned (names t and the condition number).
    """
    require_unconstrained(game)
    A, B_all, Q, l, R_all, W, mu0, S0 = _stack_games([game])
    out = riccati_backward(A, B_all, Q, l, R_all, W, game.input_dims, max_condition)
    costs = _value_costs(out["P"][:, :, 0], out["zeta"][:, :, 0], out["c"][:, :, 0], mu0, S0)[0]
    return _to_solution(out, costs, out["cond"][0], game.input_dims)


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


@with_single_blas_thread
def solve_gne(
    game: LQGame,
    method: str = "auto",
    active_tol: float = ACTIVE_TOL,
    milp_time_limit: float = 10.0,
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
        milp_time_limit: seconds given to the MILP (fallback or ``method="milp"``).

    Returns:
        :class:`GNESolution`.

    Raises:
        InfeasibleConstraintsError: no lambda >= 0 meets the constraints; ``.rows`` lists the rows
            that cannot be met together.
        SolverError: the constraints can be met but no complementary lambda was found.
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
    milp_opts = dict(time_limit=milp_time_limit)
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
                f"(LCP {lcp.method} status {lcp.status!r}, complementarity {lcp.complementarity:.3g})"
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
