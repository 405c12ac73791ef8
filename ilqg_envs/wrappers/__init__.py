"""Wrappers of the suite's envs: single-agent views, perturbations, identified rewards, LQ policies,
the last step's info for vector envs.

:class:`MultiAgentVecEnv` (the stable-baselines3 ``VecEnv`` bridge) loads on first use, so that the
other wrappers work without the ``sb3`` extra; ``make_torchrl`` lives in ``torchrl_env`` (torchrl
is imported when it is called).
"""

from .final_info import FinalStepInfo
from .perturbation import DynamicsPerturbation, IdentifiedReward, SurfaceSwitch
from .policies import GameView, StrategyPolicy, equilibrium_strategy, game_view
from .single_agent import SingleAgentEnv


def __getattr__(name):
    if name == "MultiAgentVecEnv":  # needs stable-baselines3: imported only when asked for
        from .sb3 import MultiAgentVecEnv

        return MultiAgentVecEnv
    raise AttributeError(f"module 'ilqg_envs.wrappers' has no attribute {name!r}")


__all__ = [
    "SingleAgentEnv",
    "MultiAgentVecEnv",
    "FinalStepInfo",
    "DynamicsPerturbation",
    "SurfaceSwitch",
    "IdentifiedReward",
    "GameView",
    "game_view",
    "StrategyPolicy",
    "equilibrium_strategy",
]
