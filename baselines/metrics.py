"""Metrics every baseline reports: per-agent return (mean, standard error), the gap to the Nash
equilibrium's return, and for linear games the exact Nash gap of the behaviour fitted as an
affine policy.

Policies are evaluated by running the env itself (:func:`run_episodes`): episode e is reset with
the e-th child of ``numpy.random.SeedSequence(seed)`` (:func:`episode_seeds`), so different seeds
share no episodes, and two policies evaluated with the same seed see the same initial states and the
same process noise (the envs draw an episode's noise at reset, independently of the actions):
common random numbers, which make return *differences* much more precise than either return.

A policy is ``policy(agent, obs, t) -> action`` (env coordinates; ``ilqg_envs.wrappers`` makes
them from strategies and :mod:`baselines.sb3_agents` from trained models), or a dict
{agent: policy}.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from ilqg_envs.core.best_response import nash_gap
from ilqg_envs.core.estimate import estimate_strategy
from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.game import AffineStrategy
from ilqg_envs.errors import (
    ConfigError,
    GameDimensionError,
    InfeasibleConstraintsError,
    InsufficientDataError,
    SolverError,
)
from ilqg_envs.wrappers.policies import GameView, StrategyPolicy, equilibrium_strategy, game_view

__all__ = [
    "Episodes",
    "episode_seeds",
    "run_episodes",
    "mean_se",
    "fit_affine_strategy",
    "affine_residuals",
    "AffineFit",
    "BaselineReport",
    "evaluate_policy",
    "nash_reference",
    "NashReference",
    "is_linear_env",
]


def mean_se(x: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error (sample std with ddof=1 over sqrt(count)) along ``axis``."""
    x = np.asarray(x, dtype=np.float64)
    k = x.shape[axis]
    if k < 2:
        raise InsufficientDataError(
            f"x: expected at least 2 samples along axis {axis} for a standard error, found {k}"
        )
    return x.mean(axis=axis), x.std(axis=axis, ddof=1) / np.sqrt(k)


@dataclass(frozen=True, eq=False)
class Episodes:
    """Rollouts of a policy profile in an env.

    Attributes:
        agents: the env's agents (column order of ``returns``).
        returns: (E, N) undiscounted episode returns (sums of the env's rewards).
        states: (E, T+1, n_env) env states x_0..x_T (``env.trajectory()``), float64.
        inputs: (E, T, M) applied env inputs (after clipping), float64.
        seeds: (E,) reset seeds (uint64, :func:`episode_seeds`).
        infos: the last step's infos of every episode (a list of dicts).
    """

    agents: tuple
    returns: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    seeds: np.ndarray
    infos: list = field(repr=False)

    def game_data(self, view: GameView) -> tuple[np.ndarray, np.ndarray]:
        """(game states (E, T+1, n), game inputs (E, T, M)) in the game's coordinates of ``view``."""
        E, T1 = self.states.shape[:2]
        xs = np.stack(
            [[view.state_to_game(t, self.states[e, t]) for t in range(T1)] for e in range(E)]
        )
        us = np.stack(
            [[view.inputs_to_game(t, self.inputs[e, t]) for t in range(T1 - 1)] for e in range(E)]
        )
        return xs, us


def _policies(policy, agents) -> dict:
    if isinstance(policy, Mapping):
        missing = [a for a in agents if a not in policy]
        if missing:
            raise ConfigError(
                f"policy: expected a policy for every agent {list(agents)}, missing {missing}"
            )
        out = dict(policy)
    elif callable(policy):
        out = dict.fromkeys(agents, policy)
    else:
        raise ConfigError(
            f"policy: expected a callable(agent, obs, t) or a dict of them, found {type(policy).__name__}"
        )
    for a in agents:
        if not callable(out[a]):
            raise ConfigError(
                f"policy[{a!r}]: expected a callable(agent, obs, t), found {type(out[a]).__name__}"
            )
    return out


def episode_seeds(seed: int, n_episodes: int) -> np.ndarray:
    """(n_episodes,) uint64 reset seeds: episode e gets the first word of the e-th child of
    ``SeedSequence(seed).spawn(...)``.  Independent streams for different ``seed`` (``seed`` 0 and 5
    share no episode, unlike ``seed + e``), and the first k seeds do not depend on ``n_episodes``."""
    children = np.random.SeedSequence(int(seed)).spawn(int(n_episodes))
    return np.array([c.generate_state(1, np.uint64)[0] for c in children], dtype=np.uint64)


def run_episodes(
    env, policy, n_episodes: int, seed: int = 0, progress: Callable | None = None
) -> Episodes:
    """Run ``n_episodes`` episodes of ``policy`` in ``env`` (a ParallelEnv of the suite).

    Episode e is reset with ``episode_seeds(seed, n_episodes)[e]``.  The env must offer
    ``trajectory()`` (every env of the suite does) and end all its agents together.
    """
    if not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ConfigError(f"n_episodes: expected an integer >= 1, found {n_episodes!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed: expected an integer >= 0, found {seed!r}")
    seeds = episode_seeds(seed, n_episodes)
    agents = tuple(env.possible_agents)
    pols = _policies(policy, agents)
    base = env.unwrapped
    returns = np.zeros((n_episodes, len(agents)))
    states, inputs, infos = [], [], []
    for e in range(int(n_episodes)):
        obs, _ = env.reset(seed=int(seeds[e]))
        t = 0
        last = {}
        while env.agents:
            actions = {a: pols[a](a, obs[a], t) for a in env.agents}
            obs, rew, term, trunc, last = env.step(actions)
            for k, a in enumerate(agents):
                returns[e, k] += float(rew.get(a, 0.0))
            t += 1
        x, u = base.trajectory()
        states.append(x)
        inputs.append(u)
        infos.append(last)
        if progress is not None:
            progress(1)
    lens = {x.shape[0] for x in states}
    if len(lens) != 1:
        raise GameDimensionError(
            f"env: episodes of different lengths {sorted(lens)}; Episodes needs equal lengths"
        )
    return Episodes(agents, returns, np.stack(states), np.stack(inputs), seeds, infos)


# ----------------------------------------------------------------------------------------------
# affine fit


@dataclass(frozen=True, eq=False)
class AffineFit:
    """Least-squares affine policy fitted to behaviour, u_t = -K_t x_t - alpha_t per t.

    Attributes:
        strategy: the fitted :class:`AffineStrategy` (game coordinates).
        relative_residual: (T,) ||U_t - fit||_F / ||U_t - mean U_t||_F (0: the behaviour is affine;
            1: the fit explains nothing beyond the mean).
    """

    strategy: AffineStrategy
    relative_residual: np.ndarray


def affine_residuals(
    states: np.ndarray, inputs: np.ndarray, strategy: AffineStrategy
) -> np.ndarray:
    """(T,) ||U_t - (-K_t X_t - alpha_t)||_F / ||U_t - mean U_t||_F over the episodes (0 where U_t is constant)."""
    X = np.asarray(states, dtype=np.float64)
    U = np.asarray(inputs, dtype=np.float64)
    pred = -np.einsum("tmn,etn->etm", strategy.K_all, X[:, :-1]) - strategy.alpha_all
    num = np.linalg.norm(U - pred, axis=(0, 2))
    spread = np.linalg.norm(U - U.mean(axis=0), axis=(0, 2))
    return np.divide(num, spread, out=np.zeros_like(num), where=spread > 0)


def fit_affine_strategy(states: np.ndarray, inputs: np.ndarray, input_dims) -> AffineFit:
    """Fit u_t = -K_t x_t - alpha_t by least squares at every t
    (:func:`ilqg_envs.core.estimate.estimate_strategy`) and report how affine the behaviour is.

    Args:
        states: (E, T+1, n) game states of E episodes.
        inputs: (E, T, M) the stacked inputs of all players.
        input_dims: the players' input sizes (sum M).

    Raises:
        InsufficientDataError: fewer than n + 2 episodes (n + 1 unknowns per input at each t,
            and one residual degree of freedom for the reported residual), or states that do not
            spread (named by ``estimate_strategy``).
    """
    X = np.asarray(states, dtype=np.float64)
    U = np.asarray(inputs, dtype=np.float64)
    if X.ndim != 3 or U.ndim != 3 or U.shape[:2] != (X.shape[0], X.shape[1] - 1):
        raise GameDimensionError(
            f"states, inputs: expected (E, T+1, n) and (E, T, M), found {X.shape} and {U.shape}"
        )
    dims = tuple(int(m) for m in input_dims)
    if sum(dims) != U.shape[2]:
        raise GameDimensionError(
            f"input_dims: expected sizes summing to M = {U.shape[2]}, found {dims}"
        )
    E, _, n = X.shape
    if E < n + 2:
        raise InsufficientDataError(
            f"states: expected at least n + 2 = {n + 2} episodes for the affine fit, found {E}"
        )
    offs = np.concatenate([[0], np.cumsum(dims)])
    strategy = estimate_strategy(X, [U[..., offs[i] : offs[i + 1]] for i in range(len(dims))])
    return AffineFit(strategy, affine_residuals(X, U, strategy))


# ----------------------------------------------------------------------------------------------


def is_linear_env(env) -> bool:
    """True when the env steps its game's linear dynamics in the game's coordinates (exact formulas apply).

    The env's own declaration, ``env.unwrapped.is_linear_game`` (False when it does not declare).
    """
    return getattr(getattr(env, "unwrapped", env), "is_linear_game", False) is True


@dataclass(frozen=True)
class NashReference:
    """The equilibrium's per-agent return: ``exact`` (minus the expected costs; linear envs) or Monte Carlo."""

    mean: np.ndarray
    se: np.ndarray
    exact: bool


def nash_reference(
    env, n_episodes: int = 200, seed: int = 0, strategy: AffineStrategy | None = None
) -> NashReference:
    """Return of the equilibrium strategy of the env's game (or of ``strategy``) in ``env``.

    Linear envs: exactly -expected_costs(game, strategy) (se = 0; the env's rewards are the
    game's stage costs).  Other envs: Monte Carlo with ``n_episodes`` episodes from ``seed``.
    """
    view = game_view(env)
    strategy = equilibrium_strategy(view.game) if strategy is None else strategy
    if is_linear_env(env):
        ec = -expected_costs(view.game, strategy)
        return NashReference(ec, np.zeros_like(ec), True)
    ep = run_episodes(env, StrategyPolicy(view, strategy), n_episodes, seed)
    m, s = mean_se(ep.returns)
    return NashReference(m, s, False)


@dataclass(frozen=True, eq=False)
class BaselineReport:
    """What a baseline reports, per agent (arrays of length N in ``agents`` order).

    Attributes:
        name: the baseline's name.  agents: the env's agents.
        return_mean, return_se: episode return mean and standard error.
        nash_return, nash_return_se: the equilibrium's return (se 0 when exact).
        gap_to_nash: return_mean - nash_return (negative: worse than the equilibrium).
        gap_se: standard error of the gap (paired over common seeds when the reference is a
            Monte Carlo estimate on the same seeds, else return_se).
        nash_gap: (N,) exact Nash gap of the fitted affine policy in the game (linear envs only),
            else None.  fit_relative_residual: mean over t of the fit's relative residual.
        n_episodes, seed: the evaluation's size and seeds.
    """

    name: str
    agents: tuple
    return_mean: np.ndarray
    return_se: np.ndarray
    nash_return: np.ndarray
    nash_return_se: np.ndarray
    gap_to_nash: np.ndarray
    gap_se: np.ndarray
    nash_gap: np.ndarray | None
    fit_relative_residual: float | None
    n_episodes: int
    seed: int
    extra: dict = field(default_factory=dict)

    def rows(self) -> list[dict]:
        """One flat dict per agent (for CSV)."""
        out = []
        for i, a in enumerate(self.agents):
            out.append(
                {
                    "baseline": self.name,
                    "agent": a,
                    "return_mean": float(self.return_mean[i]),
                    "return_se": float(self.return_se[i]),
                    "nash_return": float(self.nash_return[i]),
                    "nash_return_se": float(self.nash_return_se[i]),
                    "gap_to_nash": float(self.gap_to_nash[i]),
                    "gap_se": float(self.gap_se[i]),
                    "nash_gap": None if self.nash_gap is None else float(self.nash_gap[i]),
                    "fit_relative_residual": self.fit_relative_residual,
                    "n_episodes": self.n_episodes,
                    "seed": self.seed,
                    **self.extra,
                }
            )
        return out

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate_policy(
    env,
    policy,
    name: str = "policy",
    n_episodes: int = 100,
    seed: int = 0,
    fit_affine: bool = True,
    reference: NashReference | None = None,
) -> BaselineReport:
    """Evaluate a policy profile in ``env``: returns, gap to the equilibrium, and the exact Nash gap
    of its affine fit (linear envs, at least n + 2 episodes).

    The equilibrium reference is exact for linear envs; otherwise it is run on the same seeds and
    the gap's standard error is the paired one.
    """
    ep = run_episodes(env, policy, n_episodes, seed)
    m, s = mean_se(ep.returns)
    view = game_view(env)
    linear = is_linear_env(env)
    if reference is None and not linear:
        nash_ep = run_episodes(env, StrategyPolicy(view), n_episodes, seed)
        nm, ns = mean_se(nash_ep.returns)
        reference = NashReference(nm, ns, False)
        _, gap_se = mean_se(ep.returns - nash_ep.returns)
    else:
        reference = nash_reference(env) if reference is None else reference
        gap_se = np.sqrt(s**2 + reference.se**2)
    gap = m - reference.mean
    ng, fit_res, extra = None, None, {}
    n = view.game.n_states
    if fit_affine and ep.states.shape[0] >= n + 2:
        xs, us = ep.game_data(view)
        fit = fit_affine_strategy(xs, us, view.game.input_dims)
        fit_res = float(fit.relative_residual.mean())
        if linear:
            try:
                ng = nash_gap(view.game, fit.strategy)
                own = np.abs(expected_costs(view.game, fit.strategy))
                if np.any(
                    ng < -1e-6 * np.maximum(1.0, own)
                ):  # a best response cannot cost more than the policy
                    extra["nash_gap_error"] = (
                        f"negative Nash gap {ng.tolist()}: the best-response solve failed"
                    )
                    ng = None
            except (SolverError, InfeasibleConstraintsError) as e:
                # constrained games: a fitted profile slightly off the GNE can leave a player no feasible
                # best response (both of its constraints active), or end the QP inaccurate: report, not guess
                extra["nash_gap_error"] = f"{type(e).__name__}: {e}"
    return BaselineReport(
        name,
        ep.agents,
        m,
        s,
        reference.mean,
        reference.se,
        gap,
        gap_se,
        ng,
        fit_res,
        int(n_episodes),
        int(seed),
        extra,
    )
