"""Feedback Nash equilibrium of an unconstrained LQG game (coupled Riccati recursions).

Derivation (our own, from each player's first-order conditions; compare the paper's
eq. (recatti:P), (recatti:zeta), (Keq), (alphaeq) and PAPER_NOTES.md, slip D1).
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

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from ..errors import ConstrainedGameError, GameDimensionError, SingularSystemError, SolverError
from .game import AffineStrategy, LQGame

#: Largest condition number of a stacked matrix Phi_t that the solver accepts.
MAX_CONDITION = 1e12

__all__ = ["NashSolution", "NashBatchSolution", "solve_nash", "solve_nash_batch", "riccati_backward", "MAX_CONDITION"]


def _blockdiag_R(R_list: Sequence[np.ndarray], slices) -> np.ndarray:
    """Per-player R (..., T, m_i, m_i) -> block diagonal (..., T, M, M)."""
    lead = R_list[0].shape[:-2]
    M = slices[-1].stop
    out = np.zeros(lead + (M, M))
    for r, s in zip(R_list, slices):
        out[..., s, s] = r
    return out


def _solve(Phi, rhs, t):
    """Solve the stacked systems Phi X = rhs (batched); a batch of one goes straight to LAPACK."""
    try:
        if Phi.shape[0] == 1:
            lu, piv, X, info = _dgesv(Phi[0], rhs[0])
            if info > 0:
                raise np.linalg.LinAlgError
            return X[None]
        return np.linalg.solve(Phi, rhs)
    except np.linalg.LinAlgError:
        cond = float(np.max(np.linalg.cond(Phi)))
        raise SingularSystemError(
            f"solve_nash: the stacked matrix Phi_t is singular at t = {t} (condition number {cond:.3g})",
            t=t, condition_number=cond,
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
        c (b, N, T+1), cond (b, T) condition numbers of Phi_t.

    Raises:
        SingularSystemError: Phi_t singular or with condition number above ``max_condition``.
    """
    b, T, n, _ = A.shape
    M = B_all.shape[-1]
    N = len(input_dims)
    starts = np.concatenate([[0], np.cumsum(input_dims)[:-1]]).astype(int)
    own = np.repeat(np.eye(N), input_dims, axis=1)  # (N, M): own[i, j] = 1 if input row j is player i's
    # Bd[:, t] = blockdiag(B_t^1', ..., B_t^N') (M, N n): one matmul with the stacked
    # [P^1; ...; P^N] then gives every player's B^i' P^i (.) rows at once.
    Bd = np.zeros((b, T, M, N * n))
    for i, (s0, m) in enumerate(zip(starts, input_dims)):
        Bd[:, :, s0 : s0 + m, i * n : (i + 1) * n] = np.swapaxes(B_all[..., s0 : s0 + m], -1, -2)
    BA = np.concatenate([B_all, A], axis=-1)  # (b, T, n, M + n)

    P = np.empty((b, N, T + 1, n, n))
    zeta = np.empty((b, N, T + 1, n))
    c = np.zeros((b, N, T + 1))
    K = np.empty((b, T, M, n))
    alpha = np.empty((b, T, M))
    Phi_all = np.empty((b, T, M, M))
    P[:, :, T] = Q[:, :, T - 1]
    zeta[:, :, T] = l[:, :, T - 1]

    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported below, as an error
        for t in range(T - 1, -1, -1):
            Pn, zn = P[:, :, t + 1], zeta[:, :, t + 1]
            Bt, At = B_all[:, t], A[:, t]
            Z = np.concatenate([Pn.reshape(b, N * n, n) @ BA[:, t], 0.5 * zn.reshape(b, N * n, 1)], axis=-1)
            H = Bd[:, t] @ Z  # (b, M, M + n + 1): [B'P B | B'P A | 1/2 B' zeta], rows by owner
            Phi = H[..., :M] + R_all[:, t]
            Phi_all[:, t] = Phi
            X = _solve(Phi, H[..., M:], t)
            Kt, at = X[..., :n], X[..., n]
            K[:, t], alpha[:, t] = Kt, at

            F = At - Bt @ Kt  # (b, n, n)
            beta = (Bt @ at[..., None])[..., 0]  # (b, n)
            RX = R_all[:, t] @ X  # (b, M, n + 1): [R K | R alpha]
            # per-player sums over own input rows: [K^i'R^iK^i | K^i'R^i alpha^i], (b, N, n, n + 1)
            KRX = (np.swapaxes(Kt, -1, -2)[:, None] * own[:, None, :]) @ RX[:, None]
            v = zn - 2.0 * (Pn @ beta[:, None, :, None])[..., 0]  # zeta - 2 P beta, (b, N, n)
            Pt = np.swapaxes(F, -1, -2)[:, None] @ Pn @ F[:, None] + KRX[..., :n]
            zt = (v[:, :, None, :] @ F[:, None])[:, :, 0] + 2.0 * KRX[..., n]
            if t >= 1:
                Pt = Pt + Q[:, :, t - 1]
                zt = zt + l[:, :, t - 1]
            P[:, :, t] = 0.5 * (Pt + np.swapaxes(Pt, -1, -2))
            zeta[:, :, t] = zt

    # constants c_t = c_{t+1} + alpha'R alpha + beta'P beta - zeta'beta + tr(P W), all t at once
    beta = (B_all @ alpha[..., None])[..., 0]  # (b, T, n)
    Pn, zn = P[:, :, 1:], zeta[:, :, 1:]  # (b, N, T, n, n), (b, N, T, n)
    aRa = np.add.reduceat(alpha * (R_all @ alpha[..., None])[..., 0], starts, axis=2)  # (b, T, N)
    Pbeta = (Pn @ beta[:, None, :, :, None])[..., 0]
    step = (np.swapaxes(aRa, 1, 2) + np.einsum("bitn,btn->bit", Pbeta - zn, beta)
            + np.einsum("bitnk,btkn->bit", Pn, W))
    c[:, :, :T] = np.cumsum(step[:, :, ::-1], axis=2)[:, :, ::-1]

    for name, arr, t_axis in (("P", P, 2), ("zeta", zeta, 2), ("c", c, 2), ("K", K, 1), ("alpha", alpha, 1)):
        if not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))
            t_bad = int(bad[:, t_axis].max())  # the recursion runs backward: the first failure is the latest t
            raise SolverError(
                f"solve_nash: the Riccati recursion overflowed ({name} is not finite at t = {t_bad}); "
                "the game is too unstable for this horizon or badly scaled"
            )
    cond = np.linalg.cond(Phi_all.reshape(-1, M, M)).reshape(b, T)
    if not np.all(cond <= max_condition):
        bad = np.argwhere(~(cond <= max_condition))[0]
        raise SingularSystemError(
            f"solve_nash: the stacked matrix Phi_t is badly conditioned at t = {int(bad[1])} "
            f"(condition number {cond[tuple(bad)]:.3g} > {max_condition:.0e})"
            + (f" in game {int(bad[0])} of the batch" if b > 1 else ""),
            t=int(bad[1]), condition_number=float(cond[tuple(bad)]),
        )
    return dict(K=K, alpha=alpha, P=P, zeta=zeta, c=c, cond=cond)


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
        condition_numbers: (T,) condition number of the stacked matrix Phi_t at each t.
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
        return _to_solution({key: getattr(self, key)[k : k + 1] for key in ("K", "alpha", "P", "zeta", "c")},
                            self.expected_costs[k], self.condition_numbers[k], self.input_dims)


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
    g0 = games[0]
    slices = g0.dynamics.input_slices
    A = np.stack([g.dynamics.A for g in games])
    B_all = np.stack([g.dynamics.B_all for g in games])
    Q = np.stack([np.stack(g.costs.Q) for g in games])
    l = np.stack([np.stack(g.costs.l) for g in games])
    R_all = _blockdiag_R([np.stack([g.costs.R[i] for g in games]) for i in range(g0.n_players)], slices)
    W = np.stack([g.dynamics.W for g in games])
    mu0 = np.stack([g.dynamics.mu0 for g in games])
    S0 = np.stack([g.dynamics.Sigma0 for g in games])
    return A, B_all, Q, l, R_all, W, mu0, S0


def _require_unconstrained(game, name="game"):
    if not isinstance(game, LQGame):
        raise GameDimensionError(f"{name}: expected an LQGame, found {type(game).__name__}")
    if game.is_constrained:
        raise ConstrainedGameError(
            f"{name}: has {game.constraints.n_constraints} shared constraints; solve_nash is for "
            "unconstrained games, use solve_gne for the generalized Nash equilibrium"
        )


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
    _require_unconstrained(game)
    A, B_all, Q, l, R_all, W, mu0, S0 = _stack_games([game])
    out = riccati_backward(A, B_all, Q, l, R_all, W, game.input_dims, max_condition)
    costs = _value_costs(out["P"][:, :, 0], out["zeta"][:, :, 0], out["c"][:, :, 0], mu0, S0)[0]
    return _to_solution(out, costs, out["cond"][0], game.input_dims)


def solve_nash_batch(games: Sequence[LQGame], max_condition: float = MAX_CONDITION) -> NashBatchSolution:
    """Solve b unconstrained games of equal shape (T, n, m_i) at once, vectorised over the batch.

    Returns a :class:`NashBatchSolution` of stacked arrays; ``.solution(k)`` gives game k's
    :class:`NashSolution`.
    """
    games = list(games)
    if not games:
        raise GameDimensionError("games: expected at least one game, found none")
    g0 = games[0]
    for k, g in enumerate(games):
        _require_unconstrained(g, f"games[{k}]")
        if (g.T, g.n_states, g.input_dims) != (g0.T, g0.n_states, g0.input_dims):
            raise GameDimensionError(
                f"games[{k}]: expected shape (T, n, m) = {(g0.T, g0.n_states, g0.input_dims)} as games[0], "
                f"found {(g.T, g.n_states, g.input_dims)}"
            )
    A, B_all, Q, l, R_all, W, mu0, S0 = _stack_games(games)
    out = riccati_backward(A, B_all, Q, l, R_all, W, g0.input_dims, max_condition)
    costs = _value_costs(out["P"][:, :, 0], out["zeta"][:, :, 0], out["c"][:, :, 0], mu0, S0)
    return NashBatchSolution(
        K=out["K"], alpha=out["alpha"], P=out["P"], zeta=out["zeta"], c=out["c"],
        expected_costs=costs, condition_numbers=out["cond"], input_dims=tuple(g0.input_dims),
    )
