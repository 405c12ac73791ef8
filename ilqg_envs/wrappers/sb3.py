"""The SB3 bridge: the agents of several env copies as the slots of one stable-baselines3 ``VecEnv``.

Needs the ``sb3`` extra (``pip install 'ilqg-envs[sb3]'``).  Episode ends and actions follow
:mod:`ilqg_envs.wrappers.single_agent`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ..extras import require

require("stable_baselines3", feature="ilqg_envs.wrappers.MultiAgentVecEnv")
from stable_baselines3.common.vec_env.base_vec_env import VecEnv  # noqa: E402

from ..core.game import AffineStrategy  # noqa: E402
from ..errors import ConfigError  # noqa: E402
from .single_agent import make_action_map, resolve_others, try_game_view  # noqa: E402

__all__ = ["MultiAgentVecEnv"]

Policy = Callable[..., Any]


class MultiAgentVecEnv(VecEnv):
    """The agents of ``n_copies`` copies of a ParallelEnv as the slots of one SB3 ``VecEnv``.

    Slot ``c * L + k`` is learning agent ``agents[k]`` of copy c (L learning agents).  For
    parameter sharing every learning agent must have the same observation and action spaces.

    Args:
        env_fn: zero-argument callable returning a fresh ParallelEnv (called ``n_copies`` times;
            the copies must be distinct objects).
        n_copies: number of env copies B >= 1 (``num_envs = B * L``).
        seed: copy c is reset with seed ``seed + c`` at the first reset (and after
            :meth:`seed`); later automatic resets continue each copy's own generator, so a run is
            reproducible and copies never share a generator.  ``PPO(seed=s)`` calls
            ``seed(s)``, which re-seeds copy c with ``s + c``.
        agents: the learning agents (default all); the others follow ``others``.
        others: policies of the non-learning agents, as in :class:`SingleAgentEnv` (resolved per
            copy, so the default equilibrium strategy is that of each copy's game).
        agent_index: append the one-hot index k of the slot's agent (L entries) to its
            observation (default: True when L > 1).
        action_scale: as in :class:`SingleAgentEnv`.

    Episode ends: a slot is done when its agent's episode ends (module docstring:
    ``info["TimeLimit.truncated"]`` is True only for an external limit), with
    ``info["terminal_observation"]`` (the agent's last observation, index appended) and
    ``info["episode"] = {"r": return, "l": length, "t": seconds}`` (as SB3's Monitor, so
    ``rollout/ep_rew_mean`` is logged).  A copy is reset automatically when all its agents are
    done, and the slot's observation is then the first one of the next episode.  An agent that
    leaves before the others of its copy idles until the copy resets: its slot then repeats its
    terminal observation with reward 0 and, at the copy's reset, reports one more ``done``
    without an ``"episode"`` entry (the envs of this suite end all agents together, so this never
    happens for them).
    """

    def __init__(
        self,
        env_fn: Callable[[], Any],
        n_copies: int,
        seed: int = 0,
        *,
        agents=None,
        others=None,
        agent_index: bool | None = None,
        action_scale="auto",
    ):
        if not callable(env_fn):
            raise ConfigError(
                f"env_fn: expected a callable returning a ParallelEnv, found {type(env_fn).__name__}"
            )
        if (
            not isinstance(n_copies, (int, np.integer))
            or isinstance(n_copies, bool)
            or n_copies < 1
        ):
            raise ConfigError(f"n_copies: expected an integer >= 1, found {n_copies!r}")
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise ConfigError(f"seed: expected an int, found {seed!r}")
        self.envs = [env_fn() for _ in range(int(n_copies))]
        if len({id(e) for e in self.envs}) != len(self.envs):
            raise ConfigError(
                "env_fn: returned the same env object twice; it must build a new env at every call"
            )
        e0 = self.envs[0]
        possible = list(e0.possible_agents)
        learners = possible if agents is None else list(agents)
        unknown = [a for a in learners if a not in possible]
        if unknown or not learners or len(set(learners)) != len(learners):
            raise ConfigError(f"agents: expected distinct ids among {possible}, found {agents!r}")
        self.learners = learners
        self.n_copies, self.n_learners = int(n_copies), len(learners)
        self.agent_index = self.n_learners > 1 if agent_index is None else bool(agent_index)

        obs0, act0 = e0.observation_space(learners[0]), e0.action_space(learners[0])
        for a in learners[1:]:
            o, s = e0.observation_space(a), e0.action_space(a)
            if (
                o.shape != obs0.shape
                or o.dtype != obs0.dtype
                or not (np.array_equal(o.low, obs0.low) and np.array_equal(o.high, obs0.high))
            ):
                raise ConfigError(
                    f"agents: parameter sharing needs equal observation spaces, {a!r} has {o} "
                    f"and {learners[0]!r} has {obs0}"
                )
            if s.shape != act0.shape:
                raise ConfigError(
                    f"agents: parameter sharing needs equal action shapes, {a!r} has {s.shape} "
                    f"and {learners[0]!r} has {act0.shape}"
                )
        self._views = [try_game_view(e) for e in self.envs]
        self._others = [
            resolve_others(e, learners, others, v) for e, v in zip(self.envs, self._views)
        ]
        ref = others if isinstance(others, AffineStrategy) else None
        self.action_maps = [
            make_action_map(
                e0.action_space(a), action_scale, self._views[0], possible.index(a), ref
            )
            for a in learners
        ]
        self._act_dtypes = [e0.action_space(a).dtype for a in learners]
        self._obs_dtype = obs0.dtype
        if self.agent_index:
            L = self.n_learners
            low = np.concatenate([np.asarray(obs0.low).reshape(-1), np.zeros(L)]).astype(obs0.dtype)
            high = np.concatenate([np.asarray(obs0.high).reshape(-1), np.ones(L)]).astype(
                obs0.dtype
            )
            obs_space = spaces.Box(low, high, dtype=obs0.dtype)
            self._onehot = np.eye(L, dtype=obs0.dtype)
        else:
            obs_space = obs0
        if self.action_maps[0].normalised:
            act_space = spaces.Box(-1.0, 1.0, act0.shape, np.float32)
        else:
            act_space = act0
        self._base_seed = int(seed)
        super().__init__(self.n_copies * self.n_learners, obs_space, act_space)
        self._copy_seeds: list[int | None] = [self._base_seed + c for c in range(self.n_copies)]
        self._buf_obs = np.zeros((self.num_envs,) + obs_space.shape, dtype=obs_space.dtype)
        self._raw_obs: list[dict] = [{} for _ in range(self.n_copies)]
        self._t = np.zeros(self.n_copies, dtype=int)
        self._active = np.ones(self.num_envs, dtype=bool)
        self._ep_ret = np.zeros(self.num_envs)
        self._ep_len = np.zeros(self.num_envs, dtype=int)
        self._ep_start = np.zeros(self.num_envs)
        self._actions: np.ndarray | None = None

    # --- helpers --------------------------------------------------------------------------------
    def _slot(self, c: int, k: int) -> int:
        return c * self.n_learners + k

    def _slot_obs(self, o, k: int) -> np.ndarray:
        o = np.asarray(o, dtype=self._obs_dtype).reshape(-1)
        return np.concatenate((o, self._onehot[k])) if self.agent_index else o.copy()

    def _reset_copy(self, c: int) -> None:
        seed = self._copy_seeds[c]
        self._copy_seeds[c] = None
        obs, infos = self.envs[c].reset(seed=seed, options=self._options[self._slot(c, 0)] or None)
        self._raw_obs[c] = obs
        self._t[c] = 0
        now = time.perf_counter()
        for k, a in enumerate(self.learners):
            s = self._slot(c, k)
            self._buf_obs[s] = self._slot_obs(obs[a], k)
            self.reset_infos[s] = dict(infos.get(a, {}))
            self._active[s] = True
            self._ep_ret[s], self._ep_len[s], self._ep_start[s] = 0.0, 0, now

    # --- VecEnv API -----------------------------------------------------------------------------
    def reset(self):
        for c in range(self.n_copies):
            self._reset_copy(c)
        self._reset_options()
        return self._buf_obs.copy()

    def seed(self, seed: int | None = None) -> list:
        """Copy c is reset with ``seed + c`` at the next reset; returns the seed of every slot."""
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2**31))
        if not isinstance(seed, (int, np.integer)):
            raise ConfigError(f"seed: expected an int or None, found {seed!r}")
        self._copy_seeds = [int(seed) + c for c in range(self.n_copies)]
        return [self._copy_seeds[s // self.n_learners] for s in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise ConfigError("step_wait: call step_async(actions) first")
        acts = self._actions.reshape((self.num_envs,) + self.action_space.shape)
        self._actions = None
        rews = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for c, env in enumerate(self.envs):
            live = list(env.agents)
            raw = self._raw_obs[c]
            actions = {}
            for k, a in enumerate(self.learners):
                if a in live:
                    actions[a] = (
                        self.action_maps[k]
                        .to_env(acts[self._slot(c, k)])
                        .astype(self._act_dtypes[k])
                    )
            for a in live:
                if a not in actions:
                    actions[a] = self._others[c][a](a, raw[a], int(self._t[c]))
            obs, rewards, terms, truncs, env_infos = env.step(actions)
            self._t[c] += 1
            for k, a in enumerate(self.learners):
                s = self._slot(c, k)
                if not self._active[s]:
                    infos[s] = {"inactive": True, "TimeLimit.truncated": False}
                    continue
                info = dict(env_infos.get(a, {}))
                term = bool(terms.get(a, False))
                trunc = bool(truncs.get(a, False)) and not term
                if not (term or trunc) and a not in env.agents:
                    term = True
                r = float(rewards.get(a, 0.0))
                rews[s] = r
                self._ep_ret[s] += r
                self._ep_len[s] += 1
                if a in obs:
                    self._buf_obs[s] = self._slot_obs(obs[a], k)
                info["env_action"] = actions.get(a)
                info["TimeLimit.truncated"] = bool(trunc and not term)
                if term or trunc:
                    dones[s] = True
                    self._active[s] = False
                    info["terminal_observation"] = self._buf_obs[s].copy()
                    info["episode"] = {
                        "r": float(self._ep_ret[s]),
                        "l": int(self._ep_len[s]),
                        "t": round(float(time.perf_counter() - self._ep_start[s]), 6),
                    }
                infos[s] = info
            self._raw_obs[c] = obs
            if not env.agents:
                for k in range(self.n_learners):  # idle slots close their filler episode here
                    s = self._slot(c, k)
                    if not dones[s] and not self._active[s]:
                        dones[s] = True
                        infos[s]["terminal_observation"] = self._buf_obs[s].copy()
                self._reset_copy(c)
        return self._buf_obs.copy(), rews, dones, infos

    def close(self) -> None:
        for e in self.envs:
            e.close()

    def _copies(self, indices) -> list[int]:
        """Distinct copies of the given slot indices, in order."""
        out = []
        for s in self._get_indices(indices):
            c = s // self.n_learners
            if c not in out:
                out.append(c)
        return out

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [
            getattr(self.envs[s // self.n_learners], attr_name) for s in self._get_indices(indices)
        ]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for c in self._copies(indices):
            setattr(self.envs[c], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        """Calls the method once per distinct copy; the result is repeated for each slot of the copy."""
        res = {
            c: getattr(self.envs[c], method_name)(*method_args, **method_kwargs)
            for c in self._copies(indices)
        }
        return [res[s // self.n_learners] for s in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = [e.render() if self.render_mode == "rgb_array" else None for e in self.envs]
        return [frames[s // self.n_learners] for s in range(self.num_envs)]

    def slot_agent(self, slot: int) -> tuple[int, str]:
        """(copy index, agent id) of a slot."""
        return slot // self.n_learners, self.learners[slot % self.n_learners]
