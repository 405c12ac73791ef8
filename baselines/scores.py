"""Scores of a learned joint policy that mean something in a game (issue 12, section 1).

For a joint policy in an env of the suite, per agent and summed over the agents:

* **return** under the env's true reward (minus the game's stage costs of eq. (2)): mean +-
  standard error over ``n_episodes >= 100`` evaluation episodes whose reset seeds are drawn from
  independent children of ``numpy.random.SeedSequence(entropy)`` (not ``seed + e``);
* **relative regret** against the equilibrium, ``(J_agent - J_Nash) / |J_Nash|`` with J the
  expected cost (= minus the return).  0 at the equilibrium, > 0 worse.  In a general-sum game a
  player can do *better* than at the equilibrium (regret < 0) when the others play worse for
  themselves: :attr:`GameScore.notes` says so where it happens;
* **Nash gap of the best affine fit** (linear envs): the learned behaviour, fitted per t by least
  squares as u_t = -K_t x_t - alpha_t (:func:`baselines.metrics.fit_affine_strategy`), and each
  player's exact expected cost minus its exact best-response cost with the others fixed at the
  fit (:func:`ilqg_envs.core.evaluate.nash_gap`, constrained best responses for games with
  shared constraints); with the fit's relative residual (0: the behaviour is affine; 1: the fit
  explains nothing beyond the mean), so a reader knows how much of the policy the gap is about;
* **normalised score** ``(R_agent - R_weak) / (R_Nash - R_weak)``: the equilibrium scores 1 and
  the documented weak reference 0.  The weak reference is the zero *game* input du = 0 for every
  player: for the abstract games (``LinearGaussian``, ``RandomLQGame``) u = 0; for the
  intersection and robot worlds, whose game states and inputs are deviations from a reference
  trajectory, it is "follow the reference inputs open-loop" (u_t = u_bar_t).  Where the weak
  reference beats the equilibrium for an agent (possible in a general-sum game) its normalised
  score is not "higher is better"; the notes say so;
* for the nonlinear worlds, an **empirical best-response gap**
  (:func:`empirical_best_response_gap`): one player's SB3 best response trained for a fixed budget
  against the others' frozen policies, and the return it gains over the learned policy on common
  evaluation seeds.  It is a lower bound on that player's true gap (training may fall short).

References are exact on the linear envs (``expected_costs``: se 0); on the other envs they are
Monte Carlo on the same seeds as the agent (common random numbers: the SE of a difference is the
paired one).  :func:`exact_scores` gives the same quantities without sampling for an affine
strategy of a linear game.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from baselines.metrics import Episodes, fit_affine_strategy, is_linear_env, mean_se, run_episodes
from ilqg_envs.core.best_response import nash_gap
from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.game import AffineStrategy, LQGame
from ilqg_envs.errors import ConfigError, InfeasibleConstraintsError, SolverError
from ilqg_envs.wrappers.policies import StrategyPolicy, equilibrium_strategy, game_view

__all__ = [
    "GameScore",
    "score_policy",
    "exact_scores",
    "episode_seeds",
    "run_seeded_episodes",
    "weak_reference_strategy",
    "relative_regret",
    "normalised_score",
    "fit_nash_gap",
    "empirical_best_response_gap",
    "BestResponseGap",
    "MIN_EPISODES",
]

#: The fewest evaluation episodes :func:`score_policy` accepts (issue 12: >= 100).
MIN_EPISODES = 100


def episode_seeds(entropy: int, n: int) -> np.ndarray:
    """(n,) reset seeds from independent children of ``SeedSequence(entropy)`` (uint32 each)."""
    if not isinstance(entropy, (int, np.integer)) or isinstance(entropy, bool) or entropy < 0:
        raise ConfigError(f"entropy: expected an int >= 0, found {entropy!r}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"n: expected an integer >= 1, found {n!r}")
    return np.array(
        [c.generate_state(1)[0] for c in np.random.SeedSequence(int(entropy)).spawn(int(n))],
        dtype=np.int64,
    )


def run_seeded_episodes(env, policy, seeds) -> Episodes:
    """:func:`baselines.metrics.run_episodes` with the given reset seed for each episode."""
    eps = [run_episodes(env, policy, 1, seed=int(s)) for s in seeds]
    return Episodes(
        eps[0].agents,
        np.concatenate([e.returns for e in eps]),
        np.concatenate([e.states for e in eps]),
        np.concatenate([e.inputs for e in eps]),
        np.asarray(seeds),
        [e.infos[0] for e in eps],
    )


def weak_reference_strategy(game: LQGame) -> AffineStrategy:
    """The weak reference: du = 0 for every player and t (K = 0, alpha = 0 in game coordinates)."""
    T, n = game.T, game.n_states
    return AffineStrategy(
        [np.zeros((T, m, n)) for m in game.input_dims], [np.zeros((T, m)) for m in game.input_dims]
    )


def relative_regret(cost, nash_cost) -> np.ndarray:
    """(J - J_Nash) / |J_Nash| elementwise (nan where J_Nash = 0)."""
    c, cn = np.asarray(cost, dtype=np.float64), np.asarray(nash_cost, dtype=np.float64)
    return np.divide(
        c - cn, np.abs(cn), out=np.full(np.broadcast(c, cn).shape, np.nan), where=cn != 0
    )


def normalised_score(ret, nash_ret, weak_ret) -> np.ndarray:
    """(R - R_weak) / (R_Nash - R_weak) elementwise: 1 at the equilibrium, 0 at the weak reference
    (nan where the two references coincide)."""
    r, rn, rw = (np.asarray(v, dtype=np.float64) for v in (ret, nash_ret, weak_ret))
    den = rn - rw
    return np.divide(r - rw, den, out=np.full(np.broadcast(r, den).shape, np.nan), where=den != 0)


def fit_nash_gap(game: LQGame, states, inputs) -> tuple[np.ndarray | None, float, str]:
    """(exact Nash gap (N,) of the affine fit, mean relative residual of the fit, error message or "").

    ``states`` (E, T+1, n), ``inputs`` (E, T, M) in game coordinates.  The gap is None (and the
    message says why) if the best-response solve fails, e.g. a constrained game where the fitted
    profile leaves a player no feasible best response.
    """
    fit = fit_affine_strategy(states, inputs, game.input_dims)
    resid = float(fit.relative_residual.mean())
    try:
        gap = nash_gap(game, fit.strategy)
    except (SolverError, InfeasibleConstraintsError) as e:
        return None, resid, f"{type(e).__name__}: {e}"
    own = np.abs(expected_costs(game, fit.strategy))
    if np.any(
        gap < -1e-6 * np.maximum(1.0, own)
    ):  # a best response cannot cost more than the policy
        return None, resid, f"negative Nash gap {gap.tolist()}: the best-response solve failed"
    return gap, resid, ""


@dataclass(frozen=True, eq=False)
class GameScore:
    """Scores of one joint policy; arrays (N,) per agent in ``agents`` order, ``*_total`` summed.

    Attributes:
        return_mean, return_se (+ _total): the policy's return (minus its cost), mean and SE.
        nash_return, weak_return (+ _total): the references' returns (exact on linear envs).
        regret, regret_se (+ _total): relative regret (J - J_Nash)/|J_Nash| and its SE (the
            reference taken as exact; on nonlinear envs the paired SE of the difference / |J_Nash|).
        normalised, normalised_se (+ _total): (R - R_weak)/(R_Nash - R_weak) and its SE.
        nash_gap: exact Nash gap of the affine fit (linear envs; None otherwise or on failure);
            nash_gap_relative: nash_gap / |J_Nash|.  fit_residual: the fit's mean relative residual.
        exact_references: whether the references are exact.  n_episodes, entropy: the evaluation.
        notes: human-readable remarks (negative regrets, weak reference beating Nash, gap failures).
    """

    name: str
    agents: tuple
    return_mean: np.ndarray
    return_se: np.ndarray
    return_total: float
    return_total_se: float
    nash_return: np.ndarray
    nash_return_total: float
    weak_return: np.ndarray
    weak_return_total: float
    regret: np.ndarray
    regret_se: np.ndarray
    regret_total: float
    regret_total_se: float
    normalised: np.ndarray
    normalised_se: np.ndarray
    normalised_total: float
    normalised_total_se: float
    nash_gap: np.ndarray | None
    nash_gap_relative: np.ndarray | None
    fit_residual: float | None
    exact_references: bool
    n_episodes: int
    entropy: int
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready dict (arrays as lists)."""
        return {
            k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()
        }

    def rows(self) -> list[dict]:
        """One flat dict per agent plus one for the sum (``agent = "total"``), for CSV."""
        out = []
        for i, a in enumerate(self.agents):
            out.append(
                dict(
                    name=self.name,
                    agent=a,
                    return_mean=float(self.return_mean[i]),
                    return_se=float(self.return_se[i]),
                    nash_return=float(self.nash_return[i]),
                    weak_return=float(self.weak_return[i]),
                    regret=float(self.regret[i]),
                    regret_se=float(self.regret_se[i]),
                    normalised=float(self.normalised[i]),
                    normalised_se=float(self.normalised_se[i]),
                    nash_gap=None if self.nash_gap is None else float(self.nash_gap[i]),
                    nash_gap_relative=None
                    if self.nash_gap_relative is None
                    else float(self.nash_gap_relative[i]),
                    fit_residual=self.fit_residual,
                    n_episodes=self.n_episodes,
                    entropy=self.entropy,
                )
            )
        out.append(
            dict(
                name=self.name,
                agent="total",
                return_mean=self.return_total,
                return_se=self.return_total_se,
                nash_return=self.nash_return_total,
                weak_return=self.weak_return_total,
                regret=self.regret_total,
                regret_se=self.regret_total_se,
                normalised=self.normalised_total,
                normalised_se=self.normalised_total_se,
                nash_gap=None if self.nash_gap is None else float(self.nash_gap.sum()),
                nash_gap_relative=None
                if self.nash_gap is None
                else float(self.nash_gap.sum() / abs(self.nash_return_total)),
                fit_residual=self.fit_residual,
                n_episodes=self.n_episodes,
                entropy=self.entropy,
            )
        )
        return out


def _notes(agents, regret, regret_total, nash_ret, weak_ret) -> list[str]:
    notes = []
    for a, r in zip(list(agents) + ["total"], list(regret) + [regret_total]):
        if r < 0:
            notes.append(
                f"{a}: negative regret {r:.3g}: it does better than at the equilibrium (possible in a "
                "general-sum game when the others play worse for themselves)"
            )
    for a, rn, rw in zip(
        list(agents) + ["total"],
        list(nash_ret) + [nash_ret.sum()],
        list(weak_ret) + [weak_ret.sum()],
    ):
        if rw >= rn:
            notes.append(
                f"{a}: the weak reference (du = 0) returns {rw:.4g} >= the equilibrium's {rn:.4g}, so its "
                "normalised score is not 'higher is better'"
            )
    return notes


def _assemble(
    name,
    agents,
    R,
    R_se,
    R_tot,
    R_tot_se,
    Rn,
    Rw,
    diff_se,
    diff_tot_se,
    gap,
    resid,
    exact,
    E,
    entropy,
    notes,
) -> GameScore:
    Rn_tot, Rw_tot = float(Rn.sum()), float(Rw.sum())
    regret = relative_regret(-R, -Rn)
    regret_tot = float(relative_regret(-R_tot, -Rn_tot))
    den, den_tot = np.abs(Rn - Rw), abs(Rn_tot - Rw_tot)
    with np.errstate(divide="ignore", invalid="ignore"):
        regret_se = diff_se / np.abs(Rn)
        norm_se = diff_se / den
    notes = _notes(agents, regret, regret_tot, Rn, Rw) + notes
    return GameScore(
        name,
        tuple(agents),
        R,
        R_se,
        float(R_tot),
        float(R_tot_se),
        Rn,
        Rn_tot,
        Rw,
        Rw_tot,
        regret,
        regret_se,
        regret_tot,
        float(diff_tot_se / abs(Rn_tot)) if Rn_tot else float("nan"),
        normalised_score(R, Rn, Rw),
        norm_se,
        float(normalised_score(R_tot, Rn_tot, Rw_tot)),
        float(diff_tot_se / den_tot) if den_tot else float("nan"),
        gap,
        None if gap is None else gap / np.abs(Rn),
        resid,
        exact,
        int(E),
        int(entropy),
        notes,
    )


def score_policy(
    env,
    policy,
    name: str = "policy",
    n_episodes: int = MIN_EPISODES,
    entropy: int = 0,
    fit_affine: bool = True,
    strategy: AffineStrategy | None = None,
) -> GameScore:
    """Score a joint policy in ``env`` (a ParallelEnv of the suite with an LQ game view).

    Args:
        policy: ``policy(agent, obs, t) -> action`` or {agent: policy} (env actions).
        n_episodes: evaluation episodes (>= :data:`MIN_EPISODES`), seeds from :func:`episode_seeds`.
        entropy: the SeedSequence entropy of the evaluation seeds.
        fit_affine: compute the Nash gap of the affine fit (linear envs; needs n + 2 episodes).
        strategy: the equilibrium to score against (default: that of the env's game).
    """
    if not isinstance(n_episodes, (int, np.integer)) or n_episodes < MIN_EPISODES:
        raise ConfigError(
            f"n_episodes: expected an integer >= {MIN_EPISODES} (standard errors over enough "
            f"independent episodes), found {n_episodes!r}"
        )
    view = game_view(env)
    game = view.game
    nash = equilibrium_strategy(game) if strategy is None else strategy
    seeds = episode_seeds(entropy, int(n_episodes))
    ep = run_seeded_episodes(env, policy, seeds)
    ret = ep.returns
    R, R_se = mean_se(ret)
    R_tot, R_tot_se = (
        float(R.sum()),
        float(mean_se(ret.sum(axis=1))[1]),
    )  # sum of means = mean of sums
    linear = is_linear_env(env)
    notes: list[str] = []
    if linear:  # exact references: the SE of a difference is the policy's SE
        Rn, Rw = -expected_costs(game, nash), -expected_costs(game, weak_reference_strategy(game))
        diff_se, diff_tot_se = R_se, R_tot_se
    else:  # Monte Carlo references on the same seeds: paired SEs
        ret_n = run_seeded_episodes(env, StrategyPolicy(view, nash), seeds).returns
        ret_w = run_seeded_episodes(
            env, StrategyPolicy(view, weak_reference_strategy(game)), seeds
        ).returns
        Rn, Rw = ret_n.mean(axis=0), ret_w.mean(axis=0)
        diff_se = mean_se(ret - ret_n)[1]
        diff_tot_se = float(mean_se((ret - ret_n).sum(axis=1))[1])
        notes.append("references are Monte Carlo on the agent's seeds (paired SEs)")
    gap = resid = None
    if fit_affine and ret.shape[0] >= game.n_states + 2:
        gx, gu = ep.game_data(view)
        if linear:
            gap, resid, err = fit_nash_gap(game, gx, gu)
            if err:
                notes.append(f"Nash gap of the fit not available: {err}")
        else:
            resid = float(fit_affine_strategy(gx, gu, game.input_dims).relative_residual.mean())
            notes.append("nonlinear env: no exact Nash gap; see empirical_best_response_gap")
    return _assemble(
        name,
        view.agents,
        R,
        R_se,
        R_tot,
        R_tot_se,
        Rn,
        Rw,
        diff_se,
        diff_tot_se,
        gap,
        resid,
        linear,
        n_episodes,
        entropy,
        notes,
    )


def exact_scores(
    game: LQGame,
    strategy: AffineStrategy,
    name: str = "strategy",
    nash: AffineStrategy | None = None,
) -> GameScore:
    """The scores of an affine ``strategy`` of a linear game without sampling (expected_costs):
    returns, regrets and normalised scores exact (se 0), the Nash gap that of ``strategy`` itself
    (its own affine fit, residual 0)."""
    nash = equilibrium_strategy(game) if nash is None else nash
    R = -expected_costs(game, strategy)
    Rn, Rw = -expected_costs(game, nash), -expected_costs(game, weak_reference_strategy(game))
    zero = np.zeros_like(R)
    try:
        gap, notes = nash_gap(game, strategy), []
    except (SolverError, InfeasibleConstraintsError) as e:
        gap, notes = None, [f"Nash gap not available: {type(e).__name__}: {e}"]
    agents = tuple(f"agent_{i}" for i in range(game.n_players))
    return _assemble(
        name, agents, R, zero, float(R.sum()), 0.0, Rn, Rw, zero, 0.0, gap, 0.0, True, 0, 0, notes
    )


# ----------------------------------------------------------------------------------------------
# nonlinear worlds: an empirical best response


@dataclass(frozen=True)
class BestResponseGap:
    """What a trained best response of ``agent`` gains over its learned policy, others frozen.

    ``gain``: mean return improvement on common seeds (>= 0 up to noise if the best response
    learned anything; a lower bound on the true gap), ``gain_se`` its paired SE,
    ``relative``: gain / |J_Nash| of that agent (nan if no reference), ``budget``: env steps.
    """

    agent: str
    gain: float
    gain_se: float
    relative: float
    return_learned: float
    return_best_response: float
    budget: int
    algo: str
    n_episodes: int


def empirical_best_response_gap(
    env_fn,
    policy,
    agent,
    budget: int,
    algo: str = "PPO",
    seed: int = 0,
    n_episodes: int = MIN_EPISODES,
    entropy: int = 0,
    nash_return: float | None = None,
    **train_kwargs,
) -> BestResponseGap:
    """Train ``agent``'s best response (SB3 ``algo``, ``budget`` env steps, :func:`train_single_agent`)
    against the others frozen on ``policy`` and evaluate both profiles on the same seeds.

    Args:
        env_fn: zero-argument callable returning a fresh env.
        policy: the learned joint policy ({agent: policy} or one callable).
        agent: the deviating agent.  budget: its training env steps.  seed: its training seed.
        nash_return: that agent's equilibrium return, to report the gain relative to |J_Nash|.
        train_kwargs: passed to :func:`baselines.sb3_agents.train_single_agent`.
    """
    from baselines.sb3_agents import train_single_agent

    env = env_fn()
    agents = list(env.possible_agents)
    if agent not in agents:
        raise ConfigError(f"agent: expected one of {agents}, found {agent!r}")
    pols = dict(policy) if isinstance(policy, dict) else dict.fromkeys(agents, policy)
    others = {a: p for a, p in pols.items() if a != agent}
    br = train_single_agent(
        env_fn,
        agent,
        others=others,
        algo=algo,
        total_timesteps=int(budget),
        seed=int(seed),
        **train_kwargs,
    )
    seeds = episode_seeds(entropy, int(n_episodes))
    k = agents.index(agent)
    learned = run_seeded_episodes(env, pols, seeds).returns
    deviated = run_seeded_episodes(env, dict(pols, **{agent: br.policy()}), seeds).returns
    gain, gain_se = mean_se(deviated[:, k] - learned[:, k])
    rel = float(gain / abs(nash_return)) if nash_return else float("nan")
    return BestResponseGap(
        agent,
        float(gain),
        float(gain_se),
        rel,
        float(learned[:, k].mean()),
        float(deviated[:, k].mean()),
        int(budget),
        algo,
        int(n_episodes),
    )
