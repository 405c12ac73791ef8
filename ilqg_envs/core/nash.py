"""Feedback Nash equilibrium of an unconstrained LQG game (coupled Riccati recursions).

Derivation (our own, from each player's first-order conditions; docs/derivations.md, "The coupled
Riccati recursion"; compare the paper's eqs. (7a), (7b), (17) and (18), whose zeta is that of a
2 l'x cost, docs/derivations.md, "Where the printed formulas slip", item 1).
Write player i's value at time t >= 1, *including* its stage cost at t, as
V_t^i(x) = x'P_t^i x + zeta_t^i' x + c_t^i, with V_T^i(x) = x'Q_T^i x + l_T^i' x.
At time t, with the others on u^j = -K^j x - alpha^j, player i minimises
E[u^i'R^i u^i + V_{t+1}^i(A x + sum_j B^j u^j + w)]; the first-order condition is

    R^i u^i + B^i' P^i_{t+1} (A x + sum_j B^j u^j) + 1/2 B^i' zeta^i_{t+1} = 0.

Matching the x and constant parts gives one stacked linear system per t,

    Phi_t [K_t | alpha_t] = [B^i' P^i_{t+1} A_t | 1/2 B^i' zeta^i_{t+1}]_i,
    Phi_t[i, j] = delta_ij R^i_t + B^i_t' P^i_{t+1} B^j_t,

and, with F_t = A_t - sum_j B^j K^j and beta_t = sum_j B^j alpha^j,

    P_t^i    = Q_t^i + F'P^i_{t+1}F + K^i'R^iK^i
    zeta_t^i = l_t^i + F'zeta^i_{t+1} - 2 F'P^i_{t+1} beta + 2 K^i'R^i alpha^i
    c_t^i    = c_{t+1}^i + alpha^i'R^i alpha^i + beta'P^i_{t+1}beta - zeta^i_{t+1}'beta + tr(P^i_{t+1} W_t)

(the paper's zeta is half of ours: it is the recursion of a 2 l'x cost).  At t = 0 there is
no stage cost, so the expected cost is J^i = mu0'P_0 mu0 + tr(P_0 Sigma0) + zeta_0'mu0 + c_0.

The recursion is written once, on arrays with a leading batch axis, and serves both
:func:`solve_nash` (a batch of one) and :func:`solve_nash_batch`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from ..errors import GameDimensionError, SingularSystemError, SolverError
from .game import AffineStrategy, LQGame
from .validation import require_unconstrained

#: Largest condition number of a stacked matrix Phi_t that the solver accepts.
MAX_CONDITION = 1e12

__all__ = [
    "NashSolution",
    "NashBatchSolution",
    "solve_nash",
    "solve_nash_batch",
    "riccati_backward",
    "MAX_CONDITION",
]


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


@dataclass(frozen=True, eq=False)
class NashSolution:
    """The feedback Nash equilibrium of an unconstrained game.

    Attributes:
        strategy: the equilibrium :class:`AffineStrategy`.
        P: tuple of N arrays (T+1, n, n); ``P[i][t]`` is the quadratic term of player i's value at
            time t (including its stage cost at t for t >= 1; none at t = 0).
        zeta: tuple of N arrays (T+1, n), the linear terms (full, not halved as in the paper).
        c: tuple of N arrays (T+1,), the constant terms, without the x_0 uncertainty.
        expected_costs: (N,) expected cost of eq. (2) read off the value at t = 0.
        condition_numbers: (T,) condition number (1-norm) of the stacked matrix Phi_t at each t.
    """

    strategy: AffineStrategy
    P: tuple
    zeta: tuple
    c: tuple
    expected_costs: np.ndarray
    condition_numbers: np.ndarray


@dataclass(frozen=True, eq=False)
class NashBatchSolution:
    """Equilibria of b equal-shape games, as stacked arrays (batch axis first).

    Attributes: K (b, T, M, n), alpha (b, T, M), P (b, N, T+1, n, n), zeta (b, N, T+1, n),
    c (b, N, T+1), expected_costs (b, N), condition_numbers (b, T), input_dims.
    """

    K: np.ndarray
    alpha: np.ndarray
    P: np.ndarray
    zeta: np.ndarray
    c: np.ndarray
    expected_costs: np.ndarray
    condition_numbers: np.ndarray
    input_dims: tuple

    def __len__(self) -> int:
        return self.K.shape[0]

    def solution(self, k: int) -> NashSolution:
        """The k-th game's result as a :class:`NashSolution`."""
        return _to_solution(
            {key: getattr(self, key)[k : k + 1] for key in ("K", "alpha", "P", "zeta", "c")},
            self.expected_costs[k],
            self.condition_numbers[k],
            self.input_dims,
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


def solve_nash_batch(
    games: Sequence[LQGame], max_condition: float = MAX_CONDITION
) -> NashBatchSolution:
    """Solve b unconstrained games of equal shape (T, n, m_i) at once, vectorised over the batch.

    Returns a :class:`NashBatchSolution` of stacked arrays; ``.solution(k)`` gives game k's
    :class:`NashSolution`.
    """
    games = list(games)
    if not games:
        raise GameDimensionError("games: expected at least one game, found none")
    g0 = games[0]
    for k, g in enumerate(games):
        require_unconstrained(g, f"games[{k}]")
        if (g.T, g.n_states, g.input_dims) != (g0.T, g0.n_states, g0.input_dims):
            raise GameDimensionError(
                f"games[{k}]: expected shape (T, n, m) = {(g0.T, g0.n_states, g0.input_dims)} as games[0], "
                f"found {(g.T, g.n_states, g.input_dims)}"
            )
    A, B_all, Q, l, R_all, W, mu0, S0 = _stack_games(games)
    out = riccati_backward(A, B_all, Q, l, R_all, W, g0.input_dims, max_condition)
    costs = _value_costs(out["P"][:, :, 0], out["zeta"][:, :, 0], out["c"][:, :, 0], mu0, S0)
    return NashBatchSolution(
        K=out["K"],
        alpha=out["alpha"],
        P=out["P"],
        zeta=out["zeta"],
        c=out["c"],
        expected_costs=costs,
        condition_numbers=out["cond"],
        input_dims=tuple(g0.input_dims),
    )
