"""The scoring protocol: reproduction on the nominal dynamics and transfer regret on held-out dynamics.

``score(dataset, recovered, held_out=None)`` accepts what a method returns:

* :class:`QuadraticCosts` -- scored through their feedback Nash equilibrium (``solve_nash``);
* a sequence of N reward callables r_i(x_t, u_t, x_{t+1}, t) -- first replaced by their
  least-squares quadratic fit on the dataset's state-action distribution
  (:func:`~ilqg_envs.irl.rewards.fit_quadratic`, R^2 reported in ``Score.fit_r2``);
* an :class:`AffineStrategy` (reward-free) -- the policy itself, kept unchanged on held-out dynamics.

**Reproduction** (nominal dynamics; sigma_hat the recovered policy, sigma* the true equilibrium):
``policy_deviation`` = ||[K_hat, alpha_hat] - [K*, alpha*]||_F / ||[K*, alpha*]||_F;
``mean_state_deviation`` = ||mu_hat - mu*||_F / sqrt(sum_t ||mu*_t||^2 + tr Sigma*_t) (the mean
states' error relative to the true states' root-mean-square; deviation coordinates have mu* ~ 0,
so plain relative errors would be meaningless); ``mean_input_deviation`` the same for inputs.

**Transfer regret** (held-out dynamics D_h, true costs J): regret_i(h) = (J_i(sigma_hat_h) -
J_i(sigma*_h)) / |J_i(sigma*_h)|, where sigma*_h is the true costs' equilibrium on D_h and
sigma_hat_h the recovered costs' equilibrium on D_h (or the kept policy); the total is
sum_i (J_i(sigma_hat_h) - J_i(sigma*_h)) / sum_i |J_i(sigma*_h)|.  The paper's Definition 2 bounds
the same difference of expected costs.  A single player's regret can be negative in a game (the
others' changes can help it), and so can the total; the leaderboard ranks the magnitude
``transfer_error`` = sum_i |J_i(sigma_hat_h) - J_i(sigma*_h)| / sum_i |J_i(sigma*_h)| (the quantity
Definition 2 bounds, per player), through its median over h, ``Score.transfer_regret``.  If the recovered costs
have no equilibrium on D_h (singular stacked system), that system's regret is ``inf``.
``nominal_regret`` is the same total on the nominal dynamics (epsilon = 0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..core.evaluate import expected_costs, propagate
from ..core.game import AffineStrategy, LQGame, QuadraticCosts
from ..core.nash import solve_nash
from ..errors import DatasetError, GameDimensionError, SolverError
from .datasets import Dataset, HeldOut, held_out_dynamics
from .rewards import as_rewards, coverage_of, fit_quadratic

__all__ = ["Score", "score", "recovered_costs"]


@dataclass(frozen=True, eq=False)
class Score:
    """What :func:`score` measures (module docstring).

    Attributes:
        kind: ``"costs"``, ``"rewards"`` or ``"strategy"``.
        policy_deviation, mean_state_deviation, mean_input_deviation: reproduction (floats).
        regret: (H, N) relative per-agent transfer regret; regret_total: (H,) relative summed regret.
        epsilons: (H,) the held-out perturbation sizes.
        transfer_error: (H,) sum_i |J_i(sigma_hat) - J_i(sigma*)| / sum_i |J_i(sigma*)|.
        nominal_regret: summed relative regret on the nominal dynamics (epsilon = 0).
        fit_r2: (N,) R^2 of the quadratic fit (rewards only), else None.
    """

    kind: str
    policy_deviation: float
    mean_state_deviation: float
    mean_input_deviation: float
    regret: np.ndarray
    regret_total: np.ndarray
    epsilons: np.ndarray
    nominal_regret: float
    fit_r2: np.ndarray | None = None

    transfer_error: np.ndarray | None = None

    @property
    def transfer_regret(self) -> float:
        """Median over the held-out systems of sum_i |J_i(sigma_hat) - J_i(sigma*)| / sum_i |J_i(sigma*)|.

        The leaderboard number (signed totals can cancel between players, so it ranks magnitudes).
        """
        return float(np.median(self.transfer_error))

    def as_dict(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, np.ndarray):
                d[k] = v.tolist()
        d["transfer_regret"] = self.transfer_regret
        return d


def _check_costs(costs: QuadraticCosts, ds: Dataset, name: str) -> QuadraticCosts:
    if (
        costs.n_players != ds.n_players
        or costs.n_states != ds.n_states
        or costs.input_dims != ds.input_dims
    ):
        raise GameDimensionError(
            f"{name}: expected costs of {ds.n_players} players, n = {ds.n_states}, inputs "
            f"{ds.input_dims} (the dataset's {ds.scenario!r}), found {costs.n_players} players, "
            f"n = {costs.n_states}, inputs {costs.input_dims}"
        )
    if costs.T is not None and costs.T != ds.T:
        raise GameDimensionError(f"{name}: expected horizon T = {ds.T}, found {costs.T}")
    return costs.with_horizon(ds.T)


def recovered_costs(dataset: Dataset, recovered, name: str = "recovered"):
    """(kind, QuadraticCosts or AffineStrategy, fit R^2 or None) of a method's output, validated."""
    if isinstance(recovered, QuadraticCosts):
        return "costs", _check_costs(recovered, dataset, name), None
    if isinstance(recovered, AffineStrategy):
        recovered.check_compatible(dataset.dynamics, name)
        return "strategy", recovered, None
    rewards = as_rewards(recovered, dataset.n_players, name)
    costs, r2 = fit_quadratic(rewards, coverage_of(dataset), dataset.input_dims)
    return "rewards", costs, r2


def _flat(st: AffineStrategy) -> np.ndarray:
    return np.concatenate([st.K_all.ravel(), st.alpha_all.ravel()])


def _rms(prop, strategy) -> tuple[float, float]:
    mu, S = prop.mean_states, prop.covariances
    u = np.concatenate(prop.mean_inputs, axis=1)
    K = strategy.K_all
    uvar = np.einsum("tmn,tnk,tmk->", K, S[:-1], K)
    return float(np.sqrt(np.sum(mu**2) + np.trace(S, axis1=1, axis2=2).sum())), float(
        np.sqrt(np.sum(u**2) + uvar)
    )


def _policy_on(dyn, costs_or_strategy):
    if isinstance(costs_or_strategy, AffineStrategy):
        return costs_or_strategy
    return solve_nash(LQGame(dyn, costs_or_strategy)).strategy


def score(dataset: Dataset, recovered, held_out: HeldOut | None = None) -> Score:
    """Score a method's output against the dataset's ground truth (module docstring).

    Args:
        dataset: the :class:`Dataset` the method was fitted on.
        recovered: QuadraticCosts, a sequence of N reward callables, or an AffineStrategy.
        held_out: the :class:`HeldOut` dynamics (default ``held_out_dynamics(dataset)``).

    Raises:
        DatasetError: ``held_out`` of another scenario.  GameDimensionError: sizes that do not match
        the dataset, or callables returning the wrong shape.  InvalidGameError: non-finite values.
    """
    if not isinstance(dataset, Dataset):
        raise DatasetError(f"dataset: expected a Dataset, found {type(dataset).__name__}")
    dataset.validate()
    held = held_out_dynamics(dataset) if held_out is None else held_out
    if not isinstance(held, HeldOut):
        raise DatasetError(
            f"held_out: expected a HeldOut (held_out_dynamics), found {type(held).__name__}"
        )
    held.check(dataset)
    kind, rec, r2 = recovered_costs(dataset, recovered)
    game = dataset.true_game()
    truth = dataset.true_strategy
    try:
        hat = _policy_on(dataset.dynamics, rec)
    except SolverError:
        hat = None
    if hat is None:
        pol = ms = mi = nom = float("inf")
    else:
        pt, ph = propagate(game, truth), propagate(game, hat)
        xs, us = _rms(pt, truth)
        pol = float(np.linalg.norm(_flat(hat) - _flat(truth)) / np.linalg.norm(_flat(truth)))
        ms = float(np.linalg.norm(ph.mean_states - pt.mean_states) / xs)
        du = np.concatenate(ph.mean_inputs, axis=1) - np.concatenate(pt.mean_inputs, axis=1)
        mi = float(np.linalg.norm(du) / us) if us > 0 else float(np.linalg.norm(du))
        J_star, J_hat = expected_costs(game, truth), expected_costs(game, hat)
        nom = float(np.sum(J_hat - J_star) / np.sum(np.abs(J_star)))
    H, N = len(held), dataset.n_players
    regret, total, err = np.full((H, N), np.inf), np.full(H, np.inf), np.full(H, np.inf)
    for h, dyn in enumerate(held.dynamics):
        g = LQGame(dyn, dataset.true_costs)
        J_star = expected_costs(g, solve_nash(g).strategy)
        try:
            J_hat = expected_costs(g, _policy_on(dyn, rec))
        except SolverError:
            continue
        regret[h] = (J_hat - J_star) / np.abs(J_star)
        total[h] = np.sum(J_hat - J_star) / np.sum(np.abs(J_star))
        err[h] = np.sum(np.abs(J_hat - J_star)) / np.sum(np.abs(J_star))
    return Score(kind, pol, ms, mi, regret, total, np.asarray(held.epsilons, float), nom, r2, err)
