"""Policies from demonstrations, and identification from demonstrations in one call.

A demonstration is a sampled trajectory of the game: states x_0..x_T and every player's inputs
u_0..u_{T-1}.  With the affine policy u_t^i = -K_t^i x_t - alpha_t^i, the inputs at time t are an
affine function of the state, so K_t^i and alpha_t^i are fitted by least squares of the stacked
inputs on the regressor [x_t, 1] over the n_traj demonstrations (one fit per t serves all players).
The fit is well posed at t only when the n_traj x (n + 1) regressor has full column rank, which
needs n_traj >= n + 1 and spread in x_t (a deterministic x_0, Sigma0 = 0, gives a rank-one
regressor at t = 0).  With noise on the observed inputs the estimate is unbiased and its error
shrinks like n_traj^{-1/2}; the identified costs then reproduce the *estimated* policy (the QP
residual stays at zero thanks to the null space of M_t^i, docs/derivations.md, "The identifier's
matrices M_t^i"), so the identification
error inherits that rate.
"""

from __future__ import annotations

import numpy as np

from ..errors import GameDimensionError, InsufficientDataError, InvalidGameError
from .evaluate import simulate
from .game import AffineStrategy, LinearGaussianDynamics, LQGame, SharedConstraints
from .validation import as_float

__all__ = ["estimate_strategy", "identify_from_demonstrations", "sample_demonstrations"]


def _check_demos(states, inputs):
    X = as_float(states, "states")
    if X.ndim != 3 or X.shape[1] < 2:
        raise GameDimensionError(
            f"states: expected shape (n_traj, T+1, n) with T >= 1, found {X.shape}"
        )
    n_traj, T1, n = X.shape
    if isinstance(inputs, np.ndarray) and inputs.ndim == 3:
        inputs = [inputs]
    try:
        U = [as_float(u, f"inputs[{i}]") for i, u in enumerate(inputs)]
    except TypeError:
        raise GameDimensionError(
            f"inputs: expected a sequence of (n_traj, T, m_i) arrays, found {type(inputs).__name__}"
        ) from None
    if not U:
        raise GameDimensionError("inputs: expected at least one player, found an empty sequence")
    for i, u in enumerate(U):
        if u.ndim != 3 or u.shape[:2] != (n_traj, T1 - 1) or u.shape[2] < 1:
            raise GameDimensionError(
                f"inputs[{i}]: expected shape ({n_traj}, {T1 - 1}, m_{i}), found {u.shape}"
            )
    return X, U


def estimate_strategy(states, inputs, rcond: float | None = None) -> AffineStrategy:
    """Least-squares estimate of every player's affine policy from demonstrations.

    Args:
        states: (n_traj, T+1, n) sampled state trajectories.
        inputs: sequence of N arrays (n_traj, T, m_i), the players' inputs along them (a single
            (n_traj, T, m) array means one player).
        rcond: singular values of the regressor [x_t, 1] below ``rcond`` times the largest count
            as zero (default: numpy's, max(n_traj, n + 1) * machine epsilon).

    Returns:
        :class:`AffineStrategy` with K_t^i, alpha_t^i minimising sum over demonstrations of
        ||u_t^i + K_t^i x_t + alpha_t^i||^2 at every t.

    Raises:
        InsufficientDataError: n_traj < n + 1, or the regressor is rank deficient at some t (named).
        GameDimensionError, InvalidGameError: mis-shaped or non-finite data.
    """
    X, U = _check_demos(states, inputs)
    n_traj, T1, n = X.shape
    T = T1 - 1
    if n_traj < n + 1:
        raise InsufficientDataError(
            f"estimate_strategy: {n_traj} trajectories cannot determine an affine policy in n = {n} states "
            f"at t = 0..{T - 1}: expected at least n + 1 = {n + 1}"
        )
    U_all = np.concatenate(U, axis=2)  # (n_traj, T, M)
    M = U_all.shape[2]
    K = np.empty((T, M, n))
    alpha = np.empty((T, M))
    ones = np.ones((n_traj, 1))
    for t in range(T):
        Z = np.hstack([X[:, t], ones])
        coef, _, rank, sv = np.linalg.lstsq(Z, U_all[:, t], rcond=rcond)
        if rank < n + 1:
            raise InsufficientDataError(
                f"estimate_strategy: the regressor [x_t, 1] is rank deficient at t = {t} (rank {rank} < "
                f"n + 1 = {n + 1}; smallest singular value {sv[-1]:.3g}): the states at t = {t} do not "
                "spread over every direction (e.g. a deterministic x_0), so K_t is not determined"
            )
        K[t] = -coef[:n].T
        alpha[t] = -coef[n]
    offs = np.concatenate([[0], np.cumsum([u.shape[2] for u in U])]).astype(int)
    return AffineStrategy(
        [K[:, offs[i] : offs[i + 1]] for i in range(len(U))],
        [alpha[:, offs[i] : offs[i + 1]] for i in range(len(U))],
    )


def sample_demonstrations(
    game: LQGame, strategy: AffineStrategy, n_traj: int, input_noise: float = 0.0, seed=0
) -> tuple[np.ndarray, list]:
    """Demonstrations of ``strategy`` in ``game``: exact rollouts, with optional noise on the recorded inputs.

    Args:
        game, strategy: the game and the (equilibrium) strategy the demonstrators follow.
        n_traj: number of trajectories.
        input_noise: standard deviation of i.i.d. Gaussian noise added to every *recorded* input
            (measurement noise; the states are those of the exact rollouts).  Without it the inputs
            are exact affine functions of the states and n + 1 spread trajectories recover the
            policy exactly.
        seed: int or ``numpy.random.Generator``; every draw (rollouts, then noise) comes from it.

    Returns:
        (states (n_traj, T+1, n), inputs: list of N arrays (n_traj, T, m_i)).
    """
    if not isinstance(input_noise, (int, float)) or not np.isfinite(input_noise) or input_noise < 0:
        raise InvalidGameError(f"input_noise: expected a finite number >= 0, found {input_noise!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    roll = simulate(game, strategy, n_traj, seed=rng)
    inputs = (
        [u + input_noise * rng.standard_normal(u.shape) for u in roll.inputs]
        if input_noise > 0
        else list(roll.inputs)
    )
    return roll.states, inputs


def identify_from_demonstrations(
    dynamics: LinearGaussianDynamics,
    states,
    inputs,
    constraints: SharedConstraints | None = None,
    **options,
):
    """Estimate the policy from demonstrations (:func:`estimate_strategy`) and identify costs from it.

    Args:
        dynamics: the known dynamics (its T and n must match the demonstrations).
        states, inputs: as in :func:`estimate_strategy`.
        constraints: the known shared constraints, or None.
        **options: :class:`~ilqg_envs.core.inverse.IdentifyOptions` fields.  With estimated policies
            the constraints are never exactly active along the estimated mean; pass an
            ``active_tol`` that matches the estimation error (e.g. 1e-2).

    Returns:
        :class:`~ilqg_envs.core.inverse.Identification` whose ``.strategy`` is the estimated policy.
    """
    from .inverse import identify

    if not isinstance(dynamics, LinearGaussianDynamics):
        raise GameDimensionError(
            f"dynamics: expected LinearGaussianDynamics, found {type(dynamics).__name__}"
        )
    strategy = estimate_strategy(states, inputs)
    return identify(dynamics, strategy, constraints, **options)
