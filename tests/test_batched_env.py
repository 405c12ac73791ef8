"""BatchedLQGameEnv: shapes, auto-reset, per-copy seeding, rewards vs eq. (2), Monte Carlo vs expected costs."""

import numpy as np
import pytest
from test_lq_env import realised_costs, varying_game

from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs import BatchedLQGameEnv, LQGameParallelEnv
from ilqg_envs.errors import ConfigError, GameDimensionError, InvalidActionError
from ilqg_envs.scenarios import paper_linear_game


def nash_actions(strategy, env, X):
    U = -X @ strategy.K_all[env.t].T - strategy.alpha_all[env.t]
    return [U[:, s] for s in strategy.input_slices]


def test_shapes_and_automatic_reset():
    game = varying_game()
    B, T, N = 5, game.T, game.n_players
    env = BatchedLQGameEnv(game, B, seed=0)
    obs, info = env.reset()
    assert obs.shape == (B, game.n_states + 1) and info["t"] == 0
    assert sorted(info) == ["clipped", "input_cost", "linear_cost", "state_cost", "t"]
    np.testing.assert_array_equal(obs[:, -1], 0.0)
    zero = [np.zeros((B, m)) for m in game.input_dims]
    for t in range(T):
        obs, rew, term, trunc, info = env.step(zero)
        assert rew.shape == (B, N) and term.shape == (B,) and trunc.shape == (B,)
        assert (
            not trunc.any()
            and term.all() == (t == T - 1)
            and term.any() == (t == T - 1)
            and info["t"] == t + 1
        )
        for k in ("state_cost", "linear_cost", "input_cost", "clipped"):
            assert info[k].shape == (B, N)
    # the last step returned the first observation of the next episode, the final one in info
    assert env.t == 0
    np.testing.assert_array_equal(obs[:, -1], 0.0)
    np.testing.assert_array_equal(info["final_observation"][:, -1], T)
    np.testing.assert_array_equal(info["final_observation"][:, :-1], info["final_state"])
    np.testing.assert_array_equal(obs[:, :-1], env.states)
    assert not np.allclose(env.states, info["final_state"])


def test_noise_free_rewards_are_stage_costs_and_returns_minus_realised_costs():
    game = varying_game(noise=False)
    B = 4
    env = BatchedLQGameEnv(game, B, seed=0, action_low=None, action_high=None)  # the exact LQ game
    env.reset()
    rng = np.random.default_rng(1)
    X = np.tile(game.dynamics.mu0, (B, 1))
    states, inputs, total = [X], [], np.zeros((B, game.n_players))
    for t in range(game.T):
        acts = [rng.standard_normal((B, m)) for m in game.input_dims]
        _, rew, _, _, info = env.step(acts)
        U = np.concatenate(acts, axis=1)
        X = X @ game.dynamics.A[t].T + U @ game.dynamics.B_all[t].T
        states.append(X)
        inputs.append(U)
        total += rew
        if t < game.T - 1:
            np.testing.assert_allclose(env.states, X, rtol=1e-12, atol=1e-12)
    S, U = np.stack(states, axis=1), np.stack(inputs, axis=1)
    for b in range(B):
        np.testing.assert_allclose(total[b], -realised_costs(game, S[b], U[b]), rtol=1e-10)
    np.testing.assert_allclose(info["episode_return"], total, rtol=1e-12)


@pytest.mark.parametrize("which", ["paper", "varying"])
def test_monte_carlo_returns_match_expected_costs_under_nash(which):
    game = paper_linear_game(constrained=False, noise=0.05) if which == "paper" else varying_game()
    strategy = solve_nash(game).strategy
    env = BatchedLQGameEnv(game, 4000, seed=77)
    obs, _ = env.reset()
    while True:
        obs, rew, term, _, info = env.step(nash_actions(strategy, env, env.states))
        if term.all():
            break
    returns = info["episode_return"]
    se = returns.std(0, ddof=1) / np.sqrt(len(returns))
    exact = -expected_costs(game, strategy)
    assert np.all(np.abs(returns.mean(0) - exact) < 4 * se), (returns.mean(0), exact, se)


def test_copies_are_independent_of_num_envs_and_equal_the_parallel_env():
    game = varying_game()
    small, big = BatchedLQGameEnv(game, 2, seed=5), BatchedLQGameEnv(game, 6, seed=5)
    small.reset()
    big.reset()
    np.testing.assert_array_equal(small.states, big.states[:2])
    assert not np.allclose(big.states[0], big.states[1])
    # copy 1 = the parallel env driven by copy 1's generator, over two episodes (auto-reset included)
    par = LQGameParallelEnv(game, dtype=np.float64)
    par.np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(5).spawn(2)[1]))
    rng = np.random.default_rng(0)
    for _episode in range(2):
        par.reset()
        np.testing.assert_allclose(par.state(), small.states[1], rtol=1e-12)
        for _t in range(game.T):
            acts = [rng.standard_normal((2, m)) for m in game.input_dims]
            _, rew, _, _, info = small.step(acts)
            _, prew, *_ = par.step({a: u[1] for a, u in zip(par.possible_agents, acts)})
            np.testing.assert_allclose(rew[1], list(prew.values()), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(info["final_state"][1], par.state(), rtol=1e-12)


def test_reset_seed_reproduces_and_different_seeds_differ():
    game = paper_linear_game()
    env = BatchedLQGameEnv(game, 3, seed=1)
    a = env.reset()[0]
    b = env.reset()[0]
    c = env.reset(seed=1)[0]
    d = BatchedLQGameEnv(game, 3, seed=2).reset()[0]
    np.testing.assert_array_equal(a, c)
    assert not np.allclose(a, b) and not np.allclose(a, d)
    ss = BatchedLQGameEnv(game, 3, seed=np.random.SeedSequence(1)).reset()[0]
    np.testing.assert_array_equal(a, ss)


def test_constraint_values_and_clipping():
    game = paper_linear_game()
    B = 3
    env = BatchedLQGameEnv(game, B, seed=0, action_low=-0.2, action_high=0.2)
    free = BatchedLQGameEnv(game, B, seed=0)
    env.reset()
    free.reset()
    acts = [np.full((B, 1), 1.0), np.full((B, 1), 0.1), np.full((B, 1), -0.5)]
    _, rew, _, _, info = env.step(acts)
    _, rew_free, *_ = free.step([np.full((B, 1), 0.2), np.full((B, 1), 0.1), np.full((B, 1), -0.2)])
    np.testing.assert_array_equal(info["clipped"], np.tile([True, False, True], (B, 1)))
    np.testing.assert_array_equal(rew, rew_free)
    x = env.states
    np.testing.assert_array_equal(np.flatnonzero(info["constraint_due"]), [0, 1])
    np.testing.assert_allclose(
        info["constraint_values"][:, :2],
        np.stack([0.5 - x[:, 0] + x[:, 1], 0.5 - x[:, 1] + x[:, 2]], 1),
        rtol=1e-12,
        atol=1e-12,
    )
    np.testing.assert_array_equal(info["constraint_values"][:, 2:], 0.0)
    assert info["constraint_complete"].sum() == 2 and info["constraint_values"].shape == (
        B,
        2 * game.T,
    )


@pytest.mark.parametrize(
    "actions,match",
    [
        ([np.zeros((3, 1))] * 2, r"actions: expected 3 arrays \(one per agent\), found 2"),
        (
            [np.zeros((3, 1)), np.zeros((2, 1)), np.zeros((3, 1))],
            r"actions\[1\]: expected shape \(3, 1\), found \(2, 1\)",
        ),
        (
            [np.zeros((3, 1)), np.zeros((3, 1)), np.full((3, 1), np.nan)],
            r"actions\[2\]: expected finite values, found nan at copy 0",
        ),
        (
            [np.zeros((3, 1)), "x", np.zeros((3, 1))],
            r"actions\[1\]: expected an array of real numbers",
        ),
        (
            {"agent_0": np.zeros((3, 1)), "agent_1": np.zeros((3, 1))},
            r"actions: missing action for agent 'agent_2'",
        ),
        (
            {
                "agent_0": np.zeros((3, 1)),
                "agent_1": np.zeros((3, 1)),
                "agent_2": np.zeros((3, 1)),
                "z": 0,
            },
            r"actions: unknown agent 'z'",
        ),
        (5, r"actions: expected a sequence of 3 arrays"),
    ],
)
def test_bad_actions_raise_and_leave_the_state_unchanged(actions, match):
    env = BatchedLQGameEnv(paper_linear_game(), 3, seed=0, action_low=-1, action_high=1)
    twin = BatchedLQGameEnv(paper_linear_game(), 3, seed=0, action_low=-1, action_high=1)
    env.reset()
    twin.reset()
    good = [np.full((3, 1), 0.3)] * 3
    env.step(good)
    twin.step(good)
    x, t = env.states, env.t
    with pytest.raises(InvalidActionError, match=match):
        env.step(actions)
    np.testing.assert_array_equal(env.states, x)
    assert env.t == t
    np.testing.assert_array_equal(env.step(good)[1], twin.step(good)[1])


def test_out_of_bounds_without_clipping_raises_and_keeps_state():
    env = BatchedLQGameEnv(
        paper_linear_game(), 2, seed=0, action_low=-1, action_high=1, clip_actions=False
    )
    env.reset()
    x = env.states
    with pytest.raises(
        InvalidActionError,
        match=r"actions\[0\]: expected values in \[-1.0, 1.0\], found 3.0 at copy 1",
    ):
        env.step([np.array([[0.0], [3.0]]), np.zeros((2, 1)), np.zeros((2, 1))])
    np.testing.assert_array_equal(env.states, x)
    assert env.t == 0


@pytest.mark.parametrize(
    "kwargs,err,match",
    [
        (dict(num_envs=0), ConfigError, r"num_envs: expected an integer >= 1, found 0"),
        (
            dict(num_envs=2, seed="s"),
            ConfigError,
            r"seed: expected an int or a numpy.random.SeedSequence, found 's'",
        ),
        (dict(num_envs=2, observation="rgb"), ConfigError, r"observation: expected one of"),
        (
            dict(num_envs=2, dtype=np.int8),
            ConfigError,
            r"dtype: expected float32 or float64, found int8",
        ),
    ],
)
def test_constructor_errors(kwargs, err, match):
    with pytest.raises(err, match=match):
        BatchedLQGameEnv(paper_linear_game(), **kwargs)


def test_game_must_be_an_lq_game():
    with pytest.raises(GameDimensionError, match=r"game: expected an LQGame, found int"):
        BatchedLQGameEnv(3, 2)


def test_onehot_and_state_only_observations():
    game = paper_linear_game()
    env = BatchedLQGameEnv(game, 2, observation="full_state_onehot_time", dtype=np.float32)
    obs, _ = env.reset()
    assert obs.dtype == np.float32 and obs.shape == (2, 3 + 21)
    obs, *_ = env.step([np.zeros((2, 1))] * 3)
    np.testing.assert_array_equal(obs[:, 3:].argmax(1), [1, 1])
    env2 = BatchedLQGameEnv(game, 2, observation="full_state")
    assert env2.reset()[0].shape == (2, 3)


def test_bench_envs_quick_smoke():
    from baselines.experiments import bench_envs

    res = bench_envs.main(
        [
            "--quick",
            "--only",
            "ilqg/LinearGaussian-v0",
            "ilqg/UnicycleRobots-v0",
            "batched",
            "--batch",
            "16",
        ]
    )
    assert set(res) == {
        "ilqg/LinearGaussian-v0",
        "ilqg/UnicycleRobots-v0",
        "BatchedLQGameEnv(paper, num_envs=16)",
    }
    assert all(isinstance(v, float) and v > 0 for v in res.values())


def test_rows_coupling_several_times_match_the_realised_states():
    from ilqg_envs.core.game import SharedConstraints

    base = paper_linear_game(constrained=False, horizon=6)
    C = np.zeros((2, 6, 3))
    C[0, 1], C[0, 4] = (
        (1.0, 0.0, 0.0),
        (0.0, 2.0, 0.0),
    )  # x^1_2 + 2 x^2_5 - 1 <= 0, complete at step 4
    C[1, 0] = (0.0, 0.0, -1.0)
    env = BatchedLQGameEnv(
        base.replace(constraints=SharedConstraints(C, np.array([-1.0, 0.25]))), 3, seed=0
    )
    env.reset()
    X = [env.states]
    infos = []
    for _ in range(6):
        *_, info = env.step([np.full((3, 1), 0.2)] * 3)
        infos.append(info)
        X.append(info.get("final_state", env.states))
    assert [list(np.flatnonzero(i["constraint_due"])) for i in infos] == [[1], [], [], [], [0], []]
    np.testing.assert_allclose(infos[0]["constraint_values"][:, 1], 0.25 - X[1][:, 2], rtol=1e-12)
    np.testing.assert_allclose(
        infos[4]["constraint_values"][:, 0], X[2][:, 0] + 2 * X[5][:, 1] - 1.0, rtol=1e-12
    )
