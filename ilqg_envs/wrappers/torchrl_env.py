"""A TorchRL-native batched env over :func:`~ilqg_envs.envs.batched_worlds.make_batched`.

``make_torchrl(env_id, num_envs, seed=0)`` is a TorchRL ``EnvBase`` with ``batch_size=[B]``
whose B copies step together in numpy (:class:`~ilqg_envs.envs.batched.BatchedLQGameEnv`), so a
TorchRL or BenchMARL learner gets the batched worlds' speed instead of one Python env per copy
behind ``PettingZooWrapper``.  This module imports torch, tensordict and torchrl; nothing else in
the library imports it (``ilqg_envs.make_torchrl`` loads it on first use).

Keys, as ``PettingZooWrapper(env, group_map={"agents": env.possible_agents}, return_state=True)``
lays them out with a leading batch dimension B (N agents, d = observation size, m = input size
of every agent, n = state size):

* ``("agents", "observation")`` (B, N, d): every agent observes the same vector;
* ``("agents", "action")`` (B, N, m), float32, bounded as the single env's action space;
* ``("agents", "reward")`` (B, N, 1); ``("agents", "done" | "terminated" | "truncated")``
  (B, N, 1) bool, and the same three keys at the top level (B, 1);
* ``"state"`` (B, n): the single env's ``state()`` (absolute coordinates in the worlds);
* with ``info=True`` only, ``("agents", "info", key)`` (B, N, ...) for the info keys the batched
  env computes: ``t``, ``cost``, ``state_cost``, ``linear_cost``, ``input_cost``, ``clipped``
  and, for games with shared constraints, ``constraint_values`` (B, N, O),
  ``constraint_complete``, ``constraint_due`` (all float, as ``PettingZooWrapper`` stores infos;
  the scenario envs' extra keys such as ``min_distance`` and ``applied_action`` are not computed
  here).  Off by default: the constraint rows (O = 150 on the constrained intersection) would
  multiply what a rollout or a replay buffer stores several times over.

Episodes: all copies share the clock, so the T-th step terminates every copy at once (a
termination, as in the single env); the step returns the episode's last observation, and the
next ``reset`` (TorchRL's automatic one in collectors and ``rollout``) gives the first
observation of the episode the batched env drew at that step.  Copy b steps like the single env
whose ``np_random`` is ``Generator(PCG64(SeedSequence(seed).spawn(B)[b]))``, episode after
episode (``make_batched``'s layout); ``reset(seed=s)``, or ``set_seed(s)`` and the next reset,
re-seed every copy that way.  A reset of some copies only is refused (:class:`~ilqg_envs.errors.ConfigError`): the
copies share one clock.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ..envs.batched import BatchedLQGameEnv
from ..envs.batched_worlds import make_batched
from ..errors import ConfigError

__all__ = ["TorchRLBatchedEnv", "make_torchrl", "GROUP"]

#: The agents' group name (BenchMARL's and VMAS's convention).
GROUP = "agents"
_COST_KEYS = ("state_cost", "linear_cost", "input_cost")
_CONSTRAINT_KEYS = ("constraint_values", "constraint_complete", "constraint_due")


class TorchRLBatchedEnv(EnvBase):
    """A :class:`~ilqg_envs.envs.batched.BatchedLQGameEnv` as a TorchRL ``EnvBase`` (module docstring).

    Args:
        batched: the batched env (``make_batched(...)``); its ``num_envs`` is the batch size.
        dtype: torch dtype of observations, state, rewards and infos (float32 or float64).
        device: torch device of the tensors (default CPU).
        info: whether to output the ``("agents", "info", ...)`` keys (module docstring).
    """

    def __init__(
        self, batched: BatchedLQGameEnv, *, dtype=torch.float32, device="cpu", info: bool = False
    ):
        if not isinstance(batched, BatchedLQGameEnv):
            raise ConfigError(
                f"batched: expected a BatchedLQGameEnv (make_batched), found {type(batched).__name__}"
            )
        if dtype not in (torch.float32, torch.float64):
            raise ConfigError(f"dtype: expected torch.float32 or torch.float64, found {dtype!r}")
        dims = set(batched.game.input_dims)
        if len(dims) != 1:
            raise ConfigError(
                f"batched: expected every agent to have the same input size (one TorchRL group), "
                f"found {list(batched.game.input_dims)}"
            )
        super().__init__(device=device, batch_size=torch.Size([batched.num_envs]))
        self.batched = batched
        self.float_dtype = dtype
        self.n_agents = batched.n_agents
        self.group_map = {GROUP: list(batched.possible_agents)}
        self._m = dims.pop()
        self._constrained = batched.game.is_constrained
        self.info = bool(info)
        self._pending = None  # the first observation of an episode the batched env has drawn
        self._next_seed = None  # set_seed's seed, applied at the next reset
        self._np_dtype = np.float32 if dtype == torch.float32 else np.float64
        self._on_cpu = self.device is None or self.device.type == "cpu"
        self._make_specs()
        self._info_specs = list(self.observation_spec[GROUP, "info"].items()) if self.info else []

    # --- specs -------------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        B, N, m, dev, fdt = (
            self.batched.num_envs,
            self.n_agents,
            self._m,
            self.device,
            self.float_dtype,
        )
        per_agent = (B, N)
        low, high = self.batched.action_bounds
        if np.isfinite(np.r_[low, high]).any():
            action = Bounded(
                low=torch.as_tensor(low.reshape(N, m), dtype=torch.float32).expand(B, N, m),
                high=torch.as_tensor(high.reshape(N, m), dtype=torch.float32).expand(B, N, m),
                shape=(B, N, m),
                dtype=torch.float32,
                device=dev,
            )
        else:
            action = Unbounded(shape=(B, N, m), dtype=torch.float32, device=dev)
        olow, ohigh = self.batched.observation_bounds
        d = olow.shape[0]
        observation = Bounded(
            low=torch.as_tensor(olow, dtype=fdt).expand(B, N, d),
            high=torch.as_tensor(ohigh, dtype=fdt).expand(B, N, d),
            shape=(B, N, d),
            dtype=fdt,
            device=dev,
        )
        info_keys = ("t", "cost", *_COST_KEYS, "clipped")
        info = {k: Unbounded(shape=per_agent, dtype=fdt, device=dev) for k in info_keys}
        if self._constrained:
            O = self.batched.game.constraints.n_constraints
            info.update(
                {k: Unbounded(shape=(B, N, O), dtype=fdt, device=dev) for k in _CONSTRAINT_KEYS}
            )
        n = self.batched.game.n_states
        group = {"observation": observation}
        if self.info:
            group["info"] = Composite(info, shape=per_agent)
        self.observation_spec = Composite(
            {
                GROUP: Composite(group, shape=per_agent),
                "state": Unbounded(shape=(B, n), dtype=fdt, device=dev),
            },
            shape=(B,),
        )
        self.action_spec = Composite(
            {GROUP: Composite({"action": action}, shape=per_agent)}, shape=(B,)
        )
        self.reward_spec = Composite(
            {
                GROUP: Composite(
                    {"reward": Unbounded(shape=(B, N, 1), dtype=fdt, device=dev)},
                    shape=per_agent,
                )
            },
            shape=(B,),
        )

        def flags(shape):
            return {
                k: Categorical(2, shape=shape, dtype=torch.bool, device=dev)
                for k in ("done", "terminated", "truncated")
            }

        self.done_spec = Composite(
            {**flags((B, 1)), GROUP: Composite(flags((B, N, 1)), shape=per_agent)}, shape=(B,)
        )

    # --- conversion --------------------------------------------------------------------------------
    # Arrays are shaped and cast in numpy and handed to torch without a copy: torch's own
    # broadcasting copies run multi-threaded, which is slower than numpy's on a busy CPU.
    def _tensor(self, array: np.ndarray, dtype=None) -> torch.Tensor:
        t = torch.from_numpy(np.ascontiguousarray(array, dtype=dtype or self._np_dtype))
        return t if self._on_cpu else t.to(self.device)

    def _per_agent(self, array: np.ndarray) -> torch.Tensor:
        """(B, d) shared by every agent -> (B, N, d)."""
        B, d = array.shape
        return self._tensor(np.broadcast_to(array[:, None, :], (B, self.n_agents, d)))

    def _infos(self, info) -> TensorDict:
        """The ("agents", "info") entries of a step's ``info`` (None: at reset, all zero)."""
        B, N = self.batch_size[0], self.n_agents
        if info is None:  # t = 0, nothing paid, nothing due
            values = {k: np.zeros(spec.shape, self._np_dtype) for k, spec in self._info_specs}
        else:
            values = {
                "t": np.full((B, N), info["t"], self._np_dtype),
                "cost": info["state_cost"] + info["linear_cost"] + info["input_cost"],
                "clipped": info["clipped"],
                **{k: info[k] for k in _COST_KEYS},
            }
            if self._constrained:  # (B, O) values and (O,) masks, the same for every agent
                for k in _CONSTRAINT_KEYS:
                    v = np.asarray(info[k])
                    values[k] = np.broadcast_to(v[..., None, :], (B, N, v.shape[-1]))
        return TensorDict(
            {k: self._tensor(v) for k, v in values.items()}, batch_size=(B, N), device=self.device
        )

    def _output(self, obs, state, info, done: bool) -> TensorDict:
        B, N = self.batch_size[0], self.n_agents
        group = {"observation": self._per_agent(obs)}
        if self.info:
            group["info"] = self._infos(info)
        flag = np.full((B, 1), done)
        agent_flag = np.full((B, N, 1), done)
        group.update(
            done=self._tensor(agent_flag, bool),
            terminated=self._tensor(agent_flag, bool),
            truncated=self._tensor(np.zeros((B, N, 1), bool), bool),
        )
        return TensorDict(
            {
                GROUP: TensorDict(group, batch_size=(B, N), device=self.device),
                "state": self._tensor(state),
                "done": self._tensor(flag, bool),
                "terminated": self._tensor(flag, bool),
                "truncated": self._tensor(np.zeros((B, 1), bool), bool),
            },
            batch_size=(B,),
            device=self.device,
        )

    # --- EnvBase -----------------------------------------------------------------------------------
    def _reset(self, tensordict=None, seed=None, **kwargs) -> TensorDict:
        if tensordict is not None:
            for key in ("_reset", (GROUP, "_reset")):
                mask = tensordict.get(key, None)
                if mask is not None and not bool(mask.all()):
                    raise ConfigError(
                        f"{key}: expected a reset of every copy (the copies share one clock), "
                        f"found {int(mask.reshape(self.batched.num_envs, -1).all(-1).sum())} of "
                        f"{self.batched.num_envs}"
                    )
        if seed is None:
            seed, self._next_seed = self._next_seed, None
        if seed is not None or self._pending is None:
            obs, _ = self.batched.reset(seed=seed)
        else:  # the episode the batched env drew when the previous one ended
            obs = self._pending
        self._pending = None
        return self._output(obs, self.batched.states, None, False)

    def _step(self, tensordict) -> TensorDict:
        action = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        obs, rewards, terminated, _, info = self.batched.step(np.swapaxes(action, 0, 1))
        done = bool(terminated[0])  # one clock: every copy ends together
        if done:
            self._pending = obs
            obs, state = info["final_observation"], info["final_state"]
        else:
            state = self.batched.states
        out = self._output(obs, state, info, done)
        out.set((GROUP, "reward"), self._tensor(rewards[..., None]))
        return out

    def _set_seed(self, seed) -> None:
        """The next reset re-seeds every copy with ``seed`` (as ``reset(seed=seed)``)."""
        self._next_seed = seed


def make_torchrl(
    env_id: str,
    num_envs: int,
    seed=0,
    *,
    dtype=None,
    device="cpu",
    info: bool = False,
    **kwargs,
):
    """The TorchRL-native batched version of a registered env (module docstring).

    Args:
        env_id: a registered id with a batched version (every env but
            ``ilqg/IntersectionHighway-v0``).
        num_envs: B >= 1, the ``batch_size`` of the returned env.
        seed: int or ``numpy.random.SeedSequence`` of the copies' generators (``make_batched``).
        dtype: torch dtype of observations, state, rewards and infos; default float32 (as
            ``PettingZooWrapper``); float64 keeps the batched env's own precision.
        device: torch device of the tensors.
        info: also output the infos the batched env computes (module docstring).
        **kwargs: options of ``make_batched`` and of the single env (``observation``,
            ``reward_scale``, bounds, scenario options ...).

    Returns:
        :class:`TorchRLBatchedEnv`.

    Raises:
        ConfigError: unknown or unbatchable id, bad options.
    """
    batched = make_batched(env_id, num_envs, seed, **kwargs)
    return TorchRLBatchedEnv(
        batched, dtype=torch.float32 if dtype is None else dtype, device=device, info=info
    )
