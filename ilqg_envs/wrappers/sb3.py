"""Bridges from the suite's PettingZoo envs to Gymnasium / stable-baselines3.

* :class:`SingleAgentEnv`: a ``gymnasium.Env`` view of one agent, the others on fixed policies
  (by default the equilibrium strategy of the env's game).
* :class:`MultiAgentVecEnv`: an SB3 ``VecEnv`` whose slots are the agents of ``n_copies`` env
  copies, for parameter-shared training (agent index appended to the observation).

Why our own bridges: SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``
(which also works, see ``docs/clients.md``) has no ``seed`` method, so ``PPO(seed=...)`` fails on
it, and it cannot hold the other players on fixed policies.

Episode ends
------------
The envs end an episode at their game's horizon T with a **termination** (nothing is earned
after x_T and t is observed) and cut it earlier with a **truncation** only for a limit outside
the game (``max_cycles < T``).  The bridges pass both on unchanged: ``SingleAgentEnv.step``
returns the agent's ``terminated``/``truncated``; the VecEnv reports ``done`` with
``info["TimeLimit.truncated"]`` = truncated and not terminated, so SB3 bootstraps
V(terminal_observation) only after an external limit.  An agent removed from ``env.agents``
without either flag is reported as terminated.

Actions
-------
SB3 wants a finite, symmetric, normalised ``Box(-1, 1)``.  The learner's action a is clipped to
[-1, 1] and mapped to the env action u = center + half_range * a: bounded env spaces map onto
their bounds; unbounded components use ``action_scale`` (center 0): a number, an (m,) array,
or ``"auto"`` = 2 max_t (|E u_t| + 3 sd(u_t)) of the agent's input under the equilibrium
strategy of the env's game (exact mean and covariance, env coordinates), which contains the
equilibrium's inputs with room to spare.  ``action_scale=None`` exposes the env's own space
unchanged (then SB3's ``check_env`` rejects infinite bounds).  The applied env action is
``info["env_action"]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ..core.evaluate import propagate
from ..core.game import AffineStrategy
from ..errors import ConfigError
from .policies import GameView, StrategyPolicy, equilibrium_strategy, game_view

__all__ = ["SingleAgentEnv", "MultiAgentVecEnv", "ActionMap", "make_action_map", "resolve_others"]

Policy = Callable[..., Any]


# ----------------------------------------------------------------------------------------------
# shared pieces


@dataclass(frozen=True)
class ActionMap:
    """Normalised actions a in [-1, 1]^m <-> env actions u = center + half_range * a (float64 arrays (m,))."""

    center: np.ndarray
    half_range: np.ndarray
    normalised: bool = True

    def to_env(self, a) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        if not self.normalised:
            return a
        return self.center + self.half_range * np.clip(a, -1.0, 1.0)

    def to_normalised(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        if not self.normalised:
            return u
        return np.clip((u - self.center) / self.half_range, -1.0, 1.0)


def _auto_scale(view: GameView, agent_index: int, strategy: AffineStrategy | None) -> np.ndarray:
    game = view.game
    strategy = equilibrium_strategy(game) if strategy is None else strategy
    prop = propagate(game, strategy)
    s = game.dynamics.input_slices[agent_index]
    K, a = strategy.K_all, strategy.alpha_all
    scale = np.zeros(s.stop - s.start)
    for t in range(game.T):
        du = -K[t] @ prop.mean_states[t] - a[t]
        u = np.asarray(view.inputs_to_env(t, du))[s]
        sd = np.sqrt(np.clip(np.diag(K[t] @ prop.covariances[t] @ K[t].T), 0.0, None))[s]
        scale = np.maximum(scale, np.abs(u) + 3.0 * sd)
    return 2.0 * np.maximum(scale, 1e-6)


def make_action_map(
    space: spaces.Box,
    action_scale="auto",
    view: GameView | None = None,
    agent_index: int = 0,
    strategy: AffineStrategy | None = None,
    name: str = "action_scale",
) -> ActionMap:
    """The :class:`ActionMap` of one agent (see the module docstring)."""
    if not isinstance(space, spaces.Box):
        raise ConfigError(f"action space: expected a gymnasium Box, found {type(space).__name__}")
    m = space.shape[0] if space.shape else 1
    if action_scale is None:
        return ActionMap(np.zeros(m), np.ones(m), normalised=False)
    low = np.asarray(space.low, dtype=np.float64).reshape(m)
    high = np.asarray(space.high, dtype=np.float64).reshape(m)
    bounded = np.isfinite(low) & np.isfinite(high)
    lo, hi = np.where(bounded, low, 0.0), np.where(bounded, high, 0.0)
    center, half = 0.5 * (lo + hi), np.where(bounded, 0.5 * (hi - lo), 1.0)
    if not bounded.all():
        if isinstance(action_scale, str):
            if action_scale != "auto":
                raise ConfigError(
                    f"{name}: expected 'auto', a positive number, an array of {m} or None, "
                    f"found {action_scale!r}"
                )
            if view is None:
                raise ConfigError(
                    f"{name}: 'auto' needs an env over an LQ game for its unbounded actions; "
                    "pass a positive number"
                )
            scale = _auto_scale(view, agent_index, strategy)
        else:
            try:
                scale = np.broadcast_to(np.asarray(action_scale, dtype=np.float64), (m,))
            except (TypeError, ValueError):
                raise ConfigError(
                    f"{name}: expected 'auto', a positive number, an array of {m} or None, "
                    f"found {action_scale!r}"
                ) from None
            if not (np.isfinite(scale).all() and (scale > 0).all()):
                raise ConfigError(
                    f"{name}: expected positive finite values, found {action_scale!r}"
                )
        half = np.where(bounded, half, scale)
    return ActionMap(center, half)


def _try_view(env) -> GameView | None:
    try:
        return game_view(env)
    except ConfigError:
        return None


def resolve_others(env, learners: Sequence[str], others, view: GameView | None) -> dict:
    """{agent: policy(agent, obs, t)} for every agent of ``env`` not in ``learners``.

    ``others``: None (the equilibrium strategy of the env's game), an :class:`AffineStrategy` of
    the env's game, one callable for all, or a dict {agent: callable or AffineStrategy}.
    """
    rest = [a for a in env.possible_agents if a not in learners]
    if not rest:
        return {}

    def strategy_policy(strategy):
        if view is None:
            raise ConfigError(
                f"others: the env ({type(env.unwrapped).__name__}) has no LQ game view; pass "
                "callables policy(agent, obs, t) -> action for the other agents"
            )
        return StrategyPolicy(view, strategy)

    if others is None or isinstance(others, AffineStrategy):
        pol = strategy_policy(others)
        return dict.fromkeys(rest, pol)
    if isinstance(others, Mapping):
        missing = [a for a in rest if a not in others]
        if missing:
            raise ConfigError(
                f"others: expected a policy for every other agent {rest}, missing {missing}"
            )
        out = {}
        for a in rest:
            p = others[a]
            if isinstance(p, AffineStrategy):
                p = strategy_policy(p)
            if not callable(p):
                raise ConfigError(
                    f"others[{a!r}]: expected a callable(agent, obs, t) or an AffineStrategy, "
                    f"found {type(p).__name__}"
                )
            out[a] = p
        return out
    if callable(others):
        return dict.fromkeys(rest, others)
    raise ConfigError(
        f"others: expected None, an AffineStrategy, a callable(agent, obs, t) or a dict of them, "
        f"found {type(others).__name__}"
    )


# ----------------------------------------------------------------------------------------------


class SingleAgentEnv(gymnasium.Env):
    """One agent of a PettingZoo ``ParallelEnv`` as a ``gymnasium.Env``; the others on fixed policies.

    Args:
        parallel_env: a ``ParallelEnv`` of the suite (possibly wrapped); the view takes ownership.
        agent: the learning agent (an id of ``possible_agents`` or its index).
        others: the other agents' policies: None (default: the equilibrium strategy of the env's
            game, :func:`~ilqg_envs.wrappers.policies.equilibrium_strategy`, acting in the game's
            coordinates), an :class:`AffineStrategy` of the env's game, a callable
            ``policy(agent, obs, t) -> action`` (env coordinates) for all of them, or a dict
            {agent: callable or AffineStrategy}.
        action_scale: see the module docstring (default ``"auto"``).

    Spaces: ``observation_space`` is the agent's observation space of the env (same object);
    ``action_space`` is ``Box(-1, 1, (m,), float32)`` (or the env's with ``action_scale=None``).

    ``reset(seed=...)`` seeds the env's generator (all randomness of an episode is the env's);
    rewards are the agent's env rewards; ``info`` is the agent's env info plus ``env_action`` and
    ``t``.  After the agent's episode ends, call ``reset()``.
    """

    def __init__(self, parallel_env, agent, others=None, *, action_scale="auto"):
        if not hasattr(parallel_env, "possible_agents") or not callable(
            getattr(parallel_env, "step", None)
        ):
            raise ConfigError(
                f"parallel_env: expected a PettingZoo ParallelEnv, found {type(parallel_env).__name__}"
            )
        agents = list(parallel_env.possible_agents)
        if isinstance(agent, (int, np.integer)) and not isinstance(agent, bool):
            if not 0 <= agent < len(agents):
                raise ConfigError(
                    f"agent: expected an index in 0..{len(agents) - 1} or an id in {agents}, found {agent}"
                )
            agent = agents[int(agent)]
        if agent not in agents:
            raise ConfigError(f"agent: expected one of {agents}, found {agent!r}")
        self.env = parallel_env
        self.agent = agent
        self.agent_index = agents.index(agent)
        self.view = _try_view(parallel_env)
        ref = others if isinstance(others, AffineStrategy) else None
        if others is None and self.view is not None and len(agents) > 1:
            ref = equilibrium_strategy(
                self.view.game
            )  # solved once: the opponents and the action scale
        self.others = resolve_others(
            parallel_env, [agent], ref if others is None else others, self.view
        )
        self.observation_space = parallel_env.observation_space(agent)
        env_space = parallel_env.action_space(agent)
        self.action_map = make_action_map(env_space, action_scale, self.view, self.agent_index, ref)
        if self.action_map.normalised:
            m = env_space.shape[0]
            self.action_space = spaces.Box(-1.0, 1.0, (m,), np.float32)
        else:
            self.action_space = env_space
        self._env_dtype = env_space.dtype
        self.render_mode = getattr(parallel_env, "render_mode", None)
        self.metadata = {
            "render_modes": list(getattr(parallel_env, "metadata", {}).get("render_modes", [])),
            "render_fps": getattr(parallel_env, "metadata", {}).get("render_fps", 5),
        }
        self._obs: dict = {}
        self._t = 0
        self._live = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        self._obs, self._t, self._live = obs, 0, True
        info = dict(infos.get(self.agent, {}))
        info.setdefault("t", 0)
        return obs[self.agent], info

    def step(self, action):
        if not self._live:
            raise ConfigError(
                "step: the episode is over (or reset() was never called); call reset() first"
            )
        u = self.action_map.to_env(action).astype(self._env_dtype)
        actions = {self.agent: u}
        for a in self.env.agents:
            if a != self.agent:
                actions[a] = self.others[a](a, self._obs[a], self._t)
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self._t += 1
        info = dict(infos.get(self.agent, {}))
        t_new = info.get("t", self._t)
        terminated = bool(terms.get(self.agent, False))
        truncated = bool(truncs.get(self.agent, False)) and not terminated
        if not (terminated or truncated) and self.agent not in self.env.agents:
            terminated = True  # removed without a flag: nothing more to earn
        self._obs = obs
        info["env_action"] = u
        info["t"] = t_new
        if terminated or truncated:
            self._live = False
        return obs[self.agent], float(rewards[self.agent]), terminated, truncated, info

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


# ----------------------------------------------------------------------------------------------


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
        self._views = [_try_view(e) for e in self.envs]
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
