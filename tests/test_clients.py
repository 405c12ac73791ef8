"""Every registered env, with default arguments, in the MARL clients people train with.

* TorchRL: ``PettingZooWrapper(env=..., use_mask=False)`` + ``check_env_specs`` + a rollout past
  the horizon with automatic reset;
* SuperSuit's SB3 vector env + stable-baselines3 PPO learning for a few hundred steps;
* Tianshou: ``PettingZooEnv(parallel_to_aec(env))`` + ``Collector``;
* AgileRL's ``AsyncPettingZooVecEnv`` and the PettingZoo version floor, each in a venv of its own
  under /tmp (marked ``clients``), see docs/clients.md;
* the examples of docs/clients.md, extracted and run with tiny budgets.

The clients come with ``pip install -e '.[clients]'`` (``make`` installs the extra); a test is
skipped, with the reason, only when its client cannot be imported.
"""

import fcntl
import hashlib
import os
import re
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
import pytest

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


# --- separate venvs: the PettingZoo floor and AgileRL ----------------------------------------------------------


def _side_venv(name: str, packages: list[str]) -> Path:
    """A venv under /tmp that sees this interpreter's site-packages *after* its own (a .pth file),
    with ``packages`` installed into it without dependencies (so nothing here is replaced)."""
    root = Path("/tmp") / name
    py = root / "bin" / "python"
    stamp = root / (".installed-" + hashlib.sha1(" ".join(packages).encode()).hexdigest()[:16])
    with open(f"/tmp/{name}.lock", "w") as lock:  # pytest-xdist workers build it once
        fcntl.flock(lock, fcntl.LOCK_EX)
        _build_side_venv(root, py, stamp, packages)
    return py


def _build_side_venv(root: Path, py: Path, stamp: Path, packages: list[str]) -> None:
    if not stamp.exists():
        base = getattr(sys, "_base_executable", None) or sys.executable
        subprocess.run(
            [base, "-m", "venv", "--clear", str(root)], check=True, capture_output=True, timeout=300
        )
        purelib = subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        Path(purelib, "ilqg_parent_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
        res = subprocess.run(
            [str(py), "-m", "pip", "install", "-q", "--no-deps", *packages],
            capture_output=True,
            text=True,
            timeout=900,
        )
        if res.returncode != 0:
            pytest.skip(f"cannot install {packages} into a side venv: {res.stderr.strip()[-500:]}")
        stamp.touch()


def _run_in(py: Path, code: str, timeout: int = 600):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [str(py), "-c", textwrap.dedent(code)],
        cwd=str(ROOT),
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


PETTINGZOO_FLOOR = "1.24.3"


@pytest.mark.clients
def test_registry_and_envs_work_on_the_pettingzoo_floor():
    py = _side_venv("ilqg_pettingzoo_floor", [f"pettingzoo=={PETTINGZOO_FLOOR}"])
    res = _run_in(
        py,
        f"""
        import numpy as np, pettingzoo, ilqg_envs
        from ilqg_envs.envs.registry import ENV_SPECS, HAS_PETTINGZOO_REGISTRY
        assert pettingzoo.__version__ == "{PETTINGZOO_FLOOR}", pettingzoo.__version__
        assert not HAS_PETTINGZOO_REGISTRY
        for env_id in ENV_SPECS:
            env = ilqg_envs.make(env_id, max_cycles=3)
            obs, info = env.reset(seed=0)
            while env.agents:
                obs, rew, term, trunc, info = env.step({{a: env.action_space(a).sample() for a in env.agents}})
            assert all(trunc.values())
            env.close()
        print("ok", pettingzoo.__version__)
    """,
    )
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr[-3000:]


#: AgileRL 2.58 pins pettingzoo<1.27 and tensordict 0.13 and imports peft (hence transformers)
#: unconditionally: it gets a venv of its own, on top of this one's packages (docs/clients.md).
#: The list: AgileRL's resolved dependencies (``pip install --dry-run agilerl==2.58.0
#: torch==2.13.0`` in an empty venv) that this venv lacks, the two clashing pins, and peft's.
AGILERL_PACKAGES = [
    "accelerate==1.16.0",
    "agilerl==2.58.0",
    "agilerl-arena==1.29.0",
    "aiofiles==25.1.0",
    "annotated-doc==0.0.7",
    "annotated-types==0.8.0",
    "antlr4-python3-runtime==4.9.3",
    "anyio==4.16.0",
    "cfgv==3.5.0",
    "cryptography==51.0.1",
    "cwevals==0.0.1b1",
    "deprecation==2.1.0",
    "dill==0.4.1",
    "distro==1.9.0",
    "fastrand==3.1.0",
    "flatten-dict==0.5.0",
    "google-api-core==2.46.1",
    "google-auth==2.63.5",
    "google-cloud-core==2.9.1",
    "google-cloud-storage==3.18.1",
    "google-crc32c==1.9.1",
    "google-resumable-media==2.11.0",
    "googleapis-common-protos==1.76.0",
    "h11==0.16.0",
    "hf-xet==1.8.2",
    "httpcore==1.0.9",
    "httpcore2==2.18.1",
    "httpx==0.29.0",
    "httpx2==2.18.1",
    "huggingface_hub==2.7.0",
    "hydra-core==1.3.8",
    "identify==2.6.20",
    "importlib_metadata==10.2.0",
    "jax==0.10.2",
    "jaxlib==0.10.2",
    "jwcrypto==1.6.3",
    "lazy-importer==0.1.0",
    "lazy-loader==0.6",
    "markdown-it-py==4.3.0",
    "mdurl==0.1.2",
    "minari==0.5.4",
    "ml_dtypes==0.7.0",
    "mpe2==1.2.0",
    "nodeenv==1.12.0",
    "omegaconf==2.3.1",
    "opentelemetry-api==1.45.2",
    "opentelemetry-exporter-http-transport==0.66b2",
    "opentelemetry-exporter-otlp-common==0.66b2",
    "opentelemetry-exporter-otlp-proto-common==1.45.2",
    "opentelemetry-exporter-otlp-proto-http==1.45.2",
    "opentelemetry-proto==1.45.2",
    "opentelemetry-sdk==1.45.2",
    "opentelemetry-semantic-conventions==0.66b2",
    "opt_einsum==3.4.0",
    "orjson==3.13.0",
    "pettingzoo==1.26.1",
    "pre_commit==4.7.0",
    "proto-plus==1.29.0",
    "psutil==7.2.2",
    "pyarrow==26.0.1",
    "pyasn1==0.6.5",
    "pyasn1_modules==0.4.2",
    "pydantic==2.14.4",
    "pydantic_core==2.50.5",
    "pymunk==7.3.1",
    "python-discovery==1.9.12",
    "python-keycloak==7.1.1",
    "redis==8.1.0",
    "requests-toolbelt==1.0.0",
    "rich==15.0.0",
    "safetensors==0.8.0",
    "shellingham==1.5.4",
    "sniffio==1.3.1",
    "tabulate==0.10.0",
    "tensordict==0.13.0",
    "termcolor==3.4.0",
    "truststore==0.10.5",
    "typer==0.29.3",
    "typing-inspection==0.4.5",
    "wandb==0.31.0",
    "xxhash==4.1.0",
    "zipp==4.1.2",
    "peft==0.21.2",
    "transformers",
    "tokenizers",
    "regex",
]


@pytest.mark.clients
@pytest.mark.parametrize("env_id", ["ilqg/LinearGaussian-v0", "ilqg/IntersectionNonlinear-v0"])
def test_agilerl_async_vector_env(env_id):
    py = _side_venv("ilqg_agilerl_venv", AGILERL_PACKAGES)
    res = _run_in(
        py,
        f"""
        import numpy as np, ilqg_envs
        from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv
        env_id = {env_id!r}
        T = ilqg_envs.make(env_id).T
        vec = AsyncPettingZooVecEnv([lambda: ilqg_envs.make(env_id) for _ in range(2)])
        obs, info = vec.reset(seed=0)
        ends = 0
        for t in range(T + 2):
            actions = {{a: np.stack([vec.single_action_space(a).sample() for _ in range(2)]) for a in vec.agents}}
            obs, rew, term, trunc, info = vec.step(actions)
            ends += int(np.asarray(term["agent_0"]).all())
            assert not np.asarray(trunc["agent_0"]).any()
        vec.close()
        assert ends == 1, ends
        print("ok")
    """,
        timeout=900,
    )
    if res.returncode != 0 and "ModuleNotFoundError" in res.stderr:
        pytest.skip(f"AgileRL's side venv lacks a module: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr[-3000:]


@pytest.mark.clients
def test_doc_example_agilerl_runs():
    py = _side_venv("ilqg_agilerl_venv", AGILERL_PACKAGES)
    res = _run_in(py, _tiny(_doc_examples()["AgileRL IPPO"]), timeout=900)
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
