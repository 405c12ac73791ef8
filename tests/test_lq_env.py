"""LQGameParallelEnv and the linear env ids: PettingZoo API, seeding, rewards vs eq. (2), errors, rendering."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.game import LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs import LQGameParallelEnv
from ilqg_envs.envs.registry import make
from ilqg_envs.errors import ConfigError, GameDimensionError, InvalidActionError
from ilqg_envs.scenarios import paper_linear_game, random_game

LINEAR_IDS = ["ilqg/LinearGaussian-v0", "ilqg/RandomLQGame-v0"]


def varying_game(seed=3, noise=True):
    """A coupled game in which A, B, Q, l, R all vary with t (catches any time-index slip)."""
    g = random_game(3, 4, [1, 2, 2], 12, seed=seed)
    T = g.T
    s = 0.5 + np.arange(T) / T
    Q = [q * s[:, None, None] for q in g.costs.Q]
    R = [r * s[::-1, None, None] for r in g.costs.R]
    dyn = (
        g.dynamics if noise else g.dynamics.replace(W=np.zeros((T, 4, 4)), Sigma0=np.zeros((4, 4)))
    )
    return LQGame(dyn, QuadraticCosts(Q, g.costs.l, R))


def run_episode(env, policy=None, seed=None):
    """Roll one episode; returns (rewards (T, N), infos list, observations list)."""
    obs, _ = env.reset(seed=seed)
    rewards, infos, observations = [], [], [obs]
    while env.agents:
        if policy is None:
            actions = {a: env.action_space(a).sample() for a in env.agents}
        else:
            actions = policy(env)
        obs, rew, term, trunc, info = env.step(actions)
        rewards.append([rew[a] for a in env.possible_agents])
        infos.append(info)
        observations.append(obs)
    return np.array(rewards), infos, observations


def strategy_policy(strategy):
    def policy(env):
        x = env.trajectory()[0][-1]
        us = strategy.act(env.t, x)
        return {a: u for a, u in zip(env.possible_agents, us)}

    return policy


def realised_costs(game, states, inputs):
    """Eq. (2) on one realised trajectory, written out term by term (index k of Q, l weights x_{k+1})."""
    out = np.zeros(game.n_players)
    for i, s in enumerate(game.dynamics.input_slices):
        Q, l, R = game.costs.Q[i], game.costs.l[i], game.costs.R[i]
        for k in range(game.T):
            x1, u = states[k + 1], inputs[k, s]
            out[i] += x1 @ Q[k] @ x1 + l[k] @ x1 + u @ R[k] @ u
    return out


# --- PettingZoo API ----------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", LINEAR_IDS)
def test_parallel_api_and_seed_tests_pass_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make(env_id), num_cycles=100)
        parallel_seed_test(lambda: make(env_id), num_cycles=100)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(observation="full_state"),
        dict(observation="full_state_onehot_time"),
        dict(action_low=-0.5, action_high=0.5),
        dict(dtype=np.float64),
    ],
)
def test_api_test_passes_for_options(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make("ilqg/RandomLQGame-v0", **kwargs), num_cycles=50)


def test_episode_end_at_the_horizon_terminates_every_agent_and_empties_agents():
    env = make("ilqg/LinearGaussian-v0")
    env.reset(seed=0)
    for t in range(20):
        assert env.agents == env.possible_agents
        _, _, term, trunc, _ = env.step({a: np.zeros(1) for a in env.agents})
        assert not any(trunc.values())
        assert all(term.values()) == (t == 19) and any(term.values()) == (t == 19)
    assert env.agents == [] and env.t == 20
    with pytest.raises(InvalidActionError, match=r"episode is over"):
        env.step({a: np.zeros(1) for a in env.possible_agents})


def test_max_cycles_shortens_the_episode():
    env = make("ilqg/LinearGaussian-v0", max_cycles=5)
    rewards, _, _ = run_episode(env, seed=0)
    assert rewards.shape == (5, 3)


def test_spaces_are_cached_objects_and_observations_belong_to_them():
    env = make("ilqg/RandomLQGame-v0", n_inputs=[1, 2, 3])
    for a, m in zip(env.possible_agents, (1, 2, 3)):
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a) is env.action_space(a)
        assert env.action_space(a).shape == (m,) and env.action_space(a).dtype == np.float32
    obs, _ = env.reset(seed=0)
    for a in env.possible_agents:
        assert env.observation_space(a).contains(obs[a])


def test_observation_layouts_hold_state_and_time():
    game = paper_linear_game()
    envs = {
        lay: LQGameParallelEnv(game, observation=lay, dtype=np.float64)
        for lay in ("full_state_time", "full_state", "full_state_onehot_time")
    }
    for env in envs.values():
        env.reset(seed=4)
        for _ in range(3):
            obs, *_ = env.step({a: np.ones(1) for a in env.agents})
    x = envs["full_state"].state()
    np.testing.assert_array_equal(obs["agent_0"][:3], envs["full_state_onehot_time"].state())
    o = {lay: e._observe(e.t, e.state()) for lay, e in envs.items()}
    np.testing.assert_array_equal(o["full_state"], x)
    np.testing.assert_array_equal(o["full_state_time"], np.r_[x, 3.0])
    onehot = np.zeros(21)
    onehot[3] = 1.0
    np.testing.assert_array_equal(o["full_state_onehot_time"], np.r_[x, onehot])
    assert envs["full_state_time"].state_space.shape == (3,)


# --- seeding ----------------------------------------------------------------------------------------


def test_same_seed_same_episode_different_seed_differs():
    env1, env2 = make("ilqg/RandomLQGame-v0"), make("ilqg/RandomLQGame-v0")
    acts = [
        {a: np.full(2, 0.1 * t, dtype=np.float32) for a in env1.possible_agents} for t in range(20)
    ]

    def episode(env, seed):
        obs, _ = env.reset(seed=seed)
        out = [obs["agent_0"]]
        for t in range(20):
            obs, rew, *_ = env.step(acts[t])
            out.append(np.r_[obs["agent_0"], list(rew.values())])
        return np.concatenate(out)

    a, b, c = episode(env1, 7), episode(env2, 7), episode(env2, 8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # without a seed, reset continues the generator: a new episode, yet reproducible from the first seed
    d1 = episode(env1, None)
    episode(env2, 7)
    d2 = episode(env2, None)
    np.testing.assert_array_equal(d1, d2)
    assert not np.allclose(d1, a)


def test_constructor_seed_fixes_the_first_unseeded_reset():
    a = make("ilqg/LinearGaussian-v0", seed=5)
    b = make("ilqg/LinearGaussian-v0", seed=5)
    np.testing.assert_array_equal(a.reset()[0]["agent_0"], b.reset()[0]["agent_0"])
    np.testing.assert_array_equal(
        a.action_space("agent_1").sample(), b.action_space("agent_1").sample()
    )


def test_initial_state_and_noise_have_the_game_distribution():
    # x0 ~ N(mu0, Sigma0) and, with zero inputs and A = I, x1 - x0 = w0 ~ N(0, W): sample moments
    game = paper_linear_game(noise=0.04)
    env = LQGameParallelEnv(game, dtype=np.float64)
    R = 3000
    x0, w0 = np.empty((R, 3)), np.empty((R, 3))
    env.reset(seed=11)
    for r in range(R):
        env.reset()
        x0[r] = env.state()
        env.step({a: np.zeros(1) for a in env.agents})
        w0[r] = env.state() - x0[r]
    se = np.sqrt(np.diag(game.dynamics.Sigma0) / R)
    assert np.all(np.abs(x0.mean(0) - game.dynamics.mu0) < 4 * se)
    # variance of a Gaussian sample variance: 2 s^4 / (R - 1)
    for sample, cov in ((x0, game.dynamics.Sigma0), (w0, game.dynamics.W[0])):
        var = np.diag(cov)
        assert np.all(np.abs(sample.var(0, ddof=1) - var) < 4 * np.sqrt(2 * var**2 / (R - 1)))
        assert abs(np.corrcoef(sample.T)[0, 1]) < 4 / np.sqrt(R)


# --- dynamics and rewards ----------------------------------------------------------------------------


def test_noise_free_episode_follows_the_dynamics_and_rewards_are_stage_costs():
    game = varying_game(noise=False)
    dyn, costs = game.dynamics, game.costs
    env = LQGameParallelEnv(
        game, dtype=np.float64, action_low=None, action_high=None
    )  # the exact LQ game
    rng = np.random.default_rng(0)
    acts = [[rng.standard_normal(m) for m in game.input_dims] for _ in range(game.T)]
    env.reset(seed=0)
    x = dyn.mu0.copy()
    for t in range(game.T):
        _, rew, _, _, info = env.step(dict(zip(env.possible_agents, acts[t])))
        x1 = dyn.A[t] @ x + sum(B[t] @ u for B, u in zip(dyn.B, acts[t]))
        np.testing.assert_allclose(env.state(), x1, rtol=1e-12, atol=1e-12)
        for i, a in enumerate(env.possible_agents):
            sc = x1 @ costs.Q[i][t] @ x1
            lc = costs.l[i][t] @ x1
            ic = acts[t][i] @ costs.R[i][t] @ acts[t][i]
            np.testing.assert_allclose(
                [info[a]["state_cost"], info[a]["linear_cost"], info[a]["input_cost"]],
                [sc, lc, ic],
                rtol=1e-12,
                atol=1e-12,
            )
            assert rew[a] == -info[a]["cost"]
            np.testing.assert_allclose(rew[a], -(sc + lc + ic), rtol=1e-12)
            assert info[a]["t"] == t + 1 and info[a]["clipped"] is False
        x = x1


def test_returns_equal_minus_realised_costs():
    game = varying_game()
    env = LQGameParallelEnv(game)
    rewards, _, _ = run_episode(env, seed=2)
    states, inputs = env.trajectory()
    np.testing.assert_allclose(rewards.sum(0), -realised_costs(game, states, inputs), rtol=1e-10)


@pytest.mark.parametrize("which", ["paper", "varying"])
def test_monte_carlo_returns_match_expected_costs_under_nash(which):
    game = paper_linear_game(constrained=False, noise=0.05) if which == "paper" else varying_game()
    strategy = solve_nash(game).strategy
    env_game = paper_linear_game(constrained=True, noise=0.05) if which == "paper" else game
    env = LQGameParallelEnv(env_game, dtype=np.float64)
    env.reset(seed=123)
    R = 1500
    returns = np.array([run_episode(env, strategy_policy(strategy))[0].sum(0) for _ in range(R)])
    se = returns.std(0, ddof=1) / np.sqrt(R)
    exact = -expected_costs(game, strategy)
    assert np.all(np.abs(returns.mean(0) - exact) < 4 * se), (returns.mean(0), exact, se)


def test_constraint_values_of_the_realised_states():
    env = make("ilqg/LinearGaussian-v0")
    _, infos, _ = run_episode(env, seed=3)
    states, _ = env.trajectory()
    O = 2 * env.T
    for t, info in enumerate(infos):
        x = states[t + 1]
        for a in env.possible_agents:
            vals, due, done = (
                info[a][k] for k in ("constraint_values", "constraint_due", "constraint_complete")
            )
            assert vals.shape == due.shape == done.shape == (O,)
            np.testing.assert_array_equal(np.flatnonzero(due), [2 * t, 2 * t + 1])
            np.testing.assert_array_equal(done, np.arange(O) < 2 * t + 2)
            # E[x1 - x2] >= 0.5 and E[x2 - x3] >= 0.5 written as g <= 0
            np.testing.assert_allclose(
                vals[due], [0.5 - (x[0] - x[1]), 0.5 - (x[1] - x[2])], rtol=1e-12, atol=1e-12
            )
            np.testing.assert_array_equal(vals[~done], 0.0)


def test_rows_coupling_several_times_are_reported_when_complete():
    base = paper_linear_game(constrained=False, horizon=6)
    C = np.zeros((2, 6, 3))
    C[0, 1], C[0, 4] = (
        (1.0, 0.0, 0.0),
        (0.0, 2.0, 0.0),
    )  # x^1_2 + 2 x^2_5 - 1 <= 0, complete at step 4
    C[1, 0] = (0.0, 0.0, -1.0)
    game = base.replace(constraints=SharedConstraints(C, np.array([-1.0, 0.25])))
    env = LQGameParallelEnv(game, dtype=np.float64)
    _, infos, _ = run_episode(env, seed=0)
    x = env.trajectory()[0]
    rows = [list(np.flatnonzero(i["agent_0"]["constraint_due"])) for i in infos]
    assert rows == [[1], [], [], [], [0], []]
    assert [list(i["agent_0"]["constraint_complete"]) for i in infos] == [[False, True]] * 4 + [
        [True, True]
    ] * 2
    np.testing.assert_allclose(
        infos[0]["agent_2"]["constraint_values"], [0.0, 0.25 - x[1, 2]], rtol=1e-12
    )
    np.testing.assert_allclose(
        infos[4]["agent_1"]["constraint_values"],
        [x[2, 0] + 2 * x[5, 1] - 1.0, 0.25 - x[1, 2]],
        rtol=1e-12,
    )


def test_unconstrained_infos_carry_no_constraint_keys():
    env = make("ilqg/LinearGaussian-v0", constrained=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step({a: np.zeros(1) for a in env.agents})
    assert "constraint_values" not in info["agent_0"]


# --- bounds and bad actions -------------------------------------------------------------------------


def test_out_of_bounds_actions_are_clipped_and_reported():
    game = paper_linear_game()
    env = LQGameParallelEnv(
        game, action_low=[-0.1, -1.0, -1.0], action_high={"agent_0": 0.1}, dtype=np.float64
    )
    ref = LQGameParallelEnv(game, dtype=np.float64)
    env.reset(seed=1)
    ref.reset(seed=1)
    _, rew, _, _, info = env.step({"agent_0": [5.0], "agent_1": [-3.0], "agent_2": [0.5]})
    _, rew_ref, _, _, _ = ref.step({"agent_0": [0.1], "agent_1": [-1.0], "agent_2": [0.5]})
    assert [info[a]["clipped"] for a in env.possible_agents] == [True, True, False]
    np.testing.assert_array_equal(info["agent_0"]["applied_action"], [0.1])
    np.testing.assert_array_equal(info["agent_1"]["applied_action"], [-1.0])
    np.testing.assert_array_equal(env.state(), ref.state())
    assert rew == rew_ref
    assert env.action_space("agent_0").high[0] == np.float32(0.1)


def _bad_actions():
    ok = {"agent_0": np.zeros(1), "agent_1": np.zeros(1), "agent_2": np.zeros(1)}
    return [
        ({"agent_0": np.zeros(1), "agent_1": np.zeros(1)}, r"missing action for agent 'agent_2'"),
        ({**ok, "agent_9": np.zeros(1)}, r"unknown agent 'agent_9'"),
        (
            {"agent_0": np.zeros(1), "agent_1": np.zeros(1), "bob": np.zeros(1)},
            r"unknown agent 'bob'",
        ),
        (
            {**ok, "agent_1": np.zeros(2)},
            r"actions\['agent_1'\]: expected shape \(1,\), found \(2,\)",
        ),
        (
            {**ok, "agent_1": np.zeros((1, 1))},
            r"actions\['agent_1'\]: expected shape \(1,\), found \(1, 1\)",
        ),
        (
            {**ok, "agent_2": np.array([np.nan])},
            r"actions\['agent_2'\]: expected finite values, found nan",
        ),
        (
            {**ok, "agent_0": np.array([-np.inf])},
            r"actions\['agent_0'\]: expected finite values, found -inf",
        ),
        ({**ok, "agent_0": "left"}, r"actions\['agent_0'\]: expected an array of real numbers"),
        ([np.zeros(1)] * 3, r"actions: expected a dict"),
    ]


@pytest.mark.parametrize("actions,match", _bad_actions())
def test_bad_actions_raise_and_leave_the_env_unchanged(actions, match):
    env = LQGameParallelEnv(paper_linear_game(), dtype=np.float64)
    ref = LQGameParallelEnv(paper_linear_game(), dtype=np.float64)
    env.reset(seed=9)
    ref.reset(seed=9)
    step = {a: np.full(1, 0.3) for a in env.possible_agents}
    env.step(step)
    ref.step(step)
    before = (env.state().copy(), env.t, list(env.agents), env.trajectory())
    with pytest.raises(InvalidActionError, match=match):
        env.step(actions)
    assert env.t == before[1] and env.agents == before[2]
    np.testing.assert_array_equal(env.state(), before[0])
    np.testing.assert_array_equal(env.trajectory()[0], before[3][0])
    # still usable, and the error consumed no randomness: it continues exactly like an untouched twin
    out, ref_out = env.step(step), ref.step(step)
    assert out[1] == ref_out[1]
    np.testing.assert_array_equal(env.state(), ref.state())


def test_out_of_bounds_without_clipping_raises():
    env = LQGameParallelEnv(
        paper_linear_game(), action_low=-1.0, action_high=1.0, clip_actions=False
    )
    env.reset(seed=0)
    x = env.state().copy()
    with pytest.raises(
        InvalidActionError,
        match=r"actions\['agent_1'\]: expected values in \[-1.0, 1.0\], found 2.0",
    ):
        env.step({"agent_0": [0.0], "agent_1": [2.0], "agent_2": [0.0]})
    np.testing.assert_array_equal(env.state(), x)
    assert env.t == 0


def test_scalar_action_accepted_for_one_dimensional_inputs():
    env = LQGameParallelEnv(paper_linear_game(), dtype=np.float64)
    twin = LQGameParallelEnv(paper_linear_game(), dtype=np.float64)
    env.reset(seed=0)
    twin.reset(seed=0)
    env.step({"agent_0": 0.5, "agent_1": np.float32(0.25), "agent_2": -1})
    twin.step({"agent_0": [0.5], "agent_1": [0.25], "agent_2": [-1.0]})
    np.testing.assert_array_equal(env.state(), twin.state())


def test_step_before_reset_raises():
    env = LQGameParallelEnv(paper_linear_game())
    with pytest.raises(InvalidActionError, match=r"reset\(\) was never called"):
        env.step({a: np.zeros(1) for a in env.possible_agents})


@pytest.mark.parametrize(
    "kwargs,err,match",
    [
        (
            dict(observation="pixels"),
            ConfigError,
            r"observation: expected one of \['full_state_time'",
        ),
        (
            dict(render_mode="ansi"),
            ConfigError,
            r"render_mode: expected None or one of \['rgb_array', 'human'\]",
        ),
        (
            dict(action_low=1.0, action_high=0.0),
            ConfigError,
            r"action_low\['agent_0'\]: expected <= action_high",
        ),
        (
            dict(action_low=[0.0, 0.0]),
            ConfigError,
            r"action_low: expected a scalar, a dict or 3 per-agent bounds, found 2",
        ),
        (
            dict(action_high={"agent_7": 1.0}),
            ConfigError,
            r"action_high: expected keys among .* unknown \['agent_7'\]",
        ),
        (
            dict(action_high=[1.0, [1.0, 2.0], 1.0]),
            ConfigError,
            r"action_high\['agent_1'\]: expected a number or an array of shape \(1,\)",
        ),
        (dict(renderer=3), ConfigError, r"renderer: expected a callable"),
        (dict(dtype=np.int32), ConfigError, r"dtype: expected float32 or float64, found int32"),
        (dict(max_cycles=0), ConfigError, r"max_cycles: expected an integer >= 1 or None, found 0"),
        (dict(seed="a"), ConfigError, r"seed: expected an int or None, found 'a'"),
    ],
)
def test_constructor_errors(kwargs, err, match):
    with pytest.raises(err, match=match):
        LQGameParallelEnv(paper_linear_game(), **kwargs)


def test_game_must_be_an_lq_game():
    with pytest.raises(GameDimensionError, match=r"game: expected an LQGame, found dict"):
        LQGameParallelEnv({})


def test_reset_seed_must_be_an_int():
    env = LQGameParallelEnv(paper_linear_game())
    with pytest.raises(ConfigError, match=r"seed: expected an int or None, found 1.5"):
        env.reset(seed=1.5)


# --- rendering ----------------------------------------------------------------------------------------


def test_rgb_array_frames_are_images_that_change_with_the_state():
    env = make("ilqg/LinearGaussian-v0", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    env.step({a: np.ones(1) for a in env.agents})
    f1 = env.render()
    for f in (f0, f1):
        assert (
            f.ndim == 3
            and f.shape[2] == 3
            and f.shape[0] > 0
            and f.shape[1] > 0
            and f.dtype == np.uint8
        )
        assert len(np.unique(f.reshape(-1, 3), axis=0)) > 3
    assert (f0 != f1).any()


def test_scenario_renderer_is_used_and_render_without_mode_returns_none():
    frame = np.zeros((4, 5, 3), dtype=np.uint8)
    env = LQGameParallelEnv(
        paper_linear_game(), render_mode="rgb_array", renderer=lambda e: frame + e.t
    )
    env.reset(seed=0)
    env.step({a: np.zeros(1) for a in env.agents})
    assert (env.render() == 1).all()
    plain = LQGameParallelEnv(paper_linear_game())
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match=r"without specifying any render mode"):
        assert plain.render() is None


def test_diverging_states_still_render():
    dyn = LinearGaussianDynamics(3.0 * np.eye(2), [np.eye(2)[:, :1]], mu0=np.ones(2), horizon=40)
    game = LQGame(dyn, QuadraticCosts([np.eye(2)], None, [np.eye(1)]))
    env = LQGameParallelEnv(game, render_mode="rgb_array")
    run_episode(env, seed=0)
    assert env.render().shape == (240, 320, 3)
