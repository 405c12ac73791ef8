"""The caveats of docs/clients.md and their workarounds, checked through the clients themselves.

* SuperSuit's vector env merges the reset's infos over the last step's (the caveat is real), and
  :class:`~ilqg_envs.wrappers.FinalStepInfo` keeps that step's info under ``"final_info"``; oracle:
  the bare env stepped alongside with the same seed and actions.
* ``reward_scale`` reaches the rewards SuperSuit hands to SB3.
"""

import numpy as np
import pytest

import ilqg_envs
from ilqg_envs.errors import ConfigError
from ilqg_envs.wrappers import FinalStepInfo

ss = pytest.importorskip(
    "supersuit", reason="supersuit is not installed (pip install -e '.[clients]')"
)

ENV_ID = "ilqg/IntersectionConstrained-v0"  # constraint rows fall due at the last step too


def _sb3_vec(env, copies=2):
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def _run_to_the_end(vec, oracles, seed=0):
    """Step the SB3 vector env and the oracle envs (one per copy) with the same actions to the
    end of the first episode; returns (rewards, infos) of the vector env's last step and the
    oracles' last-step infos."""
    vec.venv.reset(seed=seed)  # SuperSuit seeds copy c with seed + c
    for c, e in enumerate(oracles):
        e.reset(seed=seed + c)
    agents = oracles[0].possible_agents
    rng = np.random.default_rng(0)
    space = oracles[0].action_space(agents[0])
    while True:
        acts = rng.uniform(space.low, space.high, (len(oracles) * len(agents), *space.shape))
        acts = acts.astype(np.float32)
        _, rewards, dones, infos = vec.step(acts)
        last = [
            e.step({a: acts[c * len(agents) + i] for i, a in enumerate(agents)})[4]
            for c, e in enumerate(oracles)
        ]
        if dones.all():
            return rewards, infos, last


def test_supersuit_loses_the_last_steps_info_and_final_step_info_keeps_it():
    oracles = [ilqg_envs.make(ENV_ID) for _ in range(2)]
    T, agents = oracles[0].T, oracles[0].possible_agents
    # the caveat: what SuperSuit reports at the last step is the reset's info
    _, infos, last = _run_to_the_end(_sb3_vec(ilqg_envs.make(ENV_ID)), oracles)
    assert all(i["t"] == 0 and i["cost"] == 0.0 for i in infos)
    assert not any(i["constraint_due"].any() for i in infos)
    assert last[0][agents[0]]["constraint_due"].any()  # rows did fall due at T
    # the workaround
    oracles = [ilqg_envs.make(ENV_ID) for _ in range(2)]
    rewards, infos, last = _run_to_the_end(_sb3_vec(FinalStepInfo(ilqg_envs.make(ENV_ID))), oracles)
    for c, oracle_infos in enumerate(last):
        for i, a in enumerate(agents):
            got, want = infos[c * len(agents) + i]["final_info"], oracle_infos[a]
            assert got["t"] == T == want["t"]
            assert got["cost"] == pytest.approx(-float(rewards[c * len(agents) + i]), rel=1e-6)
            assert got.keys() == want.keys()
            for k in want:
                np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def test_final_step_info_only_adds_at_the_last_step_and_refuses_other_envs():
    env = FinalStepInfo(ilqg_envs.make("ilqg/LinearGaussian-v0", max_cycles=3))
    _, infos = env.reset(seed=0)
    keys = set(infos["agent_0"])
    for step in range(3):
        *_, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert ("final_info" in infos["agent_0"]) == (step == 2)  # a truncation ends it too
        assert set(infos["agent_0"]) - {"final_info"} == keys
    with pytest.raises(ConfigError, match="ParallelEnv"):
        FinalStepInfo(object())


def test_reward_scale_reaches_sb3_through_supersuit():
    plain, scaled = (
        _sb3_vec(ilqg_envs.make(ENV_ID)),
        _sb3_vec(ilqg_envs.make(ENV_ID, reward_scale=1e-3)),
    )
    plain.venv.reset(seed=1)
    scaled.venv.reset(seed=1)
    acts = np.zeros((6, 2), dtype=np.float32)
    _, r, _, _ = plain.step(acts)
    _, rs, _, _ = scaled.step(acts)
    np.testing.assert_allclose(rs, 1e-3 * r, rtol=1e-6)
