"""TrainedModel.load never unpickles: crafted model files whose pickled fields would run code.

The oracle that the payload is real: SB3's own ``PPO.load`` on the same crafted zip writes the
marker file; ``TrainedModel.load`` must not, and must either load the model (every pickled field
rebuilt from the sidecar: same actions as the original) or raise a typed error naming the problem.
"""

import base64
import io
import json
import sys
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from baselines.sb3_agents import (
    TrainedModel,
    obs_normalization_from,
    train_shared,
    train_single_agent,
)
from ilqg_envs.envs import LQGameParallelEnv, make_paper_linear_env
from ilqg_envs.errors import ConfigError, FileFormatError

sys.path.insert(0, str(Path(__file__).parent))
from test_baselines import one_player_game  # noqa: E402


class WritesAFile:
    """Unpickling this object writes ``marker`` (what a hostile model file could do, and worse)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('code ran')",))


def env_fn():
    return LQGameParallelEnv(one_player_game(T=5))


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("model")
    tm = train_single_agent(
        env_fn,
        "agent_0",
        algo="PPO",
        total_timesteps=64,
        n_envs=1,
        seed=0,
        save_path=d / "ppo",
        algo_kwargs=dict(n_steps=32, batch_size=32, n_epochs=1),
    )
    obs = [env_fn().reset(seed=s)[0]["agent_0"] for s in range(5)]
    return d / "ppo.zip", tm, obs


def craft(src: Path, dst: Path, data_fn=None, members=None):
    """Copy an SB3 zip, rewriting its ``data`` JSON by ``data_fn`` and replacing ``members``; the
    sidecar is copied unchanged."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            blob = zin.read(name)
            if name == "data" and data_fn is not None:
                blob = json.dumps(data_fn(json.loads(blob))).encode()
            if members and name in members:
                blob = members[name]
            zout.writestr(name, blob)
    dst.with_suffix(".json").write_bytes(src.with_suffix(".json").read_bytes())
    return dst


def poison(marker, keys=None):
    payload = base64.b64encode(cloudpickle.dumps(WritesAFile(marker))).decode()

    def fn(data):
        for k, v in list(data.items()):
            if isinstance(v, dict) and ":serialized:" in v and (keys is None or k in keys):
                v[":serialized:"] = payload
        for k in keys or ():
            data.setdefault(k, {":type:": "<class 'object'>", ":serialized:": payload})
        return data

    return fn


def test_every_pickled_field_poisoned_loads_without_running_code(saved, tmp_path):
    src, tm, obs = saved
    marker = tmp_path / "pwned.txt"
    bad = craft(src, tmp_path / "bad.zip", poison(marker))
    with pytest.raises(
        ValueError
    ):  # the oracle: SB3's own loader runs the payload (then trips on its None)
        PPO.load(bad, device="cpu")
    assert marker.read_text() == "code ran"
    marker.unlink()
    loaded = TrainedModel.load(bad)
    assert not marker.exists()
    for o in obs:
        np.testing.assert_array_equal(loaded.act("agent_0", o), tm.act("agent_0", o))
    assert loaded.model.observation_space == tm.model.observation_space
    assert loaded.model.clip_range(1.0) == tm.model.clip_range(1.0)
    assert loaded.model.lr_schedule(1.0) == tm.model.lr_schedule(1.0)


def test_unknown_pickled_field_is_a_typed_error_and_runs_nothing(saved, tmp_path):
    src, _, _ = saved
    marker = tmp_path / "pwned.txt"
    bad = craft(src, tmp_path / "bad.zip", poison(marker, keys=["evil"]))
    with pytest.raises(
        FileFormatError,
        match=r"holds pickled fields \['evil'\] that TrainedModel.load does not rebuild",
    ):
        TrainedModel.load(bad)
    assert not marker.exists()


def test_pickled_payload_in_the_tensors_is_a_typed_error_and_runs_nothing(saved, tmp_path):
    src, _, _ = saved
    marker = tmp_path / "pwned.txt"
    buf = io.BytesIO()
    torch.save({"mlp_extractor.policy_net.0.weight": WritesAFile(marker)}, buf)
    bad = craft(src, tmp_path / "bad.zip", members={"policy.pth": buf.getvalue()})
    with pytest.raises(
        FileFormatError, match=r"is not a loadable PPO model with plain weights .*weights_only=True"
    ):
        TrainedModel.load(bad)
    assert not marker.exists()


def test_sidecar_may_name_only_listed_classes(saved, tmp_path):
    src, _, _ = saved
    bad = craft(src, tmp_path / "bad.zip")
    side = json.loads(bad.with_suffix(".json").read_text())
    side["sb3"]["policy_kwargs"] = {"activation_fn": {"class": "os.system"}}
    bad.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(
        FileFormatError,
        match=r"policy_kwargs\['activation_fn'\] names 'os.system', expected one of",
    ):
        TrainedModel.load(bad)
    side["format"] = 1
    bad.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(FileFormatError, match=r"written by TrainedModel.save \(format 2\)"):
        TrainedModel.load(bad)


def test_custom_architecture_and_obs_normalisation_round_trip(tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    sh = train_shared(
        lambda: make_paper_linear_env(constrained=False),
        "PPO",
        64,
        seed=1,
        n_copies=1,
        algo_kwargs=dict(
            n_steps=32,
            batch_size=32,
            n_epochs=1,
            policy_kwargs=dict(net_arch=[16], activation_fn=torch.nn.ReLU),
        ),
    )
    venv = VecNormalize(sh.model.get_env(), gamma=1.0)
    venv.obs_rms.mean[:] = np.linspace(-1, 1, venv.obs_rms.mean.size)
    venv.obs_rms.var[:] = np.linspace(0.5, 3, venv.obs_rms.var.size)
    sh.obs_norm = obs_normalization_from(venv)
    obs, _ = make_paper_linear_env(constrained=False).reset(seed=3)
    o = sh._model_obs("agent_1", obs["agent_1"])
    np.testing.assert_allclose(
        sh.normalise(o), venv.normalize_obs(o[None])[0], rtol=1e-6
    )  # VecNormalize's own
    sh.save(tmp_path / "shared")
    loaded = TrainedModel.load(tmp_path / "shared.zip")
    assert (
        loaded.model.policy_kwargs["activation_fn"] is torch.nn.ReLU
        and loaded.obs_norm == sh.obs_norm
    )
    for a in sh.agents:
        np.testing.assert_array_equal(loaded.act(a, obs[a]), sh.act(a, obs[a]))
    with pytest.raises(
        ConfigError,
        match=r"policy_kwargs\['features_extractor_class'\]: a saved model may only name",
    ):
        sh.model.policy_kwargs = dict(features_extractor_class=VecNormalize)
        sh.save(tmp_path / "refused")
    assert not (tmp_path / "refused.zip").exists() and not (tmp_path / "refused.json").exists()
