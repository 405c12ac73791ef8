"""Transferability (the paper's Section III): perturbations, their size, the cost value perturbation,
and the explicit bound of Theorem 1.  One module per job:

* :mod:`.perturbations`: :func:`perturb_dynamics` / :func:`perturb_costs`, seeded perturbations of
  (A, B) and of theta = (Q, l, R), elementwise uniform in [-epsilon, epsilon] (the paper's choice,
  Section IV.B), Gaussian, or (dynamics only) along a given direction.
* :mod:`.measures`: :func:`dynamics_epsilon`, the size of a dynamics perturbation as eq. (15)
  measures it (max over t and i of the spectral norms ||A'_t - A_t||, ||B'^i_t - B^i_t||), and
  :func:`costs_epsilon`, eq. (13) (max over t and i of the Euclidean norm of
  theta^i_{t+1} = [vec Q^i_{t+1}; l^i_{t+1}; vec R^i_t]).
* :mod:`.cost_value`: :func:`cost_value_perturbation`, Definition 2 / eq. (16), exactly from the
  expected-cost formulas; :func:`cost_value_perturbation_mc` the same from sampled costs.
* :mod:`.bound`: :func:`uniform_norm_bound` (xi of eq. (14)) and :func:`transfer_bound` /
  :func:`transfer_bound_log10` (the appendix "Derivation of the transferability cost bound" with
  every O-constant set to one), in log10 because the bound overflows a float for T >~ 10.
* :mod:`.checks`: the argument checks these share.

Array conventions are those of :mod:`ilqg_envs.core.game` (index k of Q and l weights x_{k+1},
index k of R weights u_k; so theta^i_{k+1} is (``Q[i][k]``, ``l[i][k]``, ``R[i][k]``)).
"""

from .bound import (
    NormBound,
    TransferBound,
    transfer_bound,
    transfer_bound_log10,
    uniform_norm_bound,
)
from .cost_value import (
    CostValuePerturbation,
    MonteCarloPerturbation,
    cost_value_perturbation,
    cost_value_perturbation_mc,
)
from .measures import costs_epsilon, dynamics_epsilon
from .perturbations import (
    COST_KINDS,
    DEFAULT_R_MIN,
    DYNAMICS_KINDS,
    DYNAMICS_PARTS,
    CostPerturbation,
    perturb_costs,
    perturb_dynamics,
)

__all__ = [
    "perturb_dynamics",
    "perturb_costs",
    "CostPerturbation",
    "dynamics_epsilon",
    "costs_epsilon",
    "cost_value_perturbation",
    "CostValuePerturbation",
    "cost_value_perturbation_mc",
    "MonteCarloPerturbation",
    "uniform_norm_bound",
    "NormBound",
    "transfer_bound",
    "transfer_bound_log10",
    "TransferBound",
    "DYNAMICS_KINDS",
    "COST_KINDS",
    "DYNAMICS_PARTS",
    "DEFAULT_R_MIN",
]
