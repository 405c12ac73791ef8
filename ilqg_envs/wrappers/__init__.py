"""Wrappers of the suite's envs: SB3 bridges, perturbations, identified rewards, LQ policies,
the last step's info for vector envs (``make_torchrl`` lives in ``torchrl_env``, loaded on use)."""

from .final_info import FinalStepInfo
from .perturbation import DynamicsPerturbation, IdentifiedReward, SurfaceSwitch
from .policies import GameView, StrategyPolicy, equilibrium_strategy, game_view
from .sb3 import MultiAgentVecEnv, SingleAgentEnv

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
