"""ilqg-envs: inverse LQG games, transferability, and a PettingZoo environment suite.

The math core (``ilqg_envs.core``) imports no RL library; environments and baselines sit on top.
"""

from . import errors
from .core.best_response import nash_gap
from .core.estimate import estimate_strategy, identify_from_demonstrations
from .core.evaluate import expected_costs, propagate, simulate
from .core.game import (
    AffineStrategy,
    LinearGaussianDynamics,
    LQGame,
    QuadraticCosts,
    SharedConstraints,
)
from .core.gne import GNESolution, solve_gne
from .core.inverse import Identification, identify, reproduction_errors
from .core.io import load_game, load_strategy, save_game, save_strategy
from .core.nash import NashBatchSolution, NashSolution, solve_nash, solve_nash_batch
from .core.transfer import (
    cost_value_perturbation,
    cost_value_perturbation_mc,
    costs_epsilon,
    dynamics_epsilon,
    perturb_costs,
    perturb_dynamics,
    transfer_bound,
)

# The environments and wrappers (PettingZoo, Gymnasium, SB3, torch) load on first use, so that
# importing the math core stays free of RL libraries.  ``import ilqg_envs.envs`` (or any of these
# names) registers the envs with PettingZoo's registry.
_LAZY = {
    "make": "ilqg_envs.envs.registry",
    "list_envs": "ilqg_envs.envs.registry",
    "DynamicsPerturbation": "ilqg_envs.wrappers",
    "SurfaceSwitch": "ilqg_envs.wrappers",
    "IdentifiedReward": "ilqg_envs.wrappers",
    "SingleAgentEnv": "ilqg_envs.wrappers",
    "MultiAgentVecEnv": "ilqg_envs.wrappers",
    "make_batched": "ilqg_envs.envs.batched_worlds",
    "make_torchrl": "ilqg_envs.wrappers.torchrl_env",  # imports torch, tensordict and torchrl
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        importlib.import_module("ilqg_envs.envs")  # registers the envs
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ilqg_envs' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = [
    "AffineStrategy",
    "LinearGaussianDynamics",
    "LQGame",
    "QuadraticCosts",
    "SharedConstraints",
    "NashSolution",
    "NashBatchSolution",
    "solve_nash",
    "solve_nash_batch",
    "GNESolution",
    "solve_gne",
    "Identification",
    "identify",
    "reproduction_errors",
    "estimate_strategy",
    "identify_from_demonstrations",
    "make",
    "list_envs",
    "DynamicsPerturbation",
    "SurfaceSwitch",
    "IdentifiedReward",
    "SingleAgentEnv",
    "MultiAgentVecEnv",
    "expected_costs",
    "nash_gap",
    "propagate",
    "simulate",
    "save_game",
    "load_game",
    "save_strategy",
    "load_strategy",
    "perturb_dynamics",
    "perturb_costs",
    "dynamics_epsilon",
    "costs_epsilon",
    "cost_value_perturbation",
    "cost_value_perturbation_mc",
    "transfer_bound",
    "errors",
    "__version__",
]
__all__ += ["make_batched", "make_torchrl"]
