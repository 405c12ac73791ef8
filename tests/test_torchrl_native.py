"""``ilqg_envs.make_torchrl``: a TorchRL ``EnvBase`` with ``batch_size=[B]`` over ``make_batched``.

Oracles, none of them the code under test:

* TorchRL's ``check_env_specs`` on every env with a batched version;
* TorchRL's ``PettingZooWrapper`` over the single env (``group_map={"agents": ...}``,
  ``return_state=True``): every key of the native env is one of the wrapper's, with the wrapper's
  per-copy shape and dtype, and the same action bounds;
* the single PettingZoo env itself: copy b, driven through TorchRL's ``step_and_maybe_reset``
  across the automatic reset, steps like the single env whose generator is copy b's (observations,
  state, rewards, infos to 1e-10 in float64; float32 observations equal the single env's float32
  ones), and seeding and resets draw the episodes the single env draws.
"""

import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl", reason="torchrl is not installed (pip install -e '.[clients]')")

from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import ilqg_envs  # noqa: E402
from ilqg_envs.envs.batched_worlds import BATCHED_KINDS  # noqa: E402
from ilqg_envs.errors import ConfigError  # noqa: E402
from ilqg_envs.wrappers.torchrl_env import GROUP, TorchRLBatchedEnv, make_torchrl  # noqa: E402

IDS = sorted(BATCHED_KINDS)
KW = {"ilqg/LaneChange-v0": {"noise_std": 0.05}}


def _single(env_id, seed, B, b, **kw):
    """The single env whose generator is copy b's of a batched env seeded with ``seed``."""
    e = ilqg_envs.make(env_id, **kw)
    e.np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed).spawn(B)[b]))
    return e


def _random_actions(env, rng):
    spec = env.full_action_spec[GROUP, "action"]
    low, high = spec.space.low.numpy(), spec.space.high.numpy()
    return torch.as_tensor(rng.uniform(low, high).astype(np.float32))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("info", [False, True])
def test_check_env_specs(env_id, info):
    env = make_torchrl(env_id, 4, seed=0, info=info)
    assert isinstance(env, TorchRLBatchedEnv) and env.batch_size == torch.Size([4])
    check_env_specs(env, seed=0)


def test_highway_and_bad_options_are_refused():
    with pytest.raises(ConfigError, match="highway"):
        make_torchrl("ilqg/IntersectionHighway-v0", 4)
    with pytest.raises(ConfigError, match="num_envs"):
        make_torchrl("ilqg/LinearGaussian-v0", 0)
    with pytest.raises(ConfigError, match="dtype"):
        make_torchrl("ilqg/LinearGaussian-v0", 2, dtype=torch.int32)
    with pytest.raises(ConfigError, match="batched"):
        TorchRLBatchedEnv(ilqg_envs.make("ilqg/LinearGaussian-v0"))


@pytest.mark.parametrize("env_id", IDS)
def test_keys_shapes_and_dtypes_are_the_pettingzoo_wrappers(env_id):
    B = 3
    single = ilqg_envs.make(env_id, **KW.get(env_id, {}))
    wrapper = PettingZooWrapper(
        env=single, group_map={GROUP: single.possible_agents}, return_state=True, use_mask=False
    )
    native = make_torchrl(env_id, B, info=True, **KW.get(env_id, {}))
    for what in ("full_observation_spec", "full_action_spec", "full_reward_spec", "full_done_spec"):
        ours, theirs = getattr(native, what), getattr(wrapper, what)
        keys = set(ours.keys(True, True))
        assert keys <= set(theirs.keys(True, True)), (what, keys - set(theirs.keys(True, True)))
        for k in keys:
            assert ours[k].shape == torch.Size([B, *theirs[k].shape]), (what, k)
            assert ours[k].dtype == theirs[k].dtype, (what, k)
    assert {k for k in native.full_observation_spec.keys(True, True) if k[0] != GROUP} == {"state"}
    a_ours, a_theirs = (
        native.full_action_spec[GROUP, "action"],
        wrapper.full_action_spec[GROUP, "action"],
    )
    torch.testing.assert_close(a_ours.space.low[0], a_theirs.space.low, rtol=0, atol=0)
    torch.testing.assert_close(a_ours.space.high[0], a_theirs.space.high, rtol=0, atol=0)
    assert native.group_map == wrapper.group_map
    assert set(make_torchrl(env_id, B).full_observation_spec[GROUP].keys()) == {"observation"}
    wrapper.close()


@pytest.mark.parametrize("env_id", IDS)
def test_each_copy_steps_like_the_single_env(env_id):
    B, seed, kw = 3, 7, KW.get(env_id, {})
    env = make_torchrl(env_id, B, seed=seed, dtype=torch.float64, info=True, **kw)
    singles = [_single(env_id, seed, B, b, dtype=np.float64, **kw) for b in range(B)]
    agents = singles[0].possible_agents
    T = singles[0].T
    td = env.reset()
    first = [e.reset() for e in singles]
    rng = np.random.default_rng(0)
    for step in range(T + 3):  # across the automatic reset at T
        for b, (obs, info) in enumerate(first):  # after a reset: the reset's observation, info
            for i, a in enumerate(agents):
                np.testing.assert_allclose(
                    td[GROUP, "observation"][b, i].numpy(), obs[a], 1e-10, 1e-10
                )
                if step == 0 or step == T:
                    for k in env.full_observation_spec[GROUP, "info"].keys():
                        np.testing.assert_array_equal(
                            td[GROUP, "info", k][b, i].numpy(), np.asarray(info[a][k], float)
                        )
            np.testing.assert_allclose(td["state"][b].numpy(), singles[b].state(), 1e-10, 1e-10)
        act = _random_actions(env, rng)
        td.set((GROUP, "action"), act)
        data, td = env.step_and_maybe_reset(td)
        nxt = data["next"]
        first = []
        for b, e in enumerate(singles):
            o, r, te, tr, inf = e.step({a: act[b, i].numpy() for i, a in enumerate(agents)})
            for i, a in enumerate(agents):
                np.testing.assert_allclose(
                    nxt[GROUP, "observation"][b, i].numpy(), o[a], 1e-10, 1e-10
                )
                assert nxt[GROUP, "reward"][b, i, 0].item() == pytest.approx(r[a], rel=1e-10)
                assert bool(nxt[GROUP, "terminated"][b, i, 0]) == te[a]
                assert bool(nxt[GROUP, "truncated"][b, i, 0]) == tr[a]
                got = nxt[GROUP, "info"]
                for k in env.full_observation_spec[GROUP, "info"].keys():
                    np.testing.assert_allclose(
                        got[k][b, i].numpy(), np.asarray(inf[a][k], float), 1e-10, 1e-10, err_msg=k
                    )
            np.testing.assert_allclose(nxt["state"][b].numpy(), e.state(), 1e-10, 1e-10)
            assert bool(nxt["done"][b, 0]) == all(te.values())
            first.append(e.reset() if all(te.values()) else (o, inf))
        assert bool(nxt["done"].all()) == (step == T - 1)


def test_float32_observations_are_the_single_envs():
    B, seed = 2, 1
    env = make_torchrl("ilqg/IntersectionNonlinear-v0", B, seed=seed)
    single = _single("ilqg/IntersectionNonlinear-v0", seed, B, 1)
    td = env.reset()
    obs, _ = single.reset()
    assert td[GROUP, "observation"].dtype == torch.float32
    np.testing.assert_allclose(td[GROUP, "observation"][1, 0].numpy(), obs["agent_0"], rtol=1e-6)


def test_seeding_and_resets_draw_the_single_envs_episodes():
    env_id, B = "ilqg/LinearGaussian-v0", 2
    env = make_torchrl(env_id, B, seed=0, dtype=torch.float64)

    def obs0(td):
        return td[GROUP, "observation"][:, 0].numpy()

    def singles_obs(seed, episodes):
        out = []
        for b in range(B):
            e = _single(env_id, seed, B, b, dtype=np.float64)
            out.append([e.reset()[0]["agent_0"] for _ in range(episodes)][-1])
        return np.stack(out)

    np.testing.assert_array_equal(obs0(env.reset()), singles_obs(0, 1))
    np.testing.assert_array_equal(obs0(env.reset()), singles_obs(0, 2))  # a reset mid-episode
    np.testing.assert_array_equal(obs0(env.reset(seed=5)), singles_obs(5, 1))
    env.set_seed(9)  # applied at the next reset
    np.testing.assert_array_equal(obs0(env.reset()), singles_obs(9, 1))
    np.testing.assert_array_equal(
        obs0(make_torchrl(env_id, B, seed=9, dtype=torch.float64).reset()), singles_obs(9, 1)
    )


def test_a_reset_of_some_copies_only_is_refused():
    env = make_torchrl("ilqg/LinearGaussian-v0", 3)
    td = env.reset()
    td.set("_reset", torch.tensor([[True], [False], [True]]))
    with pytest.raises(ConfigError, match="every copy"):
        env.reset(td)


def test_a_rollout_past_the_horizon_resets_every_copy():
    env = make_torchrl("ilqg/IntersectionLinear-v0", 4)
    T = ilqg_envs.make("ilqg/IntersectionLinear-v0").T
    td = env.rollout(T + 5, break_when_any_done=False)
    assert td.batch_size == torch.Size([4, T + 5])
    term = td["next", GROUP, "terminated"][..., 0, 0]  # (B, steps)
    assert term[:, T - 1].all() and not term[:, : T - 1].any() and not term[:, T:].any()
    t_obs = td[GROUP, "observation"][0, :, 0, -1]  # the time component of copy 0's observation
    np.testing.assert_array_equal(t_obs.numpy(), np.r_[np.arange(T), np.arange(5)])


def test_reward_scale_reaches_the_torchrl_rewards():
    a, b = (
        make_torchrl("ilqg/RandomLQGame-v0", 2),
        make_torchrl("ilqg/RandomLQGame-v0", 2, reward_scale=0.01),
    )
    ra = a.rollout(
        3,
        break_when_any_done=False,
        policy=lambda td: td.set(a.action_key, a.full_action_spec[a.action_key].zero()),
    )
    rb = b.rollout(
        3,
        break_when_any_done=False,
        policy=lambda td: td.set(b.action_key, b.full_action_spec[b.action_key].zero()),
    )
    torch.testing.assert_close(rb["next", GROUP, "reward"], 0.01 * ra["next", GROUP, "reward"])


def test_importing_the_library_does_not_import_torchrl():
    code = (
        "import sys, ilqg_envs, ilqg_envs.envs, ilqg_envs.wrappers; "
        "ilqg_envs.make_batched('ilqg/LinearGaussian-v0', 2); "
        "bad = [m for m in ('torchrl', 'tensordict') if m in sys.modules]; "
        "assert not bad, bad; ilqg_envs.make_torchrl; assert 'torchrl' in sys.modules"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]


def test_the_client_benchmark_measures_the_native_env_against_the_wrapper(capsys):
    from baselines.experiments import bench_clients

    env_id = "ilqg/LinearGaussian-v0"
    res = bench_clients.main(
        ["--repeats", "1", "--steps", "10", "--num-envs", "16", "--env", env_id]
    )
    native, wrapped = res[f"{env_id} TorchRL-native B=16"], res[f"{env_id} TorchRL"]
    assert native > 0 and res[f"{env_id} TorchRL-native / TorchRL"] == pytest.approx(
        native / wrapped
    )
    assert "native / TorchRL" in capsys.readouterr().out
    res = bench_clients.main(
        ["--repeats", "1", "--steps", "5", "--env", "ilqg/IntersectionHighway-v0"]
    )
    assert not any("native" in k for k in res)  # highway has no batched version: not measured
