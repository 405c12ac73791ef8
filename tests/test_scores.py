"""Game scores against exact values: expected_costs and exact best responses are the oracles."""

import numpy as np
import pytest

from baselines.scores import (
    MIN_EPISODES,
    empirical_best_response_gap,
    episode_seeds,
    exact_scores,
    normalised_score,
    relative_regret,
    score_policy,
    weak_reference_strategy,
)
from ilqg_envs.core.best_response import nash_gap
from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.game import AffineStrategy
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs import LQGameParallelEnv
from ilqg_envs.errors import ConfigError
from ilqg_envs.scenarios.linear_gaussian import random_game
from ilqg_envs.wrappers import StrategyPolicy

GAME = random_game(n_players=2, n_states=3, n_inputs=1, horizon=6, seed=3)
NASH = solve_nash(GAME).strategy


def env():
    return LQGameParallelEnv(GAME, dtype=np.float64)


def perturbed(strategy, player=0, scale=0.3, seed=0):
    rng = np.random.default_rng(seed)
    K = [k.copy() for k in strategy.K]
    alpha = [a.copy() for a in strategy.alpha]
    K[player] = K[player] + scale * rng.standard_normal(K[player].shape)
    alpha[player] = alpha[player] + scale * rng.standard_normal(alpha[player].shape)
    return AffineStrategy(K, alpha)


def zero_strategy(game):  # built here, independently of weak_reference_strategy
    return AffineStrategy([np.zeros((game.T, m, game.n_states)) for m in game.input_dims])


def test_exact_scores_of_nash_weak_and_perturbed():
    Jn, Jw = expected_costs(GAME, NASH), expected_costs(GAME, zero_strategy(GAME))
    nash = exact_scores(GAME, NASH)
    assert np.all(nash.regret == 0) and nash.regret_total == 0
    assert np.all(nash.normalised == 1) and nash.normalised_total == 1  # exactly, by construction
    assert np.all(np.abs(nash.nash_gap) < 1e-9 * np.abs(Jn))
    weak = exact_scores(GAME, weak_reference_strategy(GAME))
    assert np.all(weak.normalised == 0) and weak.normalised_total == 0
    np.testing.assert_allclose(weak.regret, (Jw - Jn) / np.abs(Jn), rtol=1e-12)
    np.testing.assert_allclose(weak.return_mean, -Jw, rtol=1e-12)
    bad = perturbed(NASH)
    p = exact_scores(GAME, bad)
    Jp = expected_costs(GAME, bad)
    np.testing.assert_allclose(p.regret, (Jp - Jn) / np.abs(Jn), rtol=1e-12)
    np.testing.assert_allclose(p.normalised, (Jw - Jp) / (Jw - Jn), rtol=1e-12)
    assert p.regret[0] > 0.01 and p.nash_gap[0] > 0.01 * abs(
        Jn[0]
    )  # the deviating player loses, can improve
    np.testing.assert_allclose(p.nash_gap, nash_gap(GAME, bad), rtol=1e-12)


def test_nash_policy_scores_zero_regret_zero_gap_within_mc_error():
    s = score_policy(env(), StrategyPolicy(env(), NASH), n_episodes=MIN_EPISODES, entropy=1)
    assert s.exact_references and s.n_episodes == 100
    assert (
        np.all(np.abs(s.regret) < 4 * s.regret_se) and abs(s.regret_total) < 4 * s.regret_total_se
    )
    assert np.all(np.abs(s.normalised - 1) < 4 * s.normalised_se)
    assert np.all(
        np.abs(s.nash_gap) < 1e-7 * np.abs(s.nash_return)
    )  # the fit recovers the equilibrium
    assert s.fit_residual < 1e-6  # float32 actions: round-off ~1e-7 relative


def test_perturbed_policy_scores_match_exact_values_and_are_positive():
    bad = perturbed(NASH)
    exact = exact_scores(GAME, bad)
    s = score_policy(env(), StrategyPolicy(env(), bad), n_episodes=150, entropy=2)
    assert np.all(
        np.abs(s.regret - exact.regret) < 4 * s.regret_se
    )  # MC within 4 SE of the exact regret
    assert s.regret[0] > 4 * s.regret_se[0]  # positive, significantly
    np.testing.assert_allclose(
        s.nash_gap, exact.nash_gap, rtol=1e-6
    )  # the fit recovers the perturbed profile
    assert s.nash_gap[0] > 0
    weak = score_policy(
        env(), StrategyPolicy(env(), zero_strategy(GAME)), n_episodes=100, entropy=3
    )
    assert np.all(np.abs(weak.normalised) < 4 * weak.normalised_se)


def test_negative_regret_and_weak_beating_nash_are_noted():
    # agent 1 gains when agent 0 deviates in a way that helps it: find such a perturbation
    for seed in range(50):
        ex = exact_scores(GAME, perturbed(NASH, seed=seed))
        if ex.regret[1] < 0:
            break
    else:
        pytest.skip("no helpful deviation found")
    assert any(n.startswith("agent_1: negative regret") for n in ex.notes)
    assert relative_regret([1.0, 3.0], [2.0, -2.0]).tolist() == [-0.5, 2.5]
    assert normalised_score(5.0, 5.0, 1.0) == 1 and normalised_score(1.0, 5.0, 1.0) == 0
    assert np.isnan(normalised_score(1.0, 2.0, 2.0))


def test_episode_seeds_are_independent_children():
    a, b = episode_seeds(7, 200), episode_seeds(8, 200)
    assert len(set(a.tolist())) == 200 and not set(a.tolist()) & set(b.tolist())
    np.testing.assert_array_equal(a, episode_seeds(7, 200))
    assert np.all(np.diff(a) != 1)  # not seed + e
    with pytest.raises(ConfigError, match=r"n_episodes: expected an integer >= 100 .*found 10"):
        score_policy(env(), StrategyPolicy(env(), NASH), n_episodes=10)
    with pytest.raises(ConfigError, match=r"entropy: expected an int >= 0, found -1"):
        episode_seeds(-1, 3)


def test_empirical_best_response_gap_is_bounded_by_the_exact_gap():
    # agent_0 plays u = 0, agent_1 the equilibrium; a trained best response of agent_0 cannot gain
    # more than agent_0's exact Nash gap at that profile (the exact best response's gain)
    profile = AffineStrategy(
        [np.zeros_like(NASH.K[0]), NASH.K[1]], [np.zeros_like(NASH.alpha[0]), NASH.alpha[1]]
    )
    exact_gap = nash_gap(GAME, profile)[0]
    pol = StrategyPolicy(env(), profile)
    g = empirical_best_response_gap(
        env,
        pol,
        "agent_0",
        budget=512,
        algo="PPO",
        seed=0,
        n_episodes=100,
        nash_return=-expected_costs(GAME, NASH)[0],
        algo_kwargs=dict(n_steps=64, batch_size=64, n_epochs=2),
        n_envs=1,
    )
    assert g.gain <= exact_gap + 4 * g.gain_se
    assert np.isfinite(g.gain) and g.budget == 512 and np.isfinite(g.relative)


def test_nonlinear_world_references_on_common_seeds():
    from ilqg_envs.envs.intersection_env import IntersectionNonlinearEnv
    from ilqg_envs.wrappers.policies import game_view

    world = IntersectionNonlinearEnv()
    view = game_view(world)
    weak = score_policy(
        world, StrategyPolicy(view, zero_strategy(view.game)), n_episodes=100, entropy=4
    )
    assert not weak.exact_references and weak.nash_gap is None
    assert (
        np.all(weak.normalised == 0) and weak.normalised_total == 0
    )  # same seeds, same actions: exactly
    assert np.all(weak.regret_se > 0) and np.all(np.isfinite(weak.regret))
    assert any("Monte Carlo" in n for n in weak.notes)
