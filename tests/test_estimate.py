"""Policy estimation from demonstrations and identification from demonstrations.

Oracles: noise-free demonstrations determine the policy exactly (u is an exact affine function of
x); with input noise the estimate is unbiased and its error, and the error of the policy that
the identified costs reproduce, shrink like n^{-1/2}.
"""

import numpy as np
import pytest

from ilqg_envs.core.estimate import (
    estimate_strategy,
    identify_from_demonstrations,
    sample_demonstrations,
)
from ilqg_envs.core.game import LQGame
from ilqg_envs.core.gne import solve_gne
from ilqg_envs.core.inverse import reproduction_errors
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import GameDimensionError, InsufficientDataError, InvalidGameError
from ilqg_envs.scenarios.linear_gaussian import paper_linear_game, random_game


def rel_policy_error(a, b):
    x = np.concatenate([a.K_all.ravel(), a.alpha_all.ravel()])
    y = np.concatenate([b.K_all.ravel(), b.alpha_all.ravel()])
    return np.linalg.norm(x - y) / np.linalg.norm(y)


def test_noise_free_demonstrations_give_the_policy_exactly():
    game = random_game(3, 4, [1, 2, 1], 6, seed=2)
    strat = solve_nash(game).strategy
    X, U = sample_demonstrations(game, strat, n_traj=game.n_states + 1, seed=0)
    est = estimate_strategy(X, U)
    assert est.input_dims == strat.input_dims
    assert rel_policy_error(est, strat) <= 1e-9


def test_input_noise_is_as_documented():
    game = paper_linear_game(0, constrained=False)
    strat = solve_nash(game).strategy
    X, U = sample_demonstrations(game, strat, 400, input_noise=0.3, seed=1)
    exact = [-(np.einsum("tmn,rtn->rtm", k, X[:, :-1])) - a for k, a in zip(strat.K, strat.alpha)]
    resid = np.concatenate([(u - e).ravel() for u, e in zip(U, exact)])
    se = 0.3 / np.sqrt(2 * (resid.size - 1))  # standard error of a sample standard deviation
    assert abs(resid.std() - 0.3) <= 4 * se
    X2, U2 = sample_demonstrations(game, strat, 400, input_noise=0.3, seed=1)
    np.testing.assert_array_equal(X, X2)  # the seed fixes everything
    np.testing.assert_array_equal(U[0], U2[0])


def test_error_shrinks_like_one_over_sqrt_n():
    game = paper_linear_game(0, constrained=False)
    strat = solve_nash(game).strategy
    sizes = [100, 400, 1600]
    est_err, id_err = [], []
    for n in sizes:
        e1, e2 = [], []
        for rep in range(3):
            X, U = sample_demonstrations(game, strat, n, input_noise=0.05, seed=10 * n + rep)
            ident = identify_from_demonstrations(game.dynamics, X, U)
            assert ident.success, ident.message  # the null space absorbs the estimation noise
            e1.append(rel_policy_error(ident.strategy, strat))
            e2.append(reproduction_errors(ident, reference=strat)["policy"])
        est_err.append(np.mean(e1))
        id_err.append(np.mean(e2))
    assert est_err[0] > est_err[1] > est_err[2] and id_err[0] > id_err[1] > id_err[2]
    slope = np.polyfit(np.log(sizes), np.log(id_err), 1)[0]
    assert -0.75 <= slope <= -0.3, slope
    # the identified costs reproduce the estimated policy, so both errors agree
    np.testing.assert_allclose(id_err, est_err, rtol=1e-4)


def test_constrained_demonstrations_end_to_end():
    game = paper_linear_game(1)
    gne = solve_gne(game)
    X, U = sample_demonstrations(game, gne.strategy, 3000, input_noise=0.01, seed=3)
    ident = identify_from_demonstrations(game.dynamics, X, U, game.constraints, active_tol=1e-2)
    assert ident.active.sum() >= 30  # most of the ordering constraints are detected as active
    assert reproduction_errors(ident, reference=gne.strategy)["policy"] <= 0.02


def test_too_few_or_degenerate_demonstrations():
    game = random_game(2, 3, 1, 4, seed=1)
    strat = solve_nash(game).strategy
    X, U = sample_demonstrations(game, strat, 3, seed=0)
    with pytest.raises(
        InsufficientDataError, match=r"3 trajectories .* n = 3 states .* at least n \+ 1 = 4"
    ):
        estimate_strategy(X, U)
    # a deterministic x_0 (Sigma0 = 0): the regressor is rank one at t = 0
    det = LQGame(game.dynamics.replace(Sigma0=np.zeros((3, 3))), game.costs)
    X, U = sample_demonstrations(det, strat, 20, seed=0)
    with pytest.raises(InsufficientDataError, match="rank deficient at t = 0"):
        estimate_strategy(X, U)


def test_bad_shapes_and_values():
    X = np.zeros((10, 5, 3))
    with pytest.raises(
        GameDimensionError, match=r"inputs\[1\]: expected shape \(10, 4, m_1\), found \(10, 3, 1\)"
    ):
        estimate_strategy(X, [np.zeros((10, 4, 1)), np.zeros((10, 3, 1))])
    with pytest.raises(GameDimensionError, match=r"states: expected shape \(n_traj, T\+1, n\)"):
        estimate_strategy(np.zeros((10, 3)), [np.zeros((10, 2, 1))])
    X[2, 1, 0] = np.nan
    with pytest.raises(
        InvalidGameError, match=r"states: expected finite values, found nan at index \(2, 1, 0\)"
    ):
        estimate_strategy(X, [np.zeros((10, 4, 1))])
    with pytest.raises(InvalidGameError, match="input_noise: expected a finite number >= 0"):
        sample_demonstrations(
            paper_linear_game(0), solve_gne(paper_linear_game(0)).strategy, 5, input_noise=-1.0
        )
