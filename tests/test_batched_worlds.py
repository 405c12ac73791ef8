"""make_batched: every copy of a batched env steps exactly like the single env with the matching seed.

Oracle: the single (PettingZoo) env itself, given copy b's generator
Generator(PCG64(SeedSequence(seed).spawn(B)[b])), the same actions, across an automatic reset.
"""

import numpy as np
import pytest

import ilqg_envs as ig
from ilqg_envs.envs.batched import BatchedLQGameEnv
from ilqg_envs.envs.batched_worlds import BATCHED_KINDS, BatchedWorldEnv, make_batched
from ilqg_envs.errors import ConfigError

IDS = sorted(BATCHED_KINDS)
KW = {"ilqg/UnicycleRobots-v0": {}, "ilqg/LaneChange-v0": {"noise_std": 0.05}}


@pytest.mark.parametrize("env_id", IDS)
def test_each_copy_steps_like_the_single_env(env_id):
    B, seed = 3, 11
    kw = KW.get(env_id, {})
    benv = make_batched(env_id, B, seed=seed, **kw)
    assert isinstance(
        benv, BatchedWorldEnv if BATCHED_KINDS[env_id] != "linear" else BatchedLQGameEnv
    )
    singles = []
    for b in range(B):
        e = ig.make(env_id, dtype=np.float64, **kw)
        e = getattr(e, "unwrapped", e)
        e.np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed).spawn(B)[b]))
        singles.append(e)
    obs_b, _ = benv.reset()
    obs_s = [e.reset()[0] for e in singles]
    for b in range(B):
        np.testing.assert_allclose(obs_b[b], obs_s[b]["agent_0"], rtol=1e-12, atol=1e-12)
    rng = np.random.default_rng(0)
    T = benv.T
    for _step in range(T + 3):  # across the automatic reset
        acts = [0.3 * rng.standard_normal((B, m)) for m in benv.game.input_dims]
        if BATCHED_KINDS[env_id] != "linear":  # absolute inputs near the reference
            ref = benv.scenario.reference_inputs[benv.t]
            acts = [a + ref[s] for a, s in zip(acts, benv.game.dynamics.input_slices)]
        obs_b, rew_b, term_b, _, info = benv.step(acts)  # the game ends at T: a termination
        for b, e in enumerate(singles):
            o, r, te, _, _ = e.step({a: acts[i][b] for i, a in enumerate(e.possible_agents)})
            np.testing.assert_allclose(
                [r[a] for a in e.possible_agents], rew_b[b], rtol=1e-9, atol=1e-9
            )
            assert te["agent_0"] == term_b[b]
            if te["agent_0"]:
                np.testing.assert_allclose(
                    info["final_observation"][b], o["agent_0"], rtol=1e-10, atol=1e-10
                )
                o = e.reset()[0]
            np.testing.assert_allclose(obs_b[b], o["agent_0"], rtol=1e-10, atol=1e-10)


def test_copy_streams_do_not_depend_on_num_envs():
    a = make_batched("ilqg/IntersectionNonlinear-v0", 2, seed=5)
    b = make_batched("ilqg/IntersectionNonlinear-v0", 6, seed=5)
    oa, _ = a.reset()
    ob, _ = b.reset()
    np.testing.assert_array_equal(oa, ob[:2])


def test_highway_and_unknown_ids_are_refused():
    with pytest.raises(ConfigError, match="highway"):
        make_batched("ilqg/IntersectionHighway-v0", 4)
    with pytest.raises(ConfigError, match="env_id"):
        make_batched("ilqg/Nope-v0", 4)


def test_the_batched_car_step_equals_the_general_rk4_of_the_scenario():
    from ilqg_envs.envs.batched_worlds import unicycle_rk4_batched
    from ilqg_envs.scenarios.intersection import rk4_step

    rng = np.random.default_rng(0)
    s, u = rng.normal(size=(7, 3, 4)), rng.normal(size=(7, 3, 2))
    np.testing.assert_allclose(
        unicycle_rk4_batched(s.reshape(7, 12), u.reshape(7, 6), 0.2, 3),
        rk4_step(s, u, 0.2).reshape(7, 12),
        rtol=1e-12,
        atol=1e-12,
    )


@pytest.mark.parametrize("env_id", ["ilqg/IntersectionConstrained-v0", "ilqg/LinearGaussian-v0"])
def test_constraint_values_of_each_copy_are_the_single_envs(env_id):
    B, seed = 3, 2
    benv = make_batched(env_id, B, seed=seed)
    assert benv.game.is_constrained
    singles = []
    for b in range(B):
        e = ig.make(env_id, dtype=np.float64)
        e.np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed).spawn(B)[b]))
        e.reset()
        singles.append(e)
    benv.reset()
    rng = np.random.default_rng(3)
    due_rows = 0
    for _step in range(benv.T):
        acts = [0.3 * rng.standard_normal((B, m)) for m in benv.game.input_dims]
        *_, info = benv.step(acts)
        due_rows += int(info["constraint_due"].sum())
        for b, e in enumerate(singles):
            *_, si = e.step({a: acts[i][b] for i, a in enumerate(e.possible_agents)})
            s0 = si["agent_0"]
            np.testing.assert_array_equal(info["constraint_due"], s0["constraint_due"])
            np.testing.assert_array_equal(info["constraint_complete"], s0["constraint_complete"])
            np.testing.assert_allclose(
                info["constraint_values"][b], s0["constraint_values"], rtol=1e-10, atol=1e-10
            )
    assert due_rows == benv.game.constraints.n_constraints  # every row fell due once


@pytest.mark.parametrize("env_id", ["ilqg/IntersectionNonlinear-v0", "ilqg/RandomLQGame-v0"])
def test_reward_scale_scales_rewards_not_costs(env_id):
    s = 1e-3
    plain, scaled = ig.make(env_id), ig.make(env_id, reward_scale=s)
    bplain, bscaled = (
        make_batched(env_id, 2, seed=1),
        make_batched(env_id, 2, seed=1, reward_scale=s),
    )
    plain.reset(seed=4), scaled.reset(seed=4), bplain.reset(), bscaled.reset()
    rng = np.random.default_rng(0)
    for _step in range(plain.T):
        acts = {a: plain.action_space(a).sample() for a in plain.agents}
        _, r, *_, i = plain.step(acts)
        _, rs, *_, i_s = scaled.step(acts)
        for a in plain.possible_agents:
            assert rs[a] == pytest.approx(s * r[a], rel=1e-12)
            assert i_s[a]["cost"] == i[a]["cost"] == -r[a]  # the cost stays the cost
        bacts = [0.1 * rng.standard_normal((2, m)) for m in bplain.game.input_dims]
        _, br, *_, bi = bplain.step(bacts)
        _, brs, *_, bis = bscaled.step(bacts)
        np.testing.assert_allclose(brs, s * br, rtol=1e-12)
        np.testing.assert_array_equal(bis["state_cost"], bi["state_cost"])
    for bad in (0, -1.0, float("nan"), "1", True):
        with pytest.raises(ConfigError, match="reward_scale"):
            ig.make(env_id, reward_scale=bad)
        with pytest.raises(ConfigError, match="reward_scale"):
            make_batched(env_id, 2, reward_scale=bad)
