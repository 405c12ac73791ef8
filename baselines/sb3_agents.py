"""stable-baselines3 agents on the suite: PPO and SAC, per agent or parameter-shared, with saved
models, logs and evaluation.

* :func:`train_single_agent` -- one agent on :class:`~ilqg_envs.wrappers.SingleAgentEnv` (the
  others on fixed policies, the equilibrium by default: the agent learns a best response, whose
  optimum is known exactly for linear games), ``n_envs`` env copies in SB3's ``DummyVecEnv``.
* :func:`train_per_agent` -- :func:`train_single_agent` for every agent.
* :func:`train_shared` -- one model for all agents on
  :class:`~ilqg_envs.wrappers.MultiAgentVecEnv` (parameter sharing; the agent's one-hot index is
  appended to its observation).

Defaults (:data:`DEFAULT_HYPERPARAMETERS`): ``gamma = 1`` (the games' objective is the
undiscounted finite-horizon sum of eq. (2); the bridges report the game's horizon as a
termination, so nothing is bootstrapped past T), ``MlpPolicy`` with SB3's default network, CPU;
for PPO an initial action noise of std e^-1 ~ 0.37 of the normalised range (SB3's default 1.0
makes early rollouts of an LQ game diverge) and rollouts of 256 steps per env copy.  Logs: SB3's CSV logger (``progress.csv``: the
training curve ``rollout/ep_rew_mean`` against ``time/total_timesteps``) and, when
``tensorboard`` is importable, TensorBoard event files in the same folder.  A
:class:`TrainedModel` saves the SB3 zip plus a JSON sidecar (algorithm, agents, action maps) and
loads back with :meth:`TrainedModel.load`; :meth:`TrainedModel.policy` is a policy
``(agent, obs, t) -> env action`` for :func:`baselines.metrics.evaluate_policy`.
"""

from __future__ import annotations

import csv
import importlib.util
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from ilqg_envs.errors import ConfigError, FileFormatError
from ilqg_envs.wrappers.sb3 import MultiAgentVecEnv
from ilqg_envs.wrappers.single_agent import ActionMap, SingleAgentEnv

__all__ = [
    "ALGORITHMS",
    "DEFAULT_HYPERPARAMETERS",
    "LinearSchedule",
    "parse_schedule",
    "TrainedModel",
    "obs_normalization_from",
    "SIDECAR_FORMAT",
    "train_single_agent",
    "train_per_agent",
    "train_shared",
    "joint_policy",
    "make_logger",
    "tensorboard_available",
    "read_training_curve",
    "PeriodicEvaluation",
]

ALGORITHMS = ("PPO", "SAC")

#: Our defaults per algorithm (SB3's otherwise); ``algo_kwargs`` override them.
DEFAULT_HYPERPARAMETERS = {
    "PPO": dict(
        n_steps=256,
        batch_size=256,
        n_epochs=10,
        learning_rate=1e-3,
        gamma=1.0,
        gae_lambda=0.95,
        policy_kwargs=dict(log_std_init=-1.0),
    ),
    "SAC": dict(
        learning_rate=1e-3, gamma=1.0, buffer_size=100_000, learning_starts=500, batch_size=256
    ),
}


class LinearSchedule:
    """A learning rate decaying linearly from ``start`` to 0 over one ``learn`` call.

    SB3 calls a schedule with the remaining progress (1 at the start of ``learn``, 0 at its end).
    Written ``"linear:<start>"`` in configurations (:func:`parse_schedule`).  A model file saves
    it, but :meth:`TrainedModel.load` never unpickles it (it is rebuilt from the sidecar as the
    float it starts from).
    """

    def __init__(self, start: float):
        self.start = float(start)

    def __call__(self, progress_remaining: float) -> float:
        # SB3 overshoots the requested timesteps by up to one rollout, where its progress_remaining
        # goes negative: unclamped, the last update would be gradient ascent (measured: a policy at
        # normalised score 0.9999 fell to 0.07 in that one update)
        return self.start * max(float(progress_remaining), 0.0)

    def __repr__(self) -> str:
        return f"linear:{self.start:g}"


def parse_schedule(name: str, value):
    """A hyperparameter value: numbers unchanged, ``"linear:<start>"`` -> :class:`LinearSchedule`.

    Raises ConfigError (naming ``name``) for any other string or a start that is not a positive
    finite number.
    """
    if not isinstance(value, str):
        return value
    kind, sep, raw = value.partition(":")
    try:
        start = float(raw)
    except ValueError:
        start = float("nan")
    if kind != "linear" or not sep or not np.isfinite(start) or start <= 0:
        raise ConfigError(
            f"{name}: expected a number or 'linear:<start>' with start > 0, found {value!r}"
        )
    return LinearSchedule(start)


def tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def make_logger(folder, verbose: bool = False):
    """An SB3 logger writing ``progress.csv`` (and TensorBoard events when available) to ``folder``."""
    from stable_baselines3.common.logger import configure

    formats = (
        ["csv"]
        + (["tensorboard"] if tensorboard_available() else [])
        + (["stdout"] if verbose else [])
    )
    return configure(str(folder), formats)


def read_training_curve(log_dir) -> tuple[np.ndarray, np.ndarray]:
    """(timesteps, rollout/ep_rew_mean) from an SB3 ``progress.csv`` in ``log_dir`` (rows without it skipped)."""
    path = Path(log_dir) / "progress.csv"
    if not path.is_file():
        raise FileFormatError(f"log_dir: expected {path} (an SB3 CSV log), found no such file")
    ts, rew = [], []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            r, t = row.get("rollout/ep_rew_mean", ""), row.get("time/total_timesteps", "")
            if r not in ("", None) and t not in ("", None):
                ts.append(float(t))
                rew.append(float(r))
    return np.asarray(ts), np.asarray(rew)


def algo_class(algo: str):
    if algo not in ALGORITHMS:
        raise ConfigError(f"algo: expected one of {list(ALGORITHMS)}, found {algo!r}")
    import stable_baselines3 as sb3

    return getattr(sb3, algo)


#: Version of the JSON sidecar written by :meth:`TrainedModel.save` (2: spaces and schedules in it).
SIDECAR_FORMAT = 2

#: Classes a model's ``policy_kwargs`` may name (saved by name, rebuilt from this list, never unpickled).
_SAFE_CLASSES = {
    f"torch.nn.{n}": ("torch.nn", n)
    for n in ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus", "Identity")
}
_SAFE_CLASSES.update(
    {f"torch.optim.{n}": ("torch.optim", n) for n in ("Adam", "AdamW", "SGD", "RMSprop")}
)


def _box_to_json(space) -> dict:
    from gymnasium import spaces

    if not isinstance(space, spaces.Box):
        raise ConfigError(
            f"model: only Box observation/action spaces can be saved, found {type(space).__name__}"
        )
    return {
        "low": space.low.tolist(),
        "high": space.high.tolist(),
        "shape": list(space.shape),
        "dtype": str(space.dtype),
    }


def _box_from_json(spec, what: str):
    from gymnasium import spaces

    try:
        dtype = {"float32": np.float32, "float64": np.float64}[spec["dtype"]]
        shape = tuple(int(k) for k in spec["shape"])
        low = np.asarray(spec["low"], dtype=dtype).reshape(shape)
        high = np.asarray(spec["high"], dtype=dtype).reshape(shape)
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(
            f"path: the sidecar's {what} must be a Box {{low, high, shape, dtype float32|float64}}, "
            f"found {str(spec)[:120]} ({e})"
        ) from None
    return spaces.Box(low, high, shape, dtype)


def _safe_class(name: str):
    import importlib

    module, attr = _SAFE_CLASSES[name]
    return getattr(importlib.import_module(module), attr)


def _encode_policy_kwargs(kw: dict) -> dict:
    by_class = {_safe_class(n): n for n in _SAFE_CLASSES}
    out = {}
    for k, v in kw.items():
        if isinstance(v, type):
            if v not in by_class:
                raise ConfigError(
                    f"policy_kwargs[{k!r}]: a saved model may only name the classes "
                    f"{sorted(_SAFE_CLASSES)}, found {v!r}"
                )
            out[k] = {"class": by_class[v]}
        else:
            try:
                json.dumps(v)
            except TypeError:
                raise ConfigError(
                    f"policy_kwargs[{k!r}]: a saved model may only hold JSON values and the classes "
                    f"{sorted(_SAFE_CLASSES)}, found {v!r}"
                ) from None
            out[k] = v
    return out


def _decode_policy_kwargs(kw) -> dict:
    if not isinstance(kw, dict):
        raise FileFormatError(f"path: the sidecar's policy_kwargs must be an object, found {kw!r}")
    out = {}
    for k, v in kw.items():
        if isinstance(v, dict) and set(v) == {"class"}:
            if v["class"] not in _SAFE_CLASSES:
                raise FileFormatError(
                    f"path: policy_kwargs[{k!r}] names {v['class']!r}, expected one of "
                    f"{sorted(_SAFE_CLASSES)}"
                )
            out[k] = _safe_class(v["class"])
        else:
            out[k] = v
    return out


def _schedule_value(x):
    """A float hyperparameter or schedule, as the float it starts from (progress_remaining = 1)."""
    if x is None:
        return None
    return float(x(1.0)) if callable(x) else float(x)


def obs_normalization_from(vec_normalize) -> dict | None:
    """The observation statistics of an SB3 ``VecNormalize`` (or None if it does not normalise
    observations), as the JSON dict :class:`TrainedModel` applies and saves (``obs_norm``)."""
    if vec_normalize is None or not getattr(vec_normalize, "norm_obs", False):
        return None
    rms = vec_normalize.obs_rms
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "count": float(rms.count),
        "epsilon": float(vec_normalize.epsilon),
        "clip_obs": float(vec_normalize.clip_obs),
    }


def _check_obs_norm(norm, size: int | None = None):
    if norm is None:
        return None
    try:
        mean, var = (
            np.asarray(norm["mean"], dtype=np.float64),
            np.asarray(norm["var"], dtype=np.float64),
        )
        eps, clip = float(norm["epsilon"]), float(norm["clip_obs"])
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(
            f"path: the sidecar's obs_norm must be {{mean, var, epsilon, clip_obs}}, found "
            f"{str(norm)[:120]} ({e})"
        ) from None
    if (
        mean.shape != var.shape
        or mean.ndim != 1
        or (size is not None and mean.shape != (size,))
        or not (np.all(np.isfinite(mean)) and np.all(var >= 0) and eps > 0 and clip > 0)
    ):
        raise FileFormatError(
            f"path: the sidecar's obs_norm must hold finite mean and var >= 0 of shape "
            f"({size},), epsilon > 0 and clip_obs > 0, found mean {mean.shape}, var {var.shape}"
        )
    return dict(norm)


@dataclass(eq=False)
class TrainedModel:
    """An SB3 model and what is needed to act with it in the env.

    Attributes:
        model: the SB3 algorithm object.  algo: ``"PPO"`` or ``"SAC"``.
        agents: the learning agents, in slot order (one for a per-agent model).
        action_maps: one :class:`~ilqg_envs.wrappers.single_agent.ActionMap` per learning agent.
        agent_index: whether the model's observations carry the agent's one-hot index.
        log_dir, model_path: where its logs and its saved files are (or None).
        obs_norm: observation normalisation the model was trained with (``VecNormalize``'s
            statistics, see :func:`obs_normalization_from`), applied by :meth:`act`; None: none.
    """

    model: object
    algo: str
    agents: tuple
    action_maps: list
    agent_index: bool = False
    log_dir: Path | None = None
    model_path: Path | None = None
    info: dict = field(default_factory=dict)
    obs_norm: dict | None = None

    def _model_obs(self, agent, obs) -> np.ndarray:
        o = np.asarray(obs).reshape(-1)
        if self.agent_index:
            onehot = np.zeros(len(self.agents), dtype=o.dtype)
            onehot[self.agents.index(agent)] = 1
            o = np.concatenate((o, onehot))
        return o

    def normalise(self, o: np.ndarray) -> np.ndarray:
        """``VecNormalize``'s observation transform, clip((o - mean) / sqrt(var + eps), +-clip_obs)."""
        if self.obs_norm is None:
            return o
        n = self.obs_norm
        z = (o - np.asarray(n["mean"])) / np.sqrt(np.asarray(n["var"]) + n["epsilon"])
        return np.clip(z, -n["clip_obs"], n["clip_obs"]).astype(o.dtype)

    def act(self, agent, obs, t=None, deterministic: bool = True) -> np.ndarray:
        """The env action of ``agent`` for its observation (float32)."""
        if agent not in self.agents:
            raise ConfigError(f"agent: this model controls {list(self.agents)}, found {agent!r}")
        o = self._model_obs(agent, obs)
        want = self.model.observation_space.shape
        if o.shape != want:
            raise ConfigError(
                f"obs: this model was trained on observations of shape {want}, found {o.shape} "
                "(a model of another env?)"
            )
        a, _ = self.model.predict(self.normalise(o), deterministic=deterministic)
        return self.action_maps[self.agents.index(agent)].to_env(a).astype(np.float32)

    def policy(self, deterministic: bool = True) -> Callable:
        """A policy ``(agent, obs, t) -> env action`` for the agents this model controls."""
        return lambda agent, obs, t=None: self.act(agent, obs, t, deterministic)

    def save(self, path) -> Path:
        """Save ``path``.zip (SB3: the tensors, plus SB3's own fields) and ``path``.json (our sidecar:
        everything :meth:`load` needs to rebuild the model without unpickling); returns the zip's path."""
        path = Path(path).with_suffix("")
        path.parent.mkdir(parents=True, exist_ok=True)
        m = self.model
        train_freq = getattr(m, "train_freq", None)
        sb3 = {
            "observation_space": _box_to_json(m.observation_space),
            "action_space": _box_to_json(m.action_space),
            "policy_kwargs": _encode_policy_kwargs(dict(getattr(m, "policy_kwargs", {}) or {})),
            "learning_rate": _schedule_value(m.learning_rate),
            "clip_range": _schedule_value(getattr(m, "clip_range", None)),
            "clip_range_vf": _schedule_value(getattr(m, "clip_range_vf", None)),
            "train_freq": None
            if train_freq is None
            else [int(train_freq.frequency), train_freq.unit.value],
        }
        side = {
            "format": SIDECAR_FORMAT,
            "algo": self.algo,
            "agents": list(self.agents),
            "agent_index": self.agent_index,
            "action_maps": [
                {
                    "center": m.center.tolist(),
                    "half_range": m.half_range.tolist(),
                    "normalised": m.normalised,
                }
                for m in self.action_maps
            ],
            "obs_norm": self.obs_norm,
            "sb3": sb3,
            "info": self.info,
        }
        blob = json.dumps(side, indent=2).encode()  # fails before anything is written if not JSON
        m.save(str(path))
        from ilqg_envs.core.io import atomic_write_bytes

        atomic_write_bytes(path.with_suffix(".json"), blob)
        self.model_path = path.with_suffix(".zip")
        return self.model_path

    @classmethod
    def load(cls, path) -> TrainedModel:
        """Load a model saved by :meth:`save` (``path`` with or without ``.zip``) without unpickling.

        SB3's zip stores some fields pickled (cloudpickle, base64 in its ``data`` JSON): unpickling
        them could run any code a model file carries.  Every such field is replaced (SB3's
        ``custom_objects``) by a value rebuilt from our JSON sidecar or set empty (rollout state), and
        the tensors are read with ``torch.load(weights_only=True)`` (SB3 >= 2.3 does so).  A zip with
        a pickled field this loader does not know raises :class:`FileFormatError` naming it, as do
        tensors that are not plain weights.  What a model file may contain: ``docs/models.md``.
        """
        import zipfile

        path = Path(path).with_suffix("")
        side_path, zip_path = path.with_suffix(".json"), path.with_suffix(".zip")
        try:
            side = json.loads(side_path.read_text())
            algo = side["algo"]
            maps = [
                ActionMap(
                    np.asarray(m["center"], dtype=np.float64),
                    np.asarray(m["half_range"], dtype=np.float64),
                    bool(m["normalised"]),
                )
                for m in side["action_maps"]
            ]
            agents = tuple(side["agents"])
            sb3 = side["sb3"]
            if side.get("format") != SIDECAR_FORMAT or not isinstance(sb3, dict):
                raise ValueError(f"format {side.get('format')!r}, expected {SIDECAR_FORMAT}")
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise FileFormatError(
                f"path: expected the sidecar {side_path} written by TrainedModel.save "
                f"(format {SIDECAR_FORMAT}), found an unreadable file ({e!r})"
            ) from None
        algo_cls = algo_class(algo)
        try:
            with zipfile.ZipFile(zip_path) as zf:
                data = json.loads(zf.read("data"))
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
            raise FileFormatError(
                f"path: expected an SB3 model zip {zip_path} with a JSON 'data' member, "
                f"found an unreadable file ({e!r})"
            ) from None
        if not isinstance(data, dict):
            raise FileFormatError(f"path: the 'data' member of {zip_path} must be a JSON object")
        custom = _rebuilt_fields(algo_cls, sb3)
        pickled = sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)
        unknown = [k for k in pickled if k not in custom]
        if unknown:
            raise FileFormatError(
                f"path: {zip_path} holds pickled fields {unknown} that TrainedModel.load does not "
                f"rebuild (it never unpickles; known fields: {sorted(custom)})"
            )
        obs_space = custom["observation_space"]
        obs_norm = _check_obs_norm(side.get("obs_norm"), int(np.prod(obs_space.shape)))
        import pickle

        try:
            model = algo_cls.load(str(zip_path), device="cpu", custom_objects=custom)
        except (
            pickle.UnpicklingError,
            RuntimeError,
            ValueError,
            KeyError,
            AttributeError,
            TypeError,
        ) as e:
            raise FileFormatError(
                f"path: {zip_path} is not a loadable {algo} model with plain weights "
                f"(tensors are read with weights_only=True): {type(e).__name__}: "
                f"{str(e)[:300]}"
            ) from None
        return cls(
            model,
            algo,
            agents,
            maps,
            bool(side.get("agent_index", False)),
            None,
            zip_path,
            dict(side.get("info", {})),
            obs_norm,
        )


def _rebuilt_fields(algo_cls, sb3: dict) -> dict:
    """The value of every field SB3 pickles, rebuilt from the sidecar (or reset, for rollout state)."""
    from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from stable_baselines3.common.utils import FloatSchedule

    lr = sb3.get("learning_rate")
    if not isinstance(lr, (int, float)) or isinstance(lr, bool):
        raise FileFormatError(
            f"path: the sidecar's sb3.learning_rate must be a number, found {lr!r}"
        )
    custom = {
        "observation_space": _box_from_json(sb3.get("observation_space"), "observation_space"),
        "action_space": _box_from_json(sb3.get("action_space"), "action_space"),
        "policy_class": algo_cls.policy_aliases["MlpPolicy"],
        "policy_kwargs": _decode_policy_kwargs(sb3.get("policy_kwargs", {})),
        "lr_schedule": FloatSchedule(float(lr)),
        "learning_rate": float(lr),
        "rollout_buffer_class": RolloutBuffer,
        "replay_buffer_class": ReplayBuffer,
        # rollout state: reset on the next learn(); never needed to act
        "_last_obs": None,
        "_last_episode_starts": None,
        "_last_original_obs": None,
        "ep_info_buffer": None,
        "ep_success_buffer": None,
    }
    for name in ("clip_range", "clip_range_vf"):
        v = sb3.get(name)
        if v is not None:
            custom[name] = float(v)
    if sb3.get("train_freq") is not None:
        try:
            n, unit = sb3["train_freq"]
            custom["train_freq"] = TrainFreq(int(n), TrainFrequencyUnit(unit))
        except (TypeError, ValueError) as e:
            raise FileFormatError(
                f"path: the sidecar's sb3.train_freq must be [n, 'step'|'episode'], found "
                f"{sb3['train_freq']!r} ({e})"
            ) from None
    return custom


def _hyper(algo, algo_kwargs):
    kw = dict(DEFAULT_HYPERPARAMETERS[algo])
    kw.update(algo_kwargs or {})
    return kw


def _check_budget(total_timesteps, seed):
    if not isinstance(total_timesteps, (int, np.integer)) or total_timesteps < 1:
        raise ConfigError(f"total_timesteps: expected an integer >= 1, found {total_timesteps!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ConfigError(f"seed: expected an int, found {seed!r}")


def _learn(model, total_timesteps, log_dir, progress_bar, callback=None):
    if log_dir is not None:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        model.set_logger(make_logger(log_dir))
    model.learn(int(total_timesteps), progress_bar=progress_bar, callback=callback)


def train_single_agent(
    env_fn: Callable,
    agent,
    others=None,
    algo: str = "PPO",
    total_timesteps: int = 20_000,
    seed: int = 0,
    n_envs: int = 4,
    log_dir=None,
    save_path=None,
    action_scale="auto",
    env_wrapper: Callable | None = None,
    algo_kwargs: dict | None = None,
    progress_bar: bool = False,
    callback=None,
) -> TrainedModel:
    """Train ``agent`` with PPO or SAC on :class:`SingleAgentEnv` views of ``n_envs`` env copies.

    Args:
        env_fn: zero-argument callable returning a fresh ParallelEnv.
        agent: the learning agent (id or index).
        others: the other agents' policies (default: the equilibrium of the env's game).
        algo: ``"PPO"`` or ``"SAC"``.  total_timesteps: environment steps of the learner.
        seed: ``PPO(seed=seed)``: torch, the action noise and env copy k's first reset
            (``seed + k``).
        log_dir: folder for ``progress.csv`` (and TensorBoard events); None: no logs.
        save_path: where to save the model (``.zip`` + ``.json``); None: not saved.
        action_scale: as :class:`SingleAgentEnv`.
        env_wrapper: optional callable applied to each fresh ParallelEnv before the view (e.g.
            ``lambda e: IdentifiedReward(e, costs)``).
        algo_kwargs: overrides of :data:`DEFAULT_HYPERPARAMETERS`.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    cls = algo_class(algo)
    _check_budget(total_timesteps, seed)
    if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
        raise ConfigError(f"n_envs: expected an integer >= 1, found {n_envs!r}")
    wrap = env_wrapper or (lambda e: e)
    views = []

    def make():
        v = SingleAgentEnv(wrap(env_fn()), agent, others, action_scale=action_scale)
        views.append(v)
        return Monitor(v)

    venv = DummyVecEnv([make for _ in range(int(n_envs))])
    model = cls(
        "MlpPolicy", venv, seed=int(seed), device="cpu", verbose=0, **_hyper(algo, algo_kwargs)
    )
    _learn(model, total_timesteps, log_dir, progress_bar, callback)
    v0 = views[0]
    tm = TrainedModel(
        model,
        algo,
        (v0.agent,),
        [v0.action_map],
        False,
        None if log_dir is None else Path(log_dir),
        info={
            "mode": "single_agent",
            "total_timesteps": int(total_timesteps),
            "seed": int(seed),
            "n_envs": int(n_envs),
        },
    )
    if save_path is not None:
        tm.save(save_path)
    return tm


def train_per_agent(
    env_fn: Callable,
    algo: str = "PPO",
    total_timesteps: int = 20_000,
    seed: int = 0,
    log_dir=None,
    save_dir=None,
    **kwargs,
) -> dict:
    """:func:`train_single_agent` for every agent (agent k with seed ``seed + 1000 k``), the others on
    their equilibrium strategy (or ``others=``); returns {agent: TrainedModel}."""
    agents = list(env_fn().possible_agents)
    out = {}
    for k, a in enumerate(agents):
        ld = None if log_dir is None else Path(log_dir) / a
        sp = None if save_dir is None else Path(save_dir) / f"{algo.lower()}_{a}"
        out[a] = train_single_agent(
            env_fn,
            a,
            algo=algo,
            total_timesteps=total_timesteps,
            seed=seed + 1000 * k,
            log_dir=ld,
            save_path=sp,
            **kwargs,
        )
    return out


def train_shared(
    env_fn: Callable,
    algo: str = "PPO",
    total_timesteps: int = 20_000,
    seed: int = 0,
    n_copies: int = 4,
    agents=None,
    others=None,
    log_dir=None,
    save_path=None,
    action_scale="auto",
    env_wrapper: Callable | None = None,
    algo_kwargs: dict | None = None,
    progress_bar: bool = False,
    callback=None,
) -> TrainedModel:
    """One model for all (or the given) agents on :class:`MultiAgentVecEnv` (parameter sharing).

    ``total_timesteps`` counts VecEnv slot-steps (n_copies x agents per env step).  With several
    learning agents their observations carry the agent's one-hot index.  Other arguments as
    :func:`train_single_agent`.
    """
    cls = algo_class(algo)
    _check_budget(total_timesteps, seed)
    wrap = env_wrapper or (lambda e: e)
    venv = MultiAgentVecEnv(
        lambda: wrap(env_fn()),
        n_copies,
        seed=int(seed),
        agents=agents,
        others=others,
        action_scale=action_scale,
    )
    model = cls(
        "MlpPolicy", venv, seed=int(seed), device="cpu", verbose=0, **_hyper(algo, algo_kwargs)
    )
    _learn(model, total_timesteps, log_dir, progress_bar, callback)
    tm = TrainedModel(
        model,
        algo,
        tuple(venv.learners),
        list(venv.action_maps),
        venv.agent_index,
        None if log_dir is None else Path(log_dir),
        info={
            "mode": "shared",
            "total_timesteps": int(total_timesteps),
            "seed": int(seed),
            "n_copies": int(n_copies),
        },
    )
    if save_path is not None:
        tm.save(save_path)
    return tm


def joint_policy(models, fallback=None, agents=None) -> dict:
    """{agent: policy} from a TrainedModel (shared) or a dict {agent: TrainedModel}.

    With ``fallback`` (a policy, e.g. an equilibrium
    :class:`~ilqg_envs.wrappers.StrategyPolicy`) and ``agents`` (all the env's agents), the
    agents no model controls get ``fallback``.
    """
    if isinstance(models, TrainedModel):
        models = {a: models for a in models.agents}
    out = {}
    for a, m in models.items():
        if not isinstance(m, TrainedModel):
            raise ConfigError(f"models[{a!r}]: expected a TrainedModel, found {type(m).__name__}")
        out[a] = m.policy()
    if fallback is not None:
        if agents is None:
            raise ConfigError(
                "agents: expected the env's agents together with fallback=, found None"
            )
        for a in agents:
            out.setdefault(a, fallback)
    return out


class PeriodicEvaluation(BaseCallback):
    """An SB3 callback calling ``evaluate(model) -> float`` every ``every`` environment steps (and at
    the end), recording ``(timesteps, value)`` in :attr:`curve` -- e.g. the return on the *true*
    reward of a model trained on another one."""

    def __init__(self, evaluate: Callable, every: int):
        super().__init__()
        if not isinstance(every, (int, np.integer)) or every < 1:
            raise ConfigError(f"every: expected an integer >= 1, found {every!r}")
        self.evaluate, self.every = evaluate, int(every)
        self.curve: list[tuple[int, float]] = []
        self._next = 0

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.curve.append((int(self.num_timesteps), float(self.evaluate(self.model))))
            self._next = self.num_timesteps + self.every
        return True

    def _on_training_end(self) -> None:
        if not self.curve or self.curve[-1][0] != self.num_timesteps:
            self.curve.append((int(self.num_timesteps), float(self.evaluate(self.model))))
