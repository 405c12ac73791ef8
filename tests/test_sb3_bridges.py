"""The SB3 bridges (SingleAgentEnv, MultiAgentVecEnv): the checkers, seeding, episode ends and
terminal observations, the horizon-vs-time-limit rule, the default opponents, and errors.

Oracles: a plain env of the same game stepped by hand with the same seed and actions (the envs
draw an episode's noise at reset); the exact expected cost of the equilibrium; SB3's own seeding
contract (same seed, same learned parameters)."""

import warnings

import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo import ParallelEnv
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from ilqg_envs.core.evaluate import expected_costs, simulate
from ilqg_envs.core.game import LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.envs import LQGameParallelEnv, make_paper_linear_env
from ilqg_envs.errors import ConfigError
from ilqg_envs.wrappers import (
    MultiAgentVecEnv,
    SingleAgentEnv,
    StrategyPolicy,
    equilibrium_strategy,
)

torch.set_num_threads(1)


def small_game(T=5, N=2, seed=0):
    rng = np.random.default_rng(seed)
    n = 2
    A = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    B = [0.5 * rng.standard_normal((n, 1)) for _ in range(N)]
    dyn = LinearGaussianDynamics(
        A, B, W=0.05 * np.eye(n), mu0=np.ones(n), Sigma0=0.2 * np.eye(n), horizon=T
    )
    costs = QuadraticCosts(
        [np.eye(n) * (1 + i) for i in range(N)], None, [np.eye(1)] * N, horizon=T
    )
    return LQGame(dyn, costs)


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


# ---------------------------------------------------------------------------------------------
# checkers


@pytest.mark.parametrize(
    "make_env",
    [
        lambda: make_paper_linear_env(constrained=False),
        lambda: make_paper_linear_env(
            constrained=True
        ),  # default opponents: the generalized Nash strategy
        lambda: LQGameParallelEnv(small_game(), action_low=-2.0, action_high=2.0),
    ],
)
def test_single_agent_env_passes_gymnasium_and_sb3_checkers(make_env):
    env = SingleAgentEnv(make_env(), "agent_1")
    quiet(gym_check_env, env)
    quiet(sb3_check_env, env)
    assert env.action_space == spaces.Box(-1.0, 1.0, (1,), np.float32)


def test_single_agent_env_checkers_on_nonlinear_robots():
    from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv

    env = SingleAgentEnv(UnicycleRobotsEnv(), 0)
    quiet(gym_check_env, env)
    quiet(sb3_check_env, env)
    # bounded wheel commands in [-1, 1]: the normalised action is the command itself
    np.testing.assert_array_equal(env.action_map.to_env([0.3, -0.7]), [0.3, -0.7])


def test_vecenv_passes_sb3_vecenv_contract():
    from stable_baselines3.common.vec_env import VecEnv

    v = MultiAgentVecEnv(lambda: make_paper_linear_env(constrained=False), 2, seed=0)
    assert isinstance(v, VecEnv) and v.num_envs == 6
    obs = v.reset()
    assert obs.shape == (6, 4 + 3) and v.observation_space.contains(obs[0])
    # one-hot agent index appended, slot c * 3 + k is agent k of copy c
    np.testing.assert_array_equal(obs[:, 4:], np.tile(np.eye(3, dtype=np.float32), (2, 1)))
    assert v.slot_agent(4) == (1, "agent_1")
    assert v.get_attr("T") == [20] * 6
    assert v.env_method("state", indices=[0, 1])[0].shape == (3,)


# ---------------------------------------------------------------------------------------------
# seeding


def test_single_agent_env_same_seed_same_first_episodes():
    def episodes(seed, n=2):
        env = SingleAgentEnv(make_paper_linear_env(constrained=False), "agent_0")
        rng = np.random.default_rng(9)
        out = []
        for e in range(n):
            obs, _ = env.reset(seed=seed) if e == 0 else env.reset()
            traj = [obs]
            done = False
            while not done:
                obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
                traj.append(np.r_[obs, r])
                done = term or trunc
            out.append(np.concatenate(traj))
        return np.concatenate(out)

    a, b, c = episodes(5), episodes(5), episodes(6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_vecenv_per_copy_seeding_matches_plain_envs():
    """Copy c's episodes are those of a plain env reset with seed + c, then continuing its generator."""
    game = small_game(T=4)
    seed, B = 11, 3
    v = MultiAgentVecEnv(lambda: LQGameParallelEnv(game), B, seed=seed, agent_index=False)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (9, v.num_envs, 1)).astype(np.float32)  # 2 episodes and a bit
    obs = [v.reset()]
    for a in acts:
        o, _, _, infos = v.step(a)
        obs.append(o)
    for c in range(B):
        ref = LQGameParallelEnv(game)
        o, _ = ref.reset(seed=seed + c)
        expect = [np.stack([o[a] for a in ref.possible_agents])]
        for _k, a in enumerate(acts):
            if not ref.agents:
                o, _ = ref.reset()
            else:
                u = {
                    ag: v.action_maps[j].to_env(a[2 * c + j]).astype(np.float32)
                    for j, ag in enumerate(ref.possible_agents)
                }
                o, *_ = ref.step(u)
                if not ref.agents:
                    o, _ = ref.reset()
            expect.append(np.stack([o[ag] for ag in ref.possible_agents]))
        got = np.stack([ob[2 * c : 2 * c + 2] for ob in obs])
        np.testing.assert_array_equal(got, np.stack(expect))
    # copies do not share a generator
    assert not np.allclose(obs[0][0], obs[0][2])


def test_ppo_seed_is_reproducible_on_the_vecenv():
    """SuperSuit's bridge breaks PPO(seed=...); ours must give identical parameters for one seed."""

    def params(seed):
        v = MultiAgentVecEnv(lambda: make_paper_linear_env(constrained=False), 2, seed=123)
        m = PPO("MlpPolicy", v, n_steps=32, batch_size=64, n_epochs=2, seed=seed, device="cpu")
        m.learn(192)
        return torch.cat([p.detach().flatten() for p in m.policy.parameters()])

    p1, p2, p3 = params(4), params(4), params(5)
    assert torch.equal(p1, p2)
    assert not torch.equal(p1, p3)


# ---------------------------------------------------------------------------------------------
# episode ends


def test_vecenv_episode_end_at_game_horizon_is_a_termination_with_terminal_observation():
    game = small_game(T=5)
    v = MultiAgentVecEnv(lambda: LQGameParallelEnv(game), 2, seed=3)
    ref = [LQGameParallelEnv(game) for _ in range(2)]
    for c, r in enumerate(ref):
        r.reset(seed=3 + c)
    v.reset()
    a = np.full((4, 1), 0.25, dtype=np.float32)
    for step in range(1, 6):
        obs, rew, dones, infos = v.step(a)
        ref_out = [
            r.step(
                {
                    ag: v.action_maps[j].to_env(a[0]).astype(np.float32)
                    for j, ag in enumerate(r.possible_agents)
                }
            )
            for r in ref
        ]
        if step < 5:
            assert not dones.any()
            assert all(not i["TimeLimit.truncated"] for i in infos)
            assert all("terminal_observation" not in i for i in infos)
    assert dones.all()
    for s, info in enumerate(infos):
        c, agent = v.slot_agent(s)
        assert info["TimeLimit.truncated"] is False  # the game's own horizon: no bootstrapping
        term = info["terminal_observation"]
        np.testing.assert_array_equal(term[:3], ref_out[c][0][agent])  # [x_T, T] of the plain env
        assert term[2] == 5.0
        assert info["episode"]["l"] == 5
        assert obs[s][2] == 0.0  # automatic reset: the slot now shows t = 0
    # the reset observation is the plain env's next episode
    o, _ = ref[1].reset()
    np.testing.assert_array_equal(obs[2][:3], o["agent_0"])


def test_vecenv_external_time_limit_is_a_truncation():
    game = small_game(T=5)
    v = MultiAgentVecEnv(lambda: LQGameParallelEnv(game, max_cycles=3), 1, seed=0)
    v.reset()
    for _ in range(3):
        _, _, dones, infos = v.step(np.zeros((2, 1), dtype=np.float32))
    assert dones.all()
    assert all(i["TimeLimit.truncated"] is True for i in infos)
    assert all(i["terminal_observation"][2] == 3.0 for i in infos)


def test_single_agent_env_passes_the_env_episode_ends_through():
    game = small_game(T=3)
    env = SingleAgentEnv(LQGameParallelEnv(game), 0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (True, False)]
    env = SingleAgentEnv(LQGameParallelEnv(game, max_cycles=2), 0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[2:4] for _ in range(2)]
    assert flags == [(False, False), (False, True)]


class EarlyLeaver(ParallelEnv):
    """Two agents; agent_1 terminates after 2 steps, agent_0 at the horizon T = 4."""

    metadata = {"name": "early_leaver_v0", "render_modes": []}
    T = 4

    def __init__(self):
        self.possible_agents = ["agent_0", "agent_1"]
        self._obs = spaces.Box(-10, 10, (1,), np.float32)
        self._act = spaces.Box(-1, 1, (1,), np.float32)
        self.render_mode = None

    def observation_space(self, agent):
        return self._obs

    def action_space(self, agent):
        return self._act

    def reset(self, seed=None, options=None):
        self.t = 0
        self.agents = list(self.possible_agents)
        return {a: np.zeros(1, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        assert set(actions) == set(self.agents)
        self.t += 1
        obs = {a: np.full(1, self.t, np.float32) for a in self.agents}
        rew = {a: 1.0 for a in self.agents}
        term = {
            a: (a == "agent_1" and self.t == 2) or (a == "agent_0" and self.t == 4)
            for a in self.agents
        }
        trunc = dict.fromkeys(self.agents, False)
        infos = {a: {"t": self.t} for a in self.agents}
        self.agents = [a for a in self.agents if not (term[a] or trunc[a])]
        return obs, rew, term, trunc, infos


def test_vecenv_agent_leaving_early_idles_until_the_copy_resets():
    v = MultiAgentVecEnv(
        EarlyLeaver, 1, seed=0, others=lambda a, o, t: np.zeros(1, np.float32), action_scale=1.0
    )
    v.reset()
    z = np.zeros((2, 1), np.float32)
    out = [v.step(z) for _ in range(4)]
    dones = np.array([o[2] for o in out])
    np.testing.assert_array_equal(
        dones, [[False, False], [False, True], [False, False], [True, True]]
    )
    i2 = out[1][3][1]
    assert (
        i2["episode"] == {"r": 2.0, "l": 2, "t": i2["episode"]["t"]}
        and i2["terminal_observation"][0] == 2.0
    )
    assert out[2][3][1]["inactive"] and out[2][1][1] == 0.0  # idle slot: reward 0
    last = out[3][3]
    assert (
        "episode" in last[0]
        and last[0]["episode"]["r"] == 4.0
        and last[0]["TimeLimit.truncated"] is False
    )
    assert (
        "episode" not in last[1] and "terminal_observation" in last[1]
    )  # the idle filler ends, unlogged
    np.testing.assert_array_equal(out[3][0][:, :1], [[0.0], [0.0]])  # both slots restarted


# ---------------------------------------------------------------------------------------------
# default opponents and actions


def test_default_opponents_are_the_equilibrium_monte_carlo():
    """Learner plays its own Nash input through the normalised action map: its mean return is minus
    its exact expected Nash cost (within 4 standard errors)."""
    game = small_game(T=6, N=2, seed=1)
    env = SingleAgentEnv(LQGameParallelEnv(game, dtype=np.float64), "agent_1")
    me = StrategyPolicy(env.env)
    R = 1500
    rets = np.zeros(R)
    for e in range(R):
        obs, _ = env.reset(seed=e)
        done = False
        while not done:
            a = env.action_map.to_normalised(me("agent_1", obs))
            obs, r, term, trunc, _ = env.step(a)
            rets[e] += r
            done = term or trunc
    exact = -expected_costs(game, equilibrium_strategy(game))[1]
    assert abs(rets.mean() - exact) < 4 * rets.std(ddof=1) / np.sqrt(R)


def test_auto_action_scale_contains_the_equilibrium_inputs():
    game = make_paper_linear_env(constrained=False).game
    env = SingleAgentEnv(
        make_paper_linear_env(constrained=False, action_low=None, action_high=None), "agent_2"
    )
    ro = simulate(game, equilibrium_strategy(game), 4000, seed=0)
    u = ro.inputs[2]
    half = env.action_map.half_range
    assert np.abs(u).max() < half[0]
    assert half[0] < 4 * np.abs(u).max()  # and not absurdly large


# ---------------------------------------------------------------------------------------------
# errors


def test_bridge_errors():
    with pytest.raises(
        ConfigError,
        match=r"agent: expected one of \['agent_0', 'agent_1', 'agent_2'\], found 'bob'",
    ):
        SingleAgentEnv(make_paper_linear_env(), "bob")
    with pytest.raises(ConfigError, match=r"agent: expected an index in 0..2"):
        SingleAgentEnv(make_paper_linear_env(), 3)
    with pytest.raises(ConfigError, match=r"others: expected a policy for every other agent"):
        SingleAgentEnv(make_paper_linear_env(), 0, others={"agent_1": lambda a, o, t: 0.0})
    with pytest.raises(ConfigError, match=r"action_scale: expected positive finite values"):
        SingleAgentEnv(
            make_paper_linear_env(constrained=False, action_low=None, action_high=None),
            0,
            action_scale=-1.0,
        )
    with pytest.raises(ConfigError, match=r"others: the env \(EarlyLeaver\) has no LQ game view"):
        SingleAgentEnv(EarlyLeaver(), 0)
    env = make_paper_linear_env(constrained=False)
    with pytest.raises(ConfigError, match=r"env_fn: returned the same env object twice"):
        MultiAgentVecEnv(lambda: env, 2)
    with pytest.raises(ConfigError, match=r"n_copies: expected an integer >= 1, found 0"):
        MultiAgentVecEnv(lambda: make_paper_linear_env(), 0)
    mixed = LQGame(
        LinearGaussianDynamics(np.eye(2), [np.ones((2, 1)), np.eye(2)], horizon=3),
        QuadraticCosts([np.eye(2)] * 2, None, [np.eye(1), np.eye(2)]),
    )
    with pytest.raises(ConfigError, match=r"agents: parameter sharing needs equal action shapes"):
        MultiAgentVecEnv(lambda: LQGameParallelEnv(mixed), 1)
    v = MultiAgentVecEnv(
        lambda: LQGameParallelEnv(mixed), 1, agents=["agent_1"]
    )  # one learner: fine
    assert v.num_envs == 1 and v.action_space.shape == (2,)
    s = SingleAgentEnv(make_paper_linear_env(constrained=False), 0)
    with pytest.raises(
        ConfigError, match=r"step: the episode is over \(or reset\(\) was never called\)"
    ):
        s.step(np.zeros(1, np.float32))
