"""ilqg-envs: inverse LQG games, transferability, and a PettingZoo environment suite.

The math core (``ilqg_envs.core``) imports no RL library; environments and baselines sit on top.
"""

from .core.game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints
from .core.nash import NashBatchSolution, NashSolution, solve_nash, solve_nash_batch
from .core.evaluate import expected_costs, nash_gap, propagate, simulate
from .core.gne import GNESolution, solve_gne
from .core.inverse import Identification, identify, reproduction_errors
from .core.estimate import estimate_strategy, identify_from_demonstrations
from .core.io import load_game, load_strategy, save_game, save_strategy
from .core.transfer import (
    cost_value_perturbation,
    cost_value_perturbation_mc,
    costs_epsilon,
    dynamics_epsilon,
    perturb_costs,
    perturb_dynamics,
    transfer_bound,
)
from . import errors
from .envs.registry import list_envs, make, register_all

register_all()

__version__ = "0.1.0"

__all__ = [
    "AffineStrategy", "LinearGaussianDynamics", "LQGame", "QuadraticCosts", "SharedConstraints",
    "NashSolution", "NashBatchSolution", "solve_nash", "solve_nash_batch", "GNESolution", "solve_gne",
    "Identification", "identify", "reproduction_errors", "estimate_strategy", "identify_from_demonstrations",
    "make", "list_envs",
    "expected_costs", "nash_gap", "propagate", "simulate",
    "save_game", "load_game", "save_strategy", "load_strategy",
    "perturb_dynamics", "perturb_costs", "dynamics_epsilon", "costs_epsilon",
    "cost_value_perturbation", "cost_value_perturbation_mc", "transfer_bound",
    "errors", "__version__",
]
