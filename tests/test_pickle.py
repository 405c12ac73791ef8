"""Every registered env round-trips through plain ``pickle`` and keeps stepping as the original.

Oracle: the original env itself.  A copy pickled before ``reset`` and reset with the same seed,
or pickled mid-episode, gives the same observations, rewards, terminations, truncations and infos
for the same actions as the original (a copy draws its *next* unseeded episode from its own
stream, see ``LQGameParallelEnv``'s "Copies", so seeded resets are compared).  A
``multiprocessing`` pool with the spawn start method (a fresh interpreter that imports everything
by name) takes an env, steps it and sends it back.
"""

import multiprocessing
import pickle

import numpy as np
import pytest

import ilqg_envs
from ilqg_envs.envs.registry import ENV_SPECS

ALL_IDS = list(ENV_SPECS)


def _actions(env, rng):
    return {
        a: rng.uniform(env.action_space(a).low, env.action_space(a).high).astype(np.float32)
        for a in env.possible_agents
    }


def _assert_same_step(s1, s2):
    o1, r1, te1, tr1, i1 = s1
    o2, r2, te2, tr2, i2 = s2
    assert (r1, te1, tr1) == (r2, te2, tr2)
    for a in o1:
        np.testing.assert_array_equal(o1[a], o2[a])
        assert i1[a].keys() == i2[a].keys()
        for k in i1[a]:
            np.testing.assert_array_equal(i1[a][k], i2[a][k], err_msg=k)


def _run_both(env, copy, steps, seed):
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        if not env.agents:
            o1, _ = env.reset(seed=seed)
            o2, _ = copy.reset(seed=seed)
            np.testing.assert_array_equal(o1["agent_0"], o2["agent_0"])
        acts = _actions(env, rng)
        _assert_same_step(env.step(acts), copy.step(acts))
        np.testing.assert_array_equal(env.state(), copy.state())


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_pickled_before_reset_steps_like_the_original(env_id):
    env = ilqg_envs.make(env_id)
    copy = pickle.loads(pickle.dumps(env))
    assert type(copy) is type(env) and copy.metadata == env.metadata
    o1, i1 = env.reset(seed=7)
    o2, i2 = copy.reset(seed=7)
    np.testing.assert_array_equal(o1["agent_0"], o2["agent_0"])
    _run_both(env, copy, env.T + 3, seed=7)  # past the episode end, reset with the same seed
    env.close()
    copy.close()


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_pickled_mid_episode_steps_like_the_original(env_id):
    env = ilqg_envs.make(env_id)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(env.T // 2):
        env.step(_actions(env, rng))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.t == env.t == env.T // 2 and copy.agents == env.agents
    np.testing.assert_array_equal(copy.trajectory()[0], env.trajectory()[0])
    _run_both(env, copy, env.T - env.T // 2 + 2, seed=3)
    env.close()
    copy.close()


def test_a_pickled_env_renders():
    env = ilqg_envs.make("ilqg/IntersectionHighway-v0", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()  # the original has opened highway-env's (pygame) viewer
    copy = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(copy.render(), first)
    env.close()
    copy.close()


@pytest.fixture(scope="module")
def spawn_pool():
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        yield pool


@pytest.mark.parametrize(
    "env_id", ["ilqg/IntersectionConstrained-v0", "ilqg/IntersectionHighway-v0"]
)
def test_a_spawn_pool_takes_an_env_mid_episode(env_id, spawn_pool):
    env = ilqg_envs.make(env_id)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(4):
        env.step(_actions(env, rng))
    acts = _actions(env, rng)
    there = spawn_pool.apply(env.step, (acts,))  # pickles the env into a fresh interpreter
    _assert_same_step(there, env.step(acts))
    env.close()


def test_a_spawn_pool_takes_the_module_factories(spawn_pool):
    mod = __import__(ENV_SPECS["ilqg/LinearGaussian-v0"].module, fromlist=["parallel_env"])
    made = spawn_pool.apply(mod.parallel_env, (), {"max_cycles": 4})  # made there, sent back
    assert made.max_cycles == 4 and made.metadata["name"] == "linear_gaussian_v0"
    o1, _ = made.reset(seed=2)
    o2, _ = mod.parallel_env().reset(seed=2)
    np.testing.assert_array_equal(o1["agent_0"], o2["agent_0"])
