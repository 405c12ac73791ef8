"""ilqg_envs.irl.scoring: known answers (the truth, its scaled copy, a single-player game) and bad inputs."""

import numpy as np
import pytest

import ilqg_envs.irl as irl
from ilqg_envs.core.game import LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.errors import DatasetError, GameDimensionError, InvalidGameError


@pytest.fixture(scope="module")
def ds():
    return irl.make_dataset("paper_linear_game", "full_state", 30, seed=0)


def test_true_costs_score_zero(ds):
    s = irl.score(ds, ds.true_costs)
    assert s.kind == "costs"
    assert (
        s.policy_deviation < 1e-12
        and s.mean_state_deviation < 1e-12
        and s.mean_input_deviation < 1e-12
    )
    assert np.abs(s.regret).max() < 1e-12 and abs(s.nominal_regret) < 1e-12
    assert s.regret.shape == (9, 3) and s.regret_total.shape == (9,)


def test_scaled_costs_have_the_same_equilibrium(ds):
    c = ds.true_costs
    scaled = QuadraticCosts([3.0 * q for q in c.Q], [3.0 * v for v in c.l], [3.0 * r for r in c.R])
    s = irl.score(ds, scaled)
    assert s.policy_deviation < 1e-12 and np.abs(s.regret).max() < 1e-10


def test_true_strategy_and_true_reward_callables(ds):
    s = irl.score(ds, ds.true_strategy)
    assert s.kind == "strategy" and s.policy_deviation == 0.0 and abs(s.nominal_regret) < 1e-12
    # kept fixed on the perturbed dynamics it is no longer the equilibrium there
    assert np.all(np.isfinite(s.regret_total)) and np.abs(s.regret_total).max() > 1e-6
    r = irl.score(ds, irl.quadratic_rewards(ds.true_costs))
    assert r.kind == "rewards"
    np.testing.assert_allclose(
        r.fit_r2, 1.0, atol=1e-10
    )  # the truth is time-invariant and quadratic
    assert r.policy_deviation < 1e-8 and np.abs(r.regret).max() < 1e-8


def test_single_player_regret_is_nonnegative():
    """Oracle: with one player the true equilibrium is the LQ optimum, so any policy has regret >= 0."""
    rng = np.random.default_rng(0)
    dyn = LinearGaussianDynamics(
        np.eye(2) + 0.1 * rng.standard_normal((2, 2)),
        [rng.standard_normal((2, 1))],
        W=0.01 * np.eye(2),
        mu0=np.ones(2),
        Sigma0=0.1 * np.eye(2),
        horizon=10,
    )
    game = LQGame(dyn, QuadraticCosts([np.eye(2)], [np.array([0.3, -0.2])], [np.eye(1)]))
    ds = irl.make_dataset(game, "full_state", 10, seed=0)
    assert ds.scenario == "custom"
    wrong = QuadraticCosts([np.diag([5.0, 0.1])], [np.zeros(2)], [0.2 * np.eye(1)])
    s = irl.score(ds, wrong)
    assert np.all(s.regret >= -1e-12) and s.regret.max() > 1e-3 and s.nominal_regret > 1e-3


def test_bad_recovered_outputs(ds):
    wrong_n = QuadraticCosts([np.eye(4)] * 3, None, [np.eye(1)] * 3)
    with pytest.raises(GameDimensionError, match="paper_linear_game"):
        irl.score(ds, wrong_n)
    short = QuadraticCosts([np.eye(3)] * 3, None, [np.eye(1)] * 3, horizon=5)
    with pytest.raises(GameDimensionError, match="horizon"):
        irl.score(ds, short)
    with pytest.raises(GameDimensionError, match="shape"):
        irl.score(ds, [lambda x, u, xn, t: np.zeros((len(t), 2))] * 3)
    with pytest.raises(GameDimensionError, match="3 reward callables"):
        irl.score(ds, [lambda x, u, xn, t: np.zeros(len(t))] * 2)
    with pytest.raises(InvalidGameError, match="finite"):
        irl.score(ds, [lambda x, u, xn, t: np.full(len(t), np.nan)] * 3)
    with pytest.raises(DatasetError, match="Dataset"):
        irl.score("not a dataset", ds.true_costs)


def test_costs_of_another_scenario_are_rejected(ds):
    robots = irl.make_dataset("robots", "policy", 2, seed=0)
    with pytest.raises(GameDimensionError, match="robots"):
        irl.score(robots, ds.true_costs)
    with pytest.raises(GameDimensionError):
        irl.score(ds, robots.true_strategy)
