"""Every registered env, with default arguments, in the MARL clients people train with.

* TorchRL: ``PettingZooWrapper(env=..., use_mask=False)`` + ``check_env_specs`` + a rollout past
  the horizon with automatic reset;
* SuperSuit's SB3 vector env + stable-baselines3 PPO learning for a few hundred steps;
* Tianshou: ``PettingZooEnv(parallel_to_aec(env))`` + ``Collector``;
* AgileRL's ``AsyncPettingZooVecEnv``, and the library on the floor of every core dependency,
  each in a venv of its own built from its lock (``tests/side_venvs.py``, marked ``clients``);
* the examples of docs/clients.md, extracted and run with tiny budgets.

The clients come with ``pip install -e '.[clients]'`` (``make`` installs the extra); a test is
skipped, with the reason, only when its client cannot be imported.
"""

import os
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest
from side_venvs import LOCKS, run_in, side_venv

from ilqg_envs.envs.registry import ENV_SPECS, make

ALL_IDS = list(ENV_SPECS)
ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "clients.md"


def _horizon(env_id):
    env = make(env_id)
    T = env.T
    env.close()
    return T


# --- TorchRL ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_torchrl_check_env_specs_and_rollout_past_the_horizon(env_id):
    pytest.importorskip("torchrl", reason="torchrl is not installed (pip install -e '.[clients]')")
    import torch
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(env=make(env_id), use_mask=False, seed=0)
    check_env_specs(env, seed=0)
    T = _horizon(env_id)
    td = env.rollout(max_steps=T + 5, break_when_any_done=False)
    assert td.batch_size == torch.Size([T + 5])
    done = td["next", "agent", "terminated"].squeeze(-1)  # (steps, agents)
    assert done[T - 1].all() and not done[: T - 1].any() and not done[T:].any()
    assert not td["next", "agent", "truncated"].any()
    t_obs = td["agent", "observation"][:, 0, -1]  # the time component of the observation
    np.testing.assert_array_equal(
        t_obs.numpy(), np.r_[np.arange(T), np.arange(5)]
    )  # auto-reset at T
    env.close()


# --- SuperSuit + stable-baselines3 -----------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_supersuit_vector_env_and_sb3_ppo(env_id):
    ss = pytest.importorskip(
        "supersuit", reason="supersuit is not installed (pip install -e '.[clients]')"
    )
    from stable_baselines3 import PPO

    vec = ss.pettingzoo_env_to_vec_env_v1(make(env_id))
    vec = ss.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="stable_baselines3")
    with pytest.raises(
        AttributeError, match="seed"
    ):  # SuperSuit's bug (docs/clients.md): no seed for SB3
        vec.seed(0)
    vec.venv.reset(seed=0)  # the workaround: seed the ConcatVecEnv itself (copy i gets seed + i)
    model = PPO("MlpPolicy", vec, n_steps=32, batch_size=96, n_epochs=1, verbose=0, device="cpu")
    model.learn(total_timesteps=384)  # 32 steps x 2 copies x 3 agents per rollout: two updates
    assert model.num_timesteps >= 384
    obs = vec.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert np.isfinite(act).all() and vec.action_space.contains(act[0].astype(np.float32))
    vec.close()


# --- Tianshou ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_tianshou_pettingzoo_env_and_collector(env_id):
    pytest.importorskip(
        "tianshou", reason="tianshou is not installed (pip install -e '.[clients]')"
    )
    from pettingzoo.utils.conversions import parallel_to_aec
    from tianshou.algorithm.algorithm_base import RandomActionPolicy
    from tianshou.algorithm.multiagent.marl import MultiAgentPolicy
    from tianshou.data import Collector
    from tianshou.env import DummyVectorEnv, PettingZooEnv

    def env_fn():
        return PettingZooEnv(parallel_to_aec(make(env_id)))

    probe = env_fn()
    policy = MultiAgentPolicy({a: RandomActionPolicy(probe.action_space) for a in probe.agents})
    collector = Collector(policy, DummyVectorEnv([env_fn]))
    stats = collector.collect(n_episode=1, reset_before_collect=True)
    T = _horizon(env_id)
    assert stats.n_collected_episodes == 1 and stats.n_collected_steps == T * len(probe.agents)


# --- the examples of docs/clients.md ---------------------------------------------------------------------------


def _doc_examples() -> dict[str, str]:
    """{title: code} of the ```python blocks under '### Example: <title>' headings."""
    text = DOC.read_text()
    out = {}
    for m in re.finditer(r"### Example: ([^\n]+)\n(.*?)```python\n(.*?)```", text, re.S):
        out[m.group(1).strip()] = m.group(3)
    return out


def _tiny(code: str) -> str:
    """Budgets marked ``# budget`` in the docs shrink to tiny values."""
    return re.sub(r"= *[0-9_]+ *# budget\b[^\n]*", "= 2  # budget (test)", code)


def test_docs_have_an_example_per_client():
    assert set(_doc_examples()) >= {
        "TorchRL MAPPO",
        "SuperSuit + SB3 PPO",
        "Tianshou collector",
        "AgileRL IPPO",
    }


@pytest.mark.parametrize(
    "title, module",
    [
        ("TorchRL MAPPO", "torchrl"),
        ("SuperSuit + SB3 PPO", "supersuit"),
        ("Tianshou collector", "tianshou"),
    ],
)
def test_doc_example_runs(title, module, tmp_path):
    pytest.importorskip(module, reason=f"{module} is not installed (pip install -e '.[clients]')")
    code = _tiny(_doc_examples()[title])
    script = tmp_path / "example.py"
    script.write_text(code)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-3000:]


# --- separate venvs: the core dependencies' floors and AgileRL, each from its lock ----------------------


def test_the_floor_lock_pins_every_core_dependency_at_its_lower_bound():
    """The floor venv tests what pyproject promises: every core dependency at its ``>=`` bound."""
    from packaging.requirements import Requirement
    from packaging.version import Version
    from test_locks import parse_lock

    pins = parse_lock(LOCKS / "floor.txt")
    for text in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]:
        req = Requirement(text)
        (floor,) = [s.version for s in req.specifier if s.operator == ">="]
        assert pins[req.name][0] == Version(floor), (req.name, pins[req.name][0], floor)


@pytest.mark.clients
def test_the_library_works_on_the_floor_of_every_core_dependency():
    py = side_venv("floor")
    code = textwrap.dedent("""
        import numpy as np, pettingzoo, ilqg_envs as il
        from ilqg_envs.envs.registry import ENV_SPECS, HAS_PETTINGZOO_REGISTRY
        from ilqg_envs.scenarios import paper_linear_game
        assert pettingzoo.__version__ == "1.24.3" and np.__version__ == "1.26.0"
        assert not HAS_PETTINGZOO_REGISTRY
        for env_id in ENV_SPECS:
            if "Highway" in env_id:
                continue  # the highway extra is not in the core
            env = il.make(env_id, max_cycles=3)
            obs, info = env.reset(seed=0)
            while env.agents:
                acts = {a: env.action_space(a).sample() for a in env.agents}
                obs, rew, term, trunc, info = env.step(acts)
            assert all(trunc.values())
            env.close()
        game = paper_linear_game(seed=0, constrained=True)
        gne = il.solve_gne(game)
        ident = il.identify(game.dynamics, gne.strategy, game.constraints)
        assert ident.success and il.reproduction_errors(ident, gne.strategy)["policy"] < 1e-9
        print("ok")
    """)
    res = run_in(py, code)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr[-3000:]


#: AgileRL 2.58 pins pettingzoo<1.27 and tensordict 0.13 (torchrl 0.15 needs 0.15) and imports
#: peft, hence transformers, unconditionally: it runs in a venv of its own, from
#: requirements/agilerl.txt (the core, the CPU torch, AgileRL and peft, resolved together).


@pytest.mark.clients
@pytest.mark.parametrize("env_id", ["ilqg/LinearGaussian-v0", "ilqg/IntersectionNonlinear-v0"])
def test_agilerl_async_vector_env(env_id):
    py = side_venv("agilerl", overlay="dev")
    code = textwrap.dedent(f"""
        import numpy as np, ilqg_envs
        from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv
        env_id = {env_id!r}
        T = ilqg_envs.make(env_id).T
        vec = AsyncPettingZooVecEnv([lambda: ilqg_envs.make(env_id) for _ in range(2)])
        obs, info = vec.reset(seed=0)
        ends = 0
        for t in range(T + 2):
            actions = {{a: np.stack([vec.single_action_space(a).sample() for _ in range(2)])
                       for a in vec.agents}}
            obs, rew, term, trunc, info = vec.step(actions)
            ends += int(np.asarray(term["agent_0"]).all())
            assert not np.asarray(trunc["agent_0"]).any()
        vec.close()
        assert ends == 1, ends
        print("ok")
    """)
    res = run_in(py, code, timeout=900)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr[-3000:]


@pytest.mark.clients
def test_doc_example_agilerl_runs():
    py = side_venv("agilerl", overlay="dev")
    res = run_in(py, _tiny(_doc_examples()["AgileRL IPPO"]), timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]


def test_bench_clients_prints_a_table(capsys):
    pytest.importorskip("torchrl", reason="torchrl is not installed (pip install -e '.[clients]')")
    from baselines.experiments import bench_clients

    res = bench_clients.main(["--repeats", "1", "--steps", "25", "--env", "ilqg/LinearGaussian-v0"])
    bare, wrapped = res["ilqg/LinearGaussian-v0 bare"], res["ilqg/LinearGaussian-v0 TorchRL"]
    assert bare > 0 and wrapped > 0
    assert res["ilqg/LinearGaussian-v0 TorchRL / bare"] == pytest.approx(wrapped / bare)
    out = capsys.readouterr().out
    assert "ilqg/LinearGaussian-v0" in out and "TorchRL" in out
