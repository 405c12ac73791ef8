"""The cost value perturbation of Definition 2 / eq. (16): what the expert loses when every
player follows the Nash policy of the identified costs on perturbed dynamics (A', B').

* :func:`cost_value_perturbation`: exact, from the expected-cost formulas of eq. (2)
  (:func:`ilqg_envs.core.evaluate.expected_costs`); per player (N,) and summed.
* :func:`cost_value_perturbation_mc`: the same estimated from sampled costs (R, N), with standard
  errors, paired (common random numbers) or independent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import GameDimensionError, InsufficientDataError, InvalidGameError
from ..evaluate import expected_costs
from ..game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts
from ..nash import solve_nash
from .checks import check_costs_like, check_unconstrained, spectral_norms

__all__ = [
    "CostValuePerturbation",
    "cost_value_perturbation",
    "MonteCarloPerturbation",
    "cost_value_perturbation_mc",
]


@dataclass(frozen=True, eq=False)
class CostValuePerturbation:
    """Result of :func:`cost_value_perturbation` (Definition 2 on one perturbed dynamics).

    Attributes:
        per_player: (N,) J^i(theta_E, NE(A', B', theta_E)) - J^i(theta_E, NE(A', B', theta_hat)),
            the paper's sign (Definition 2).
        total: their sum, eq. (16).
        expert_costs: (N,) J^i(theta_E, NE(A', B', theta_E)).
        identified_costs: (N,) J^i(theta_E, NE(A', B', theta_hat)): the expert's cost when every
            player follows the Nash policy of the identified costs.
        expert_strategy, identified_strategy: the two equilibria on (A', B').
        policy_gap_K: max_t ||K_t^E - K_t^id||_2 of the stacked gains (Proposition 2's left side).
        policy_gap_alpha: max_t ||alpha_t^E - alpha_t^id||_2 of the stacked offsets.

    Sign: for one player the expert's policy is optimal for theta_E, so ``per_player <= 0`` (and
    it is second order in the policy error).  In a game a Nash policy minimises nothing jointly:
    each player's difference is first order in the policy error and either sign is possible, so
    the printed quantity is not single-signed; use ``abs_per_player`` / ``abs_total`` /
    ``sum_abs`` for magnitudes.
    """

    per_player: np.ndarray
    total: float
    expert_costs: np.ndarray
    identified_costs: np.ndarray
    expert_strategy: AffineStrategy
    identified_strategy: AffineStrategy
    policy_gap_K: float
    policy_gap_alpha: float

    @property
    def abs_per_player(self) -> np.ndarray:
        return np.abs(self.per_player)

    @property
    def abs_total(self) -> float:
        """|sum_i (J^i_E - J^i_id)|: the magnitude of eq. (16)."""
        return float(abs(self.total))

    @property
    def sum_abs(self) -> float:
        """sum_i |J^i_E - J^i_id| (>= abs_total; no cancellation between players)."""
        return float(np.abs(self.per_player).sum())


def cost_value_perturbation(
    expert_game: LQGame,
    identified_costs: QuadraticCosts,
    perturbed_dynamics: LinearGaussianDynamics | None = None,
) -> CostValuePerturbation:
    """Definition 2 / eq. (16), exact from the expected-cost formulas.

    On the perturbed dynamics (A', B') (with its W, mu0, Sigma0), solve the feedback Nash
    equilibrium of the expert costs theta_E and of the identified costs theta_hat, and evaluate
    both with the expert costs:

        per_player[i] = J^i(theta_E, NE(A', B', theta_E)) - J^i(theta_E, NE(A', B', theta_hat)).

    Args:
        expert_game: the unconstrained expert :class:`LQGame` (its costs are theta_E; its
            dynamics are used when ``perturbed_dynamics`` is None).
        identified_costs: :class:`QuadraticCosts` theta_hat of the same sizes.
        perturbed_dynamics: (A', B'); None means the expert's dynamics.

    Returns:
        :class:`CostValuePerturbation`.

    Raises:
        ConstrainedGameError: the expert game has shared constraints (the paper's Section III
            treats the unconstrained game only).
        GameDimensionError: sizes disagree (the message names the argument).
        SingularSystemError: a Nash equilibrium does not exist on (A', B') (singular Phi_t).
    """
    check_unconstrained(expert_game, "expert_game")
    if not isinstance(identified_costs, QuadraticCosts):
        raise GameDimensionError(
            f"identified_costs: expected QuadraticCosts, found {type(identified_costs).__name__}"
        )
    dyn = expert_game.dynamics if perturbed_dynamics is None else perturbed_dynamics
    if not isinstance(dyn, LinearGaussianDynamics):
        raise GameDimensionError(
            f"perturbed_dynamics: expected LinearGaussianDynamics or None, found {type(dyn).__name__}"
        )
    N, n, dims, T = (
        expert_game.n_players,
        expert_game.n_states,
        expert_game.input_dims,
        expert_game.T,
    )
    check_costs_like(identified_costs, N, n, dims, T, "identified_costs")
    if (
        dyn.n_players != N
        or dyn.n_states != n
        or dyn.input_dims != dims
        or (dyn.T is not None and dyn.T != T)
    ):
        raise GameDimensionError(
            f"perturbed_dynamics: expected T = {T}, n = {n}, input sizes {dims} (as expert_game), found "
            f"T = {dyn.T}, n = {dyn.n_states}, input sizes {dyn.input_dims}"
        )
    g_expert = LQGame(dyn.with_horizon(T), expert_game.costs)
    g_ident = LQGame(g_expert.dynamics, identified_costs.with_horizon(T))
    s_expert = solve_nash(g_expert).strategy
    s_ident = solve_nash(g_ident).strategy
    J_e = expected_costs(g_expert, s_expert)
    J_id = expected_costs(g_expert, s_ident)
    diff = J_e - J_id
    return CostValuePerturbation(
        per_player=diff,
        total=float(diff.sum()),
        expert_costs=J_e,
        identified_costs=J_id,
        expert_strategy=s_expert,
        identified_strategy=s_ident,
        policy_gap_K=float(spectral_norms(s_expert.K_all - s_ident.K_all).max()),
        policy_gap_alpha=float(
            np.linalg.norm(s_expert.alpha_all - s_ident.alpha_all, axis=-1).max()
        ),
    )


@dataclass(frozen=True, eq=False)
class MonteCarloPerturbation:
    """Result of :func:`cost_value_perturbation_mc`: mean differences with their standard errors.

    Attributes:
        per_player, per_player_se: (N,) mean of (expert - identified) per player, and its standard error.
        total, total_se: the same for the per-sample sum over players (eq. (16)).
        n_expert, n_identified: sample counts.  paired: whether the samples were paired.
    """

    per_player: np.ndarray
    per_player_se: np.ndarray
    total: float
    total_se: float
    n_expert: int
    n_identified: int
    paired: bool


def _cost_samples(x, name) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise GameDimensionError(
            f"{name}: expected per-sample costs of shape (R, N) or (R,), found {arr.shape}"
        )
    if arr.shape[0] < 2:
        raise InsufficientDataError(
            f"{name}: expected at least 2 samples for a standard error, found {arr.shape[0]}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidGameError(f"{name}: expected finite costs, found a non-finite entry")
    return arr


def _mean_se(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return x.mean(axis=0), x.std(axis=0, ddof=1) / np.sqrt(x.shape[0])


def cost_value_perturbation_mc(
    expert_samples, identified_samples, paired: bool = False
) -> MonteCarloPerturbation:
    """Monte-Carlo estimate of Definition 2 from sampled realised costs (any world, envs included).

    Args:
        expert_samples: (R_e, N) realised costs of theta_E (or negated rewards), every player on
            the expert's Nash policy of the (perturbed) world; (R_e,) is read as one player.
        identified_samples: (R_id, N) realised costs of theta_E, every player on the identified
            costs' Nash policy in the same world.
        paired: True when sample r of both arrays shares its randomness (same seeds: common
            random numbers); the standard error is then that of the per-sample differences, which
            is much smaller.  Needs R_e == R_id.  False treats the two sets as independent.

    Returns:
        :class:`MonteCarloPerturbation` (mean expert minus mean identified, with standard errors).
    """
    E = _cost_samples(expert_samples, "expert_samples")
    I = _cost_samples(identified_samples, "identified_samples")
    if E.shape[1] != I.shape[1]:
        raise GameDimensionError(
            f"identified_samples: expected {E.shape[1]} players (as expert_samples), found {I.shape[1]}"
        )
    if paired:
        if E.shape[0] != I.shape[0]:
            raise GameDimensionError(
                f"identified_samples: paired=True needs {E.shape[0]} samples (as expert_samples), found {I.shape[0]}"
            )
        m, se = _mean_se(E - I)
        mt, st = _mean_se((E - I).sum(axis=1))
    else:
        (me, se_e), (mi, se_i) = _mean_se(E), _mean_se(I)
        m, se = me - mi, np.sqrt(se_e**2 + se_i**2)
        (mte, ste), (mti, sti) = _mean_se(E.sum(axis=1)), _mean_se(I.sum(axis=1))
        mt, st = mte - mti, np.sqrt(ste**2 + sti**2)
    return MonteCarloPerturbation(m, se, float(mt), float(st), E.shape[0], I.shape[0], bool(paired))
