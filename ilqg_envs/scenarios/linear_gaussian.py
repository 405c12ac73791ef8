"""The paper's linear-Gaussian example (Section IV.A) and a random-game generator.

Every number the paper leaves open is a named module constant, documented here:

* ``PAPER_NOISE = 0.01``: process noise W_t = 0.01 I_3 (the paper gives none).
* ``PAPER_COST_RANGE = (0.5, 1.5)``: diagonal entries of Q^i and R^i drawn i.i.d. uniform in this
  range, once per game (time-invariant), from ``seed`` ("random positive entries" in the paper).
* ``PAPER_GAP = 0.5``: the shared constraints E[x^1_t - x^2_t] >= 0.5 and E[x^2_t - x^3_t] >= 0.5
  for t = 1..T, i.e. rows (-1, 1, 0) and (0, -1, 1) with d = 0.5 at every t (O = 2T rows,
  ordered t-major: row 2k is the first constraint at x_{k+1}, row 2k + 1 the second).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.evaluate import propagate
from ..core.game import LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints
from ..core.nash import solve_nash
from ..core.validation import check_bool, check_int, check_number
from ..errors import GameDimensionError
from .checks import check_bounded_below

PAPER_T = 20
PAPER_MU0 = (1.0, 0.0, -1.0)
PAPER_NOISE = 0.01
PAPER_COST_RANGE = (0.5, 1.5)
PAPER_GAP = 0.5

__all__ = ["paper_linear_game", "paper_constraints", "random_game"]


def paper_constraints(horizon: int = PAPER_T, gap: float = PAPER_GAP) -> SharedConstraints:
    """E[x^1_t - x^2_t] >= gap and E[x^2_t - x^3_t] >= gap for t = 1..T, as (C (2T, T, 3), d (2T,))."""
    C = np.zeros((2 * horizon, horizon, 3))
    for k in range(horizon):
        C[2 * k, k] = (-1.0, 1.0, 0.0)
        C[2 * k + 1, k] = (0.0, -1.0, 1.0)
    return SharedConstraints(C, np.full(2 * horizon, gap))


def paper_linear_game(
    seed: int = 0, constrained: bool = True, horizon: int = PAPER_T, noise: float = PAPER_NOISE
) -> LQGame:
    """The 3-player game of Section IV.A: x in R^3, u^i in R, A = I, B^i = e_i, l = 0.

    Args:
        seed: draws the diagonal cost entries (uniform in ``PAPER_COST_RANGE``).
        constrained: add the paper's shared ordering constraints (``paper_constraints``).
        horizon: T (20 in the paper).  noise: W_t = noise * I_3.

    Raises:
        ConfigError: an argument of the wrong kind (``constrained="no"``, ``noise=nan``, ...).
    """
    seed = check_int(seed, "seed", min=0)
    constrained = check_bool(constrained, "constrained")
    horizon = check_int(horizon, "horizon", min=1)
    noise = check_number(noise, "noise", min=0)
    rng = np.random.default_rng(seed)
    lo, hi = PAPER_COST_RANGE
    dyn = LinearGaussianDynamics(
        np.eye(3),
        [np.eye(3)[:, [i]] for i in range(3)],
        W=noise * np.eye(3),
        mu0=np.array(PAPER_MU0),
        Sigma0=np.eye(3),
        horizon=horizon,
    )
    Q = [np.diag(rng.uniform(lo, hi, 3)) for _ in range(3)]
    R = [np.diag(rng.uniform(lo, hi, 1)) for _ in range(3)]
    costs = QuadraticCosts(Q, None, R, horizon=horizon)
    game = LQGame(dyn, costs, paper_constraints(horizon) if constrained else None)
    check_bounded_below(game)
    return game


def random_game(
    n_players: int,
    n_states: int,
    n_inputs: int | Sequence[int],
    horizon: int,
    seed: int = 0,
    constrained: bool = False,
    n_constraints: int | None = None,
) -> LQGame:
    """A random time-varying LQG game with documented distributions (all from ``seed``).

    * A_t = I + G_0 / (2 sqrt n) + G_t / (10 sqrt n), G standard normal (a drifting random system).
    * B_t^i = H^i / sqrt n + H_t^i / (10 sqrt n), H standard normal.
    * Q_t^i = V V' / n + 0.1 I with V (n, n) standard normal, fixed over t; l_t^i ~ N(0, I).
    * R_t^i = U U' / m_i + 0.5 I, fixed over t.  W_t = 0.01 I, mu0 ~ N(0, I), Sigma0 = 0.1 I.
    * constrained: ``n_constraints`` (default min(3, T)) half-spaces c'E[x_{k+1}] + d <= 0 at
      distinct random times k with random unit c; d puts the unconstrained equilibrium's mean
      0.3 inside (inactive) or 0.3 outside (violated, so active at the GNE) at random, with at
      least one violated row.
    """
    for name, v in (("n_players", n_players), ("n_states", n_states), ("horizon", horizon)):
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise GameDimensionError(f"{name}: expected an integer >= 1, found {v!r}")
    seed = check_int(seed, "seed", min=0)
    constrained = check_bool(constrained, "constrained")
    m = [int(n_inputs)] * n_players if np.isscalar(n_inputs) else [int(v) for v in n_inputs]
    if len(m) != n_players or min(m) < 1:
        raise GameDimensionError(
            f"n_inputs: expected an int >= 1 or {n_players} of them, found {n_inputs!r}"
        )
    rng = np.random.default_rng(seed)
    n, T = n_states, horizon
    s = np.sqrt(n)
    A = (
        np.eye(n)
        + rng.standard_normal((n, n)) / (2 * s)
        + rng.standard_normal((T, n, n)) / (10 * s)
    )
    B = [rng.standard_normal((n, mi)) / s + rng.standard_normal((T, n, mi)) / (10 * s) for mi in m]
    Q, l, R = [], [], []
    for mi in m:
        V = rng.standard_normal((n, n))
        Q.append(V @ V.T / n + 0.1 * np.eye(n))
        l.append(rng.standard_normal((T, n)))
        U = rng.standard_normal((mi, mi))
        R.append(U @ U.T / mi + 0.5 * np.eye(mi))
    dyn = LinearGaussianDynamics(
        A, B, W=0.01 * np.eye(n), mu0=rng.standard_normal(n), Sigma0=0.1 * np.eye(n)
    )
    game = LQGame(dyn, QuadraticCosts(Q, l, R))
    check_bounded_below(game)
    if not constrained:
        return game
    O = min(3, T) if n_constraints is None else int(n_constraints)
    if not 1 <= O <= T:
        raise GameDimensionError(
            f"n_constraints: expected an integer in [1, {T}], found {n_constraints!r}"
        )
    mean = propagate(game, solve_nash(game).strategy).mean_states
    times = rng.choice(T, size=O, replace=False)
    violated = rng.random(O) < 0.5
    violated[rng.integers(O)] = True
    C = np.zeros((O, T, n))
    d = np.zeros(O)
    for o, k in enumerate(times):
        c = rng.standard_normal(n)
        c /= np.linalg.norm(c)
        C[o, k] = c
        d[o] = -c @ mean[k + 1] + (0.3 if violated[o] else -0.3)
    return game.replace(constraints=SharedConstraints(C, d))
