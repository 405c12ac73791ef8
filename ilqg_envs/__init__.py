"""ilqg-envs: inverse LQG games, transferability, and a PettingZoo environment suite.

The math core (``ilqg_envs.core``) imports no RL library; environments and baselines sit on top.
"""

from .core.game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints
from .core.nash import NashBatchSolution, NashSolution, solve_nash, solve_nash_batch
from .core.evaluate import expected_costs, nash_gap, propagate, simulate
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

__version__ = "0.1.0"

__all__ = [
    "AffineStrategy", "LinearGaussianDynamics", "LQGame", "QuadraticCosts", "SharedConstraints",
    "NashSolution", "NashBatchSolution", "solve_nash", "solve_nash_batch",
    "expected_costs", "nash_gap", "propagate", "simulate",
    "save_game", "load_game", "save_strategy", "load_strategy",
    "perturb_dynamics", "perturb_costs", "dynamics_epsilon", "costs_epsilon",
    "cost_value_perturbation", "cost_value_perturbation_mc", "transfer_bound",
    "errors", "__version__",
]
