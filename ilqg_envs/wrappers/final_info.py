"""Keep the info of an episode's last step where vector envs that reset automatically lose it.

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` (and the SB3/Gymnasium vector envs built on it)
resets the env as soon as every agent is done and merges the reset's infos *over* the last
step's: the user sees ``t = 0`` and ``cost = 0.0`` at the last step, and the constrained games'
constraint values that fell due at that step are gone (only ``terminal_observation`` survives).
:class:`FinalStepInfo` copies each agent's info of that step under the key ``"final_info"``, which
no reset info has, so it survives the merge::

    vec = supersuit.pettingzoo_env_to_vec_env_v1(FinalStepInfo(ilqg_envs.make(env_id)))
    ...
    obs, rewards, dones, infos = vec.step(actions)
    for i in np.flatnonzero(dones):
        last = infos[i]["final_info"]  # t = T, the last cost, constraint_values, ...

``"final_info"`` is present at the last step only: do not use this wrapper with clients that build
their specs from the reset info (TorchRL's ``PettingZooWrapper``); they keep the last step's info
anyway.
"""

from __future__ import annotations

from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseParallelWrapper

from ..errors import ConfigError

__all__ = ["FinalStepInfo", "FINAL_INFO_KEY"]

FINAL_INFO_KEY = "final_info"


class FinalStepInfo(BaseParallelWrapper):
    """A ParallelEnv wrapper adding ``info["final_info"]`` (a copy of the agent's info) at the step
    that ends the episode for every agent (module docstring); everything else passes through."""

    def __init__(self, env: ParallelEnv):
        if not isinstance(env, ParallelEnv):
            raise ConfigError(f"env: expected a PettingZoo ParallelEnv, found {type(env).__name__}")
        super().__init__(env)

    def step(self, actions):
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        if all(terminations[a] or truncations[a] for a in terminations):
            infos = {a: {**info, FINAL_INFO_KEY: dict(info)} for a, info in infos.items()}
        return obs, rewards, terminations, truncations, infos
