"""Exact evaluation (means, covariances, expected costs) and Monte Carlo rollouts.

For a strategy u_t^i = -K_t^i x_t - alpha_t^i the closed loop is x_{t+1} = F_t x_t - beta_t + w_t
with F_t = A_t - sum_i B_t^i K_t^i and beta_t = sum_i B_t^i alpha_t^i, so

    mean:        mu_{t+1} = F_t mu_t - beta_t
    covariance:  Sigma_{t+1} = F_t Sigma_t F_t' + W_t
    cost (2):    J^i = sum_t [ mu_{t+1}'Q mu_{t+1} + tr(Q Sigma_{t+1}) + l'mu_{t+1}
                               + ubar_t'R ubar_t + tr(R K_t Sigma_t K_t') ],  ubar_t = -K mu_t - alpha.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import GameDimensionError, SolverError
from .game import AffineStrategy, LinearGaussianDynamics, LQGame
from .linalg import psd_sqrt
from .validation import check_game_strategy

__all__ = ["Propagation", "Rollouts", "closed_loop", "propagate", "expected_costs", "simulate"]


class Propagation(NamedTuple):
    """mean_states (T+1, n); mean_inputs: list of N arrays (T, m_i); covariances (T+1, n, n)."""

    mean_states: np.ndarray
    mean_inputs: list
    covariances: np.ndarray


class Rollouts(NamedTuple):
    """states (R, T+1, n); inputs: list of N arrays (R, T, m_i); costs (R, N) realised cost of eq. (2)."""

    states: np.ndarray
    inputs: list
    costs: np.ndarray


def closed_loop(dynamics: LinearGaussianDynamics, strategy: AffineStrategy):
    """(F (T, n, n), beta (T, n)) of the closed loop x_{t+1} = F_t x_t - beta_t + w_t."""
    F = dynamics.A - dynamics.B_all @ strategy.K_all
    beta = np.einsum("tnm,tm->tn", dynamics.B_all, strategy.alpha_all)
    return F, beta


def _propagate(dyn: LinearGaussianDynamics, strategy: AffineStrategy) -> Propagation:
    F, beta = closed_loop(dyn, strategy)
    T, n = dyn.T, dyn.n_states
    mu = np.empty((T + 1, n))
    S = np.empty((T + 1, n, n))
    mu[0], S[0] = dyn.mu0, dyn.Sigma0
    for t in range(T):
        mu[t + 1] = F[t] @ mu[t] - beta[t]
        s = F[t] @ S[t] @ F[t].T + dyn.W[t]
        S[t + 1] = 0.5 * (s + s.T)
    u = -np.einsum("tmn,tn->tm", strategy.K_all, mu[:T]) - strategy.alpha_all
    _require_finite("propagate", mean_states=mu, covariances=S, mean_inputs=u)
    return Propagation(mu, [u[:, s] for s in strategy.input_slices], S)


def _require_finite(where: str, **arrays) -> None:
    for name, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            raise SolverError(
                f"{where}: {name} overflowed (not finite); the closed loop is too unstable for this horizon"
            )


def propagate(game: LQGame | LinearGaussianDynamics, strategy: AffineStrategy) -> Propagation:
    """Exact mean states, mean inputs and state covariances under ``strategy``.

    Returns :class:`Propagation` (mean_states (T+1, n), mean_inputs list of (T, m_i),
    covariances (T+1, n, n)).
    """
    dyn = game.dynamics if isinstance(game, LQGame) else game
    if not isinstance(dyn, LinearGaussianDynamics):
        raise GameDimensionError(
            f"game: expected an LQGame or LinearGaussianDynamics, found {type(game).__name__}"
        )
    check_game_strategy(dyn, strategy, need_game=False)
    return _propagate(dyn, strategy)


def _expected_costs_from(game: LQGame, strategy: AffineStrategy, prop: Propagation) -> np.ndarray:
    mu, _, S = prop
    costs = game.costs
    out = np.empty(game.n_players)
    for i in range(game.n_players):
        Q, l, R, K = costs.Q[i], costs.l[i], costs.R[i], strategy.K[i]
        ubar = prop.mean_inputs[i]
        state = (
            np.einsum("tn,tnk,tk->", mu[1:], Q, mu[1:])
            + np.einsum("tnk,tkn->", Q, S[1:])
            + np.einsum("tn,tn->", l, mu[1:])
        )
        KSK = K @ S[:-1] @ np.swapaxes(K, -1, -2)
        inp = np.einsum("tm,tmk,tk->", ubar, R, ubar) + np.einsum("tmk,tkm->", R, KSK)
        out[i] = state + inp
    _require_finite("expected_costs", costs=out)
    return out


def expected_costs(game: LQGame, strategy: AffineStrategy) -> np.ndarray:
    """Exact expected cost of eq. (2) for every player, (N,): mean part plus covariance traces."""
    check_game_strategy(game, strategy)
    return _expected_costs_from(game, strategy, _propagate(game.dynamics, strategy))


def simulate(game: LQGame, strategy: AffineStrategy, n_rollouts: int, seed=0) -> Rollouts:
    """Monte-Carlo rollouts, vectorised over rollouts (the loop is over time only).

    Args:
        game, strategy: the game and the strategy every player follows.
        n_rollouts: number of independent rollouts R >= 1.
        seed: an int or a ``numpy.random.Generator``; every draw comes from it.

    Returns:
        :class:`Rollouts` with states (R, T+1, n), inputs (list of (R, T, m_i)) and the realised
        per-player cost of eq. (2), costs (R, N).
    """
    check_game_strategy(game, strategy)
    if not isinstance(n_rollouts, (int, np.integer)) or n_rollouts < 1:
        raise GameDimensionError(f"n_rollouts: expected an integer >= 1, found {n_rollouts!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    dyn, T, n = game.dynamics, game.T, game.n_states
    F, beta = closed_loop(dyn, strategy)
    # time-major work arrays (T+1, R, n), and plain 2-D matmuls per t: numpy's stacked matmul
    # does not reach BLAS for tiny inner sizes and is ~10x slower here.
    X = np.empty((T + 1, n_rollouts, n))
    X[0] = rng.standard_normal((n_rollouts, n)) @ psd_sqrt(dyn.Sigma0).T + dyn.mu0
    noise = rng.standard_normal((T, n_rollouts, n))
    Lw = psd_sqrt(dyn.W)
    M = strategy.K_all.shape[1]
    U = np.empty((T, n_rollouts, M))
    # stage costs of all players at once: Qcat_t = [Q^1_t ... Q^N_t] (n, N n), R block diagonal
    N = game.n_players
    Qcat = np.concatenate(game.costs.Q, axis=-1)  # (T, n, N n)
    Lt = np.stack(game.costs.l, axis=-1)  # (T, n, N)
    Rbd = game.costs.R_all
    owner = np.zeros((M, N))  # owner[j, i] = 1 when input row j is player i's
    for i, s in enumerate(strategy.input_slices):
        owner[s, i] = 1.0
    costs = np.zeros((n_rollouts, N))
    for t in range(T):
        np.matmul(X[t], -strategy.K_all[t].T, out=U[t])
        U[t] -= strategy.alpha_all[t]
        np.matmul(X[t], F[t].T, out=X[t + 1])
        X[t + 1] += noise[t] @ Lw[t].T
        X[t + 1] -= beta[t]
        x1, u = X[t + 1], U[t]
        costs += np.einsum("rin,rn->ri", (x1 @ Qcat[t]).reshape(n_rollouts, N, n), x1)
        costs += x1 @ Lt[t]
        costs += ((u @ Rbd[t]) * u) @ owner
    _require_finite("simulate", costs=costs)
    states = X.transpose(1, 0, 2)
    inputs = [U[..., s].transpose(1, 0, 2) for s in strategy.input_slices]
    return Rollouts(states, inputs, costs)


#: Names that moved to :mod:`ilqg_envs.core.best_response` (it builds on this module, so this
#: module cannot import them back without an import cycle).
_MOVED = ("nash_gap", "others_fixed", "best_response_costs")


def __getattr__(name):
    if name in _MOVED:
        raise AttributeError(
            f"ilqg_envs.core.evaluate.{name} moved to ilqg_envs.core.best_response.{name}"
        )
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
