"""A Gymnasium single-agent view of the suite's PettingZoo envs (no RL library needed).

* :class:`SingleAgentEnv`: a ``gymnasium.Env`` view of one agent, the others on fixed policies
  (by default the equilibrium strategy of the env's game).
* :class:`ActionMap` / :func:`make_action_map`: the normalised ``Box(-1, 1)`` action view shared
  with the SB3 bridge :class:`ilqg_envs.wrappers.sb3.MultiAgentVecEnv`.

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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ..core.evaluate import propagate
from ..core.game import AffineStrategy
from ..errors import ConfigError
from .policies import GameView, StrategyPolicy, equilibrium_strategy, game_view

__all__ = ["SingleAgentEnv", "ActionMap", "make_action_map", "resolve_others", "try_game_view"]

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


def try_game_view(env) -> GameView | None:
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
        self.view = try_game_view(parallel_env)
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
