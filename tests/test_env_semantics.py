"""Env semantics every learner relies on, checked on every registered env with default arguments.

* infos: the same keys, types, shapes and dtypes at reset and at every step;
* observations inside their declared spaces, with the spaces' dtypes;
* the game's horizon is a termination, an external ``max_cycles`` limit a truncation;
* finite action bounds by default, ``None, None`` restores the unbounded game;
* the equilibrium is never clipped by the default bounds (Monte Carlo over many seeded episodes;
  oracle: the exact input distribution is not used here, only realised clipping flags);
* ``copy.deepcopy`` and cloudpickle copies draw their own noise;
* the registry's fallback for PettingZoo versions without a registry.
"""

import copy

import cloudpickle
import numpy as np
import pytest

from ilqg_envs.envs import registry
from ilqg_envs.envs.batched import BatchedLQGameEnv
from ilqg_envs.envs.intersection_env import ACCELERATION_LIMIT, HEADING_RATE_LIMIT, car_input_bounds
from ilqg_envs.envs.registry import ENV_SPECS, make
from ilqg_envs.wrappers.policies import StrategyPolicy, equilibrium_strategy, game_view

ALL_IDS = list(ENV_SPECS)
LIGHT_IDS = [e for e in ALL_IDS if e != "ilqg/IntersectionHighway-v0"]  # highway-env steps slowly


def _signature(info: dict) -> dict:
    """key -> (python type, shape, dtype) of one agent's info."""
    out = {}
    for k, v in info.items():
        a = np.asarray(v)
        out[k] = (type(v).__name__, a.shape, a.dtype.str)
    return out


def _random_episode(env, seed):
    obs, infos = env.reset(seed=seed)
    for a in env.possible_agents:
        env.action_space(a).seed(seed)
    steps = [(obs, infos, None, None)]
    while env.agents:
        obs, _, term, trunc, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        steps.append((obs, infos, term, trunc))
    return steps


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_infos_and_observations_keep_their_layout_for_the_whole_episode(env_id):
    env = make(env_id)
    steps = _random_episode(env, seed=4)
    assert len(steps) == env.T + 1
    ref = {a: _signature(steps[0][1][a]) for a in env.possible_agents}
    for t, (obs, infos, term, trunc) in enumerate(steps):
        for a in env.possible_agents:
            assert _signature(infos[a]) == ref[a], (t, a)
            assert infos[a]["t"] == t
            space = env.observation_space(a)
            assert obs[a].dtype == space.dtype and obs[a].shape == space.shape
            assert space.contains(obs[a]), (t, a, obs[a])
        if t:
            done = t == env.T
            assert (
                all(term.values()) == done and any(term.values()) == done
            )  # the horizon terminates
            assert not any(trunc.values())
    assert env.agents == []
    env.close()


@pytest.mark.parametrize("env_id", LIGHT_IDS)
def test_an_external_limit_truncates(env_id):
    env = make(env_id, max_cycles=3)
    steps = _random_episode(env, seed=0)
    assert len(steps) == 4
    *_, term, trunc = steps[-1]
    assert all(trunc.values()) and not any(term.values())


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_default_action_bounds_are_finite_and_shared_by_the_agents(env_id):
    env = make(env_id)
    for a in env.possible_agents:
        sp = env.action_space(a)
        assert np.isfinite(sp.low).all() and np.isfinite(sp.high).all() and (sp.low < sp.high).all()
        assert sp == env.action_space(env.possible_agents[0])  # Tianshou requires identical spaces
    env.close()


@pytest.mark.parametrize("env_id", [e for e in LIGHT_IDS if e != "ilqg/UnicycleRobots-v0"])
def test_none_bounds_restore_the_unbounded_game(env_id):
    env = make(env_id, action_low=None, action_high=None)
    for a in env.possible_agents:
        assert np.isinf(env.action_space(a).low).all() and np.isinf(env.action_space(a).high).all()
    obs, _ = env.reset(seed=0)
    big = {a: np.full(env.action_space(a).shape, 50.0, np.float32) for a in env.agents}
    *_, infos = env.step(big)
    assert not any(i["clipped"] for i in infos.values())
    np.testing.assert_array_equal(infos["agent_0"]["applied_action"], 50.0)


def test_car_bounds_are_the_actuator_limits_in_either_coordinates():
    env = make("ilqg/IntersectionNonlinear-v0")
    lim = np.array([HEADING_RATE_LIMIT, ACCELERATION_LIMIT], np.float32)
    for a in env.possible_agents:
        np.testing.assert_array_equal(env.action_space(a).high, lim)
        np.testing.assert_array_equal(env.action_space(a).low, -lim)
    lin = make("ilqg/IntersectionLinear-v0")
    ref = lin.scenario.reference_inputs.reshape(lin.T, 3, 2)
    low, high = car_input_bounds(lin.scenario, "deviation")
    # reference + deviation bound stays within the actuator limits for every car at every t, and touches them
    assert np.all(ref + high[0] <= lim + 1e-12) and np.all(ref + low[0] >= -lim - 1e-12)
    np.testing.assert_allclose((ref + high[0]).max((0, 1)), lim)
    np.testing.assert_allclose((ref + low[0]).min((0, 1)), -lim)
    for i, a in enumerate(lin.possible_agents):
        np.testing.assert_allclose(lin.action_space(a).high, high[i].astype(np.float32))
        assert lin.action_space(a) == lin.action_space("agent_0")


# --- the equilibrium is never clipped by the default bounds --------------------------------------------------


@pytest.mark.parametrize(
    "env_id", ["ilqg/LinearGaussian-v0", "ilqg/RandomLQGame-v0", "ilqg/IntersectionLinear-v0"]
)
def test_linear_games_equilibrium_is_never_clipped_over_many_episodes(env_id):
    env = make(env_id)
    game = env.game
    strategy = equilibrium_strategy(game)
    low = [env.action_space(a).low.astype(np.float64) for a in env.possible_agents]
    high = [env.action_space(a).high.astype(np.float64) for a in env.possible_agents]
    B = 3000
    batch = BatchedLQGameEnv(game, B, seed=11, action_low=low, action_high=high)
    batch.reset()
    n_steps = 0
    for _ in range(game.T):
        X = batch.states
        t = batch.t
        U = -X @ strategy.K_all[t].T - strategy.alpha_all[t]
        *_, info = batch.step([U[:, s] for s in game.dynamics.input_slices])
        assert not info["clipped"].any(), t
        n_steps += B
    assert n_steps == B * game.T


@pytest.mark.parametrize(
    "env_id, episodes",
    [
        ("ilqg/IntersectionNonlinear-v0", 40),
        ("ilqg/UnicycleRobots-v0", 40),
        ("ilqg/IntersectionHighway-v0", 2),
    ],
)
def test_nonlinear_envs_equilibrium_is_never_clipped(env_id, episodes):
    env = make(env_id)
    policy = StrategyPolicy(game_view(env))
    for ep in range(episodes):
        obs, _ = env.reset(seed=100 + ep)
        while env.agents:
            obs, _, _, _, infos = env.step(policy.act(obs))
            assert not any(i["clipped"] for i in infos.values()), (ep, infos["agent_0"]["t"])
    env.close()


# --- copies draw their own noise -----------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["deepcopy", "cloudpickle"])
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_copies_do_not_share_random_streams(env_id, how):
    clone = (
        copy.deepcopy if how == "deepcopy" else (lambda e: cloudpickle.loads(cloudpickle.dumps(e)))
    )
    env, twin = make(env_id), make(env_id)
    env.reset(seed=3)
    twin.reset(seed=3)
    for a in env.possible_agents:  # sampling generators exist before the copy
        env.action_space(a).seed(9)
        twin.action_space(a).seed(9)
    c1, c2 = clone(env), clone(env)
    o, o_twin, o1, o2 = env.reset()[0], twin.reset()[0], c1.reset()[0], c2.reset()[0]
    np.testing.assert_array_equal(
        o["agent_0"], o_twin["agent_0"]
    )  # copying left the original's stream alone
    for a, b in ((o, o1), (o, o2), (o1, o2)):
        assert not np.array_equal(a["agent_0"], b["agent_0"])
    s, s1 = env.action_space("agent_0").sample(), c1.action_space("agent_0").sample()
    assert not np.array_equal(s, s1)
    # reproducible: the same copies of a same-seeded env draw the same noise
    np.testing.assert_array_equal(clone(twin).reset()[0]["agent_0"], o1["agent_0"])
    # an explicit seed is obeyed by a copy as by the original
    np.testing.assert_array_equal(c1.reset(seed=5)[0]["agent_0"], env.reset(seed=5)[0]["agent_0"])


def test_batched_env_copies_draw_their_own_noise():
    env = make("ilqg/LinearGaussian-v0")
    b = BatchedLQGameEnv(env.game, 4, seed=1)
    b.reset()
    c = copy.deepcopy(b)
    c2 = cloudpickle.loads(cloudpickle.dumps(b))
    b.reset(), c.reset(), c2.reset()
    assert not np.allclose(b.states, c.states) and not np.allclose(c.states, c2.states)


# --- the registry without PettingZoo's ----------------------------------------------------------------------


def test_make_falls_back_to_the_entry_points_without_a_pettingzoo_registry(monkeypatch):
    monkeypatch.setattr(registry, "HAS_PETTINGZOO_REGISTRY", False)
    env = registry.make("ilqg/LinearGaussian-v0", max_cycles=4, game_seed=2)
    assert type(env).__name__ == "LQGameParallelEnv" and env.episode_length == 4
    ref = ENV_SPECS["ilqg/LinearGaussian-v0"].load()(game_seed=2)
    np.testing.assert_array_equal(env.game.costs.Q[0], ref.game.costs.Q[0])
    registry.register_all()  # a no-op
