"""RL benchmark: PPO and SAC (SB3), parameter-shared and independent, scored against the exact
equilibrium, with the exact equilibrium and the inverse-LQG expert as reference rows (issue 12,
sections 2-3).

    python -m baselines.experiments.rl_benchmark --measure   # env-steps/s of each algorithm on each env
    python -m baselines.experiments.rl_benchmark --quick     # smoke run (tiny budgets, 2 seeds, about 35 s)
    python -m baselines.experiments.rl_benchmark --full      # the benchmark (the defaults; see docs/rl-benchmark.md)

The configuration is :class:`Config` (:mod:`baselines.config`: frozen, validated, ``--help``
shows every default and the ``--quick`` value).  Every training run is one cell of
:func:`baselines.sweep.run_sweep` (``runs.jsonl`` in ``--out``), so a stopped benchmark resumes
where it stopped, and ``--executor ray`` runs it on a cluster.  The reference rows are cells of a
second sweep (``references.jsonl``).

A run (:func:`train_cell`): one (env, algorithm, sharing, training seed) with a budget of env steps
(every ``step`` of every env copy counts once, whatever the number of agents):

* ``shared``: one SB3 model for all agents on :class:`~ilqg_envs.wrappers.MultiAgentVecEnv`
  (agent one-hot index appended to the observation), ``n_copies`` env copies;
* ``independent``: one model per agent, trained in ``rounds`` alternating rounds, each agent for
  ``budget / (N * rounds)`` env steps per round against the others' current policies, frozen
  (deterministic); the budget is the total over the agents;
* observation and reward normalisation: SB3's ``VecNormalize`` (gamma 1, the games' objective);
  its observation statistics are saved with the model (as numbers, ``docs/models.md``);
* a short evaluation during training (``curve_points`` points, ``curve_episodes`` episodes on fixed
  seeds): the normalised score of the sum of returns and, on the linear envs, the exact Nash gap
  of the affine fit (relative to the equilibrium's summed cost);
* the final evaluation: :func:`baselines.scores.score_policy` with ``eval_episodes >= 100``
  episodes whose seeds come from ``SeedSequence(eval_entropy)``, never a training seed;
* on the nonlinear worlds, the empirical best-response gap of agent_0
  (:func:`baselines.scores.empirical_best_response_gap`, PPO, ``br_budget`` env steps).

Reference rows (:func:`reference_cell`, no training), per env, scored by the same
:func:`~baselines.scores.score_policy` on the same evaluation seeds as the learned policies:

* ``Nash``: the exact equilibrium of the env's game,
  ``StrategyPolicy(game_view(env))`` (normalised score 1 up to Monte Carlo error, regret 0);
* ``expert``: the inverse-LQG expert, :meth:`baselines.expert.InverseLQGExpert.from_demonstrations`
  (``expert_demos`` episodes of the equilibrium, reset seeds ``seed + e``: the paper's
  Algorithm 1 on estimated behaviour, then the identified game's equilibrium).

Aggregates over training seeds (:func:`aggregate`): interquartile mean (IQM) with 95%
stratified-bootstrap confidence intervals, performance profiles and the probability of
improvement between the two best methods, from :mod:`baselines.stats`.  The reference rows are one
evaluation each: their interval is +- 1.96 standard errors over the evaluation episodes.

Outputs in ``--out`` (default ``results/rl_benchmark``): written by :func:`run` (the resumable
state): ``runs.jsonl``, ``references.jsonl``, ``models/``; by :func:`write_files`: ``runs.csv``
(one row per run or reference and agent), ``aggregate.json`` (with the headline table),
``throughput.json`` (with ``--measure``); by :func:`make_figures`: ``curves.png``,
``profiles.png``, ``iqm.png``.  Every file records the configuration, the package version and the
git commit.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.stats import bootstrap_ci, iqm, probability_of_improvement
from baselines.sweep import EXECUTORS
from ilqg_envs.errors import ConfigError

__all__ = [
    "ENVS",
    "LINEAR_ENVS",
    "ALGOS",
    "SHARING",
    "REFERENCES",
    "Config",
    "Result",
    "train_cell",
    "reference_cell",
    "cells_of",
    "reference_cells",
    "budgets_of",
    "hyperparameters_of",
    "measure_throughput",
    "aggregate",
    "finished",
    "TUNED",
    "override_entries",
    "summed_nash_gap",
    "env_factory",
    "REGRET_TARGET",
    "reference_summary",
    "run",
    "make_figures",
    "write_files",
    "headline",
    "parse_args",
    "main",
]

#: Short name -> registered env id.  ``LinearGaussian`` is made with ``constrained=False``: its
#: shared constraints are only reported in ``info``, never in the reward, so the game the agents
#: optimise (and the equilibrium they are scored against) is the unconstrained one; scored against
#: the constrained GNE, agents that ignore the constraints show negative regret (measured; see
#: docs/rl-benchmark.md).
ENV_KWARGS = {"LinearGaussian": {"constrained": False}}
ENVS = {
    "LinearGaussian": "ilqg/LinearGaussian-v0",
    "RandomLQGame": "ilqg/RandomLQGame-v0",
    "IntersectionLinear": "ilqg/IntersectionLinear-v0",
    "IntersectionNonlinear": "ilqg/IntersectionNonlinear-v0",
    "UnicycleRobots": "ilqg/UnicycleRobots-v0",
}
LINEAR_ENVS = ("LinearGaussian", "RandomLQGame", "IntersectionLinear")
ALGOS = ("PPO", "SAC")
SHARING = ("shared", "independent")
#: The reference rows: the exact equilibrium and the inverse-LQG expert (no training).
REFERENCES = ("Nash", "expert")
_USAGE = __doc__

#: The issue's goal for the best RL baseline on the linear envs: IQM summed relative regret <= this.
REGRET_TARGET = 0.10

#: The hyperparameters the search chose (:mod:`baselines.experiments.rl_search`, committed in
#: docs/rl-benchmark/search: lowest IQM regret on LinearGaussian, training seeds 100-101), as
#: overrides of :data:`baselines.sb3_agents.DEFAULT_HYPERPARAMETERS`; the benchmark's default
#: ``--hyperparameters``.  A test checks them against the committed search.
TUNED = {
    "PPO": {"learning_rate": "linear:1e-3", "n_steps": 1024, "batch_size": 512},
    "SAC": {"learning_rate": 3e-4},
}


def override_entries(tuned: dict) -> tuple[str, ...]:
    """``--hyperparameters`` entries ``ALGO.name=value`` of {algo: {name: value}} (the inverse of
    :func:`hyperparameters_of`)."""
    return tuple(
        f"{a}.{k}={v if isinstance(v, str) else json.dumps(v)}"
        for a, kw in tuned.items()
        for k, v in kw.items()
    )


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the benchmark depends on (recorded in every result file).

    The budget of a run: ``budget`` env steps for every (algorithm, env) when given; otherwise
    ``ppo_budget`` for PPO on every env and ``sac_budget`` for SAC on ``sac_envs`` only (SAC is
    ~10x slower).  The full sizes come from the throughput the search measured with the tuned
    hyperparameters on this 2-core machine (PPO ~3,300, SAC ~330 env steps/s, parameter-shared,
    4 copies), so that 50 PPO runs of 250k steps and 30 SAC runs of 20k steps fit about 1.5-2 h
    on 2 workers (docs/rl-benchmark.md).
    """

    QUICK: ClassVar[dict] = dict(
        envs=("LinearGaussian",),
        seeds=2,
        ppo_budget=256,
        sac_budget=128,
        sac_envs=("LinearGaussian",),
        n_copies=1,
        rounds=1,
        curve_points=1,
        curve_episodes=5,
        executor="serial",
        bootstrap_reps=200,
        hyperparameters=override_entries(TUNED)
        + (
            "PPO.n_steps=64",
            "PPO.batch_size=64",
            "PPO.n_epochs=1",
            "SAC.learning_starts=32",
            "SAC.batch_size=32",
            "SAC.buffer_size=1000",
        ),
    )
    DESCRIPTION: ClassVar[str] = _USAGE

    out: str = param(
        "results/rl_benchmark", "output folder (the sweep files, models, tables, figures)"
    )
    seed: int = param(
        0,
        "first training seed (runs use seed .. seed + seeds - 1) and the expert's "
        "demonstration seed",
        min=0,
    )
    measure: bool = param(
        False, "only measure env-steps/s per algorithm, env and sharing (throughput.json)"
    )
    report_only: bool = param(
        False,
        "train nothing: aggregate the finished cells in --out (a stopped run's "
        "tables and figures; its files say how many cells are finished)",
    )
    envs: tuple[str, ...] = param(tuple(ENVS), "envs (comma-separated)", choices=tuple(ENVS))
    algos: tuple[str, ...] = param(ALGOS, "algorithms (comma-separated)", choices=ALGOS)
    sharing: tuple[str, ...] = param(
        SHARING, "parameter sharing modes (comma-separated)", choices=SHARING
    )
    seeds: int = param(5, "number of training seeds per (env, algorithm, sharing)", min=2)
    budget: int | None = param(
        None,
        "env steps per run for every (algorithm, env); default: --ppo-budget "
        "on every env, --sac-budget on --sac-envs",
        min=1,
    )
    ppo_budget: int = param(250_000, "PPO: env steps per run (when --budget is not given)", min=1)
    sac_budget: int = param(20_000, "SAC: env steps per run (when --budget is not given)", min=1)
    sac_envs: tuple[str, ...] = param(
        LINEAR_ENVS, "envs SAC runs on (when --budget is not given)", choices=tuple(ENVS)
    )
    n_copies: int = param(4, "env copies per learner", min=1)
    rounds: int = param(4, "independent: alternating training rounds", min=1)
    normalize: bool = param(
        True, "observation and reward normalisation (VecNormalize)", flag="--no-normalize"
    )
    hyperparameters: tuple[str, ...] = param(
        override_entries(TUNED),
        "overrides of DEFAULT_HYPERPARAMETERS, ALGO.name=value (value as "
        "JSON or a bare string, 'linear:<start>' a decaying learning "
        "rate); default: TUNED, the search's choice",
    )
    eval_episodes: int = param(
        100,
        "final evaluation episodes per run and reference (at least "
        "baselines.scores.MIN_EPISODES, 100)",
        min=1,
    )
    eval_entropy: int = param(20_261_215, "SeedSequence entropy of the evaluation seeds", min=0)
    curve_points: int = param(5, "evaluations during training", min=1)
    curve_episodes: int = param(20, "episodes per evaluation during training", min=1)
    br_budget: int = param(
        20_000, "nonlinear envs: env steps of agent_0's PPO best response (0: none)", min=0
    )
    references: bool = param(
        True, "the Nash and inverse-LQG expert reference rows", flag="--no-references"
    )
    expert_demos: int = param(200, "demonstration episodes of the inverse-LQG expert", min=2)
    executor: str = param("process", "sweep executor", choices=EXECUTORS)
    workers: int = param(2, "cells at once", min=1)
    address: str | None = param(None, "Ray cluster address (with --executor ray)")
    bootstrap_reps: int = param(2000, "bootstrap resamples of the confidence intervals", min=1)

    def check(self) -> None:
        from baselines.scores import MIN_EPISODES  # here, not at import: it loads the RL stack

        if self.eval_episodes < MIN_EPISODES:
            raise ConfigError(
                f"eval_episodes: expected an int >= {MIN_EPISODES}, found {self.eval_episodes}"
            )
        from baselines.sb3_agents import parse_schedule

        for algo, kw in hyperparameters_of(self).items():  # each override parses, schedules too
            if "learning_rate" in kw:
                parse_schedule(f"hyperparameters {algo}.learning_rate", kw["learning_rate"])


def budgets_of(cfg: Config) -> dict:
    """{algo: {env: env steps per run}} of the configuration; a missing (algo, env) pair is not run."""
    if cfg.budget is not None:
        return {a: dict.fromkeys(cfg.envs, cfg.budget) for a in cfg.algos}
    table = {
        "PPO": dict.fromkeys(cfg.envs, cfg.ppo_budget),
        "SAC": {e: cfg.sac_budget for e in cfg.envs if e in cfg.sac_envs},
    }
    return {a: table[a] for a in cfg.algos}


def hyperparameters_of(cfg: Config) -> dict:
    """{algo: {name: value}} from ``cfg.hyperparameters`` (``ALGO.name=value``; the value parsed as
    JSON, else kept as a string); a ConfigError names the entry that does not parse."""
    out: dict = {}
    for entry in cfg.hyperparameters:
        head, sep, raw = entry.partition("=")
        algo, dot, name = head.partition(".")
        if not sep or not dot or algo not in ALGOS or not name.isidentifier():
            raise ConfigError(
                f"hyperparameters: expected entries ALGO.name=value with ALGO in {list(ALGOS)}, "
                f"found {entry!r}"
            )
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out.setdefault(algo, {})[name] = value
    return out


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`run` computed: the rows of every run and reference, their aggregates, the headline."""

    config: Config
    runs: list
    references: list
    aggregate: dict
    headline: dict


# ----------------------------------------------------------------------------------------------
# one run


def env_factory(env_name: str):
    """A zero-argument constructor of the benchmark's env ``env_name`` (a key of :data:`ENVS`, with
    its :data:`ENV_KWARGS`)."""
    import ilqg_envs

    env_id, kw = ENVS[env_name], ENV_KWARGS.get(env_name, {})
    return lambda: ilqg_envs.make(env_id, **kw)


def _hyper(algo: str, overrides: dict | None) -> dict:
    """SB3 keyword arguments: our defaults, the overrides, ``"linear:<start>"`` learning rates as
    :class:`~baselines.sb3_agents.LinearSchedule`."""
    from baselines.sb3_agents import DEFAULT_HYPERPARAMETERS, parse_schedule

    kw = dict(DEFAULT_HYPERPARAMETERS[algo])
    kw.update(overrides or {})
    if "learning_rate" in kw:
        kw["learning_rate"] = parse_schedule(
            f"hyperparameters {algo}.learning_rate", kw["learning_rate"]
        )
    return kw


class _Learner:
    """One SB3 model on a (normalised) MultiAgentVecEnv and the TrainedModel acting with it."""

    def __init__(self, env_fn, algo, seed, n_copies, agents, others, normalize, hyper):
        import torch
        from stable_baselines3.common.vec_env import VecNormalize

        torch.set_num_threads(
            1
        )  # one core per run: runs are parallel cells (2 threads per run thrash 2 cores)

        from baselines.sb3_agents import algo_class
        from ilqg_envs.wrappers import MultiAgentVecEnv

        self.raw = MultiAgentVecEnv(env_fn, n_copies, seed=int(seed), agents=agents, others=others)
        self.norm = (
            VecNormalize(self.raw, norm_obs=True, norm_reward=True, gamma=1.0)
            if normalize
            else None
        )
        self.algo = algo
        self.model = algo_class(algo)(
            "MlpPolicy", self.norm or self.raw, seed=int(seed), device="cpu", verbose=0, **hyper
        )
        self.learned = 0  # SB3 timesteps (slot-steps) so far

    def trained(self):
        from baselines.sb3_agents import TrainedModel, obs_normalization_from

        return TrainedModel(
            self.model,
            self.algo,
            tuple(self.raw.learners),
            list(self.raw.action_maps),
            self.raw.agent_index,
            obs_norm=obs_normalization_from(self.norm),
        )

    def learn(self, env_steps: int, callback=None):
        steps = int(env_steps) * self.raw.n_learners  # SB3 counts slot-steps
        self.model.learn(
            steps, reset_num_timesteps=self.learned == 0, callback=callback, progress_bar=False
        )
        self.learned += steps


class _Curve:
    """Short evaluations during training: (env steps, normalised total score, relative fit gap)."""

    def __init__(self, env_fn, n_episodes: int, entropy: int):
        from baselines.metrics import is_linear_env
        from baselines.scores import episode_seeds, run_seeded_episodes, weak_reference_strategy
        from ilqg_envs.core.evaluate import expected_costs
        from ilqg_envs.wrappers.policies import StrategyPolicy, equilibrium_strategy, game_view

        self.env = env_fn()
        self.view = game_view(self.env)
        self.linear = is_linear_env(self.env)
        self.seeds = episode_seeds(entropy, n_episodes)
        game = self.view.game
        nash, weak = equilibrium_strategy(game), weak_reference_strategy(game)
        if self.linear:
            self.Rn, self.Rw = -expected_costs(game, nash).sum(), -expected_costs(game, weak).sum()
        else:
            self.Rn = (
                run_seeded_episodes(self.env, StrategyPolicy(self.view, nash), self.seeds)
                .returns.sum(1)
                .mean()
            )
            self.Rw = (
                run_seeded_episodes(self.env, StrategyPolicy(self.view, weak), self.seeds)
                .returns.sum(1)
                .mean()
            )
        self.points: list = []

    def __call__(self, env_steps: int, policy) -> None:
        from baselines.scores import fit_nash_gap, normalised_score, run_seeded_episodes

        ep = run_seeded_episodes(self.env, policy, self.seeds)
        score = float(normalised_score(ep.returns.sum(1).mean(), self.Rn, self.Rw))
        gap = None
        if self.linear and len(self.seeds) >= self.view.game.n_states + 2:
            g, _, _ = fit_nash_gap(self.view.game, *ep.game_data(self.view))
            gap = None if g is None else float(g.sum() / abs(self.Rn))
        self.points.append([int(env_steps), score, gap])


def _curve_callback(learner: _Learner, curve: _Curve, every: int, offset: int = 0):
    from baselines.sb3_agents import PeriodicEvaluation

    def evaluate(_model):
        tm = learner.trained()
        env_steps = offset + learner.model.num_timesteps // learner.raw.n_learners
        curve(env_steps, tm.policy())
        return curve.points[-1][1]

    return PeriodicEvaluation(evaluate, max(1, every * learner.raw.n_learners))


def train_cell(cell: dict) -> dict:
    """One training run (a :func:`~baselines.sweep.run_sweep` cell) -> JSON row.

    ``cell``: env, algo, sharing, seed, budget (env steps), n_copies, rounds, normalize,
    hyperparameters, eval_episodes, eval_entropy, curve_points, curve_episodes, model_dir.
    """
    from baselines.scores import score_policy

    env_fn = env_factory(cell["env"])
    probe = env_fn()
    agents = list(probe.possible_agents)
    budget, algo, seed = int(cell["budget"]), cell["algo"], int(cell["seed"])
    hyper = _hyper(algo, cell.get("hyperparameters"))
    curve = _Curve(env_fn, int(cell["curve_episodes"]), int(cell["eval_entropy"]) + 1)
    every = max(1, budget // int(cell["curve_points"]))
    model_dir = Path(cell["model_dir"])
    t0 = time.perf_counter()
    if cell["sharing"] == "shared":
        learner = _Learner(
            env_fn, algo, seed, int(cell["n_copies"]), None, None, cell["normalize"], hyper
        )
        learner.learn(budget, callback=_curve_callback(learner, curve, every))
        tm = learner.trained()
        files = [str(tm.save(model_dir / "shared"))]
        policy = tm.policy()
    else:
        holders: dict = {}
        learners = {}
        for k, a in enumerate(
            agents
        ):  # the others act through the holders: always their latest snapshot
            others = {
                b: (lambda b: lambda ag, obs, t=None: holders[b].act(ag, obs, t))(b)
                for b in agents
                if b != a
            }
            learners[a] = _Learner(
                env_fn,
                algo,
                seed + 1000 * k,
                int(cell["n_copies"]),
                [a],
                others,
                cell["normalize"],
                hyper,
            )
            holders[a] = learners[a].trained()
        rounds = int(cell["rounds"])
        per = max(1, budget // (len(agents) * rounds))
        done = 0
        curve(0, {a: holders[a].policy() for a in agents})
        for r in range(rounds):
            for a in agents:
                learners[a].learn(per)
                holders[a] = learners[a].trained()
                done += per
            if (r + 1) % max(1, rounds // int(cell["curve_points"])) == 0 or r == rounds - 1:
                curve(done, {a: holders[a].policy() for a in agents})
        files = [str(holders[a].save(model_dir / a)) for a in agents]
        policy = {a: holders[a].policy() for a in agents}
    train_s = time.perf_counter() - t0
    score = score_policy(
        probe,
        policy,
        name=f"{algo}-{cell['sharing']}",
        n_episodes=int(cell["eval_episodes"]),
        entropy=int(cell["eval_entropy"]),
    )
    br = None
    if (
        int(cell.get("br_budget", 0)) > 0 and not score.exact_references
    ):  # nonlinear: empirical BR gap
        from baselines.scores import empirical_best_response_gap

        br = dataclasses.asdict(
            empirical_best_response_gap(
                env_fn,
                policy,
                agents[0],
                int(cell["br_budget"]),
                algo="PPO",
                seed=seed + 7,
                n_episodes=int(cell["eval_episodes"]),
                entropy=int(cell["eval_entropy"]) + 2,
                nash_return=float(score.nash_return[0]),
            )
        )
    return {
        "env": cell["env"],
        "algo": algo,
        "sharing": cell["sharing"],
        "seed": seed,
        "budget": budget,
        "train_seconds": train_s,
        "env_steps_per_s": budget / train_s,
        "score": score.to_dict(),
        "curve": curve.points,
        "models": files,
        "best_response_gap": br,
    }


# ----------------------------------------------------------------------------------------------
# throughput


def measure_throughput(
    envs=tuple(ENVS),
    algos=("PPO", "SAC"),
    steps: int = 2048,
    n_copies: int = 4,
    sharing=SHARING,
    printer=print,
) -> list[dict]:
    """Env steps per second of training (``steps`` env steps after a warm-up), per (algo, env,
    sharing), with the benchmark's default hyperparameters and observation/reward normalisation.
    ``independent`` times one agent's learner, the others acting through untrained models (as in
    a run, where every step of a learner's env also queries the frozen others)."""
    rows = []
    for algo in algos:
        hyper = _hyper(
            algo, {"learning_starts": 64} if algo == "SAC" else None
        )  # the benchmark's defaults
        for env_name in envs:
            env_fn = env_factory(env_name)
            for mode in sharing:
                if mode == "shared":
                    learner = _Learner(env_fn, algo, 0, n_copies, None, None, True, hyper)
                else:
                    agents = list(env_fn().possible_agents)
                    frozen = {
                        b: _Learner(env_fn, algo, 1, 1, [b], None, True, hyper).trained()
                        for b in agents[1:]
                    }
                    others = {b: frozen[b].policy() for b in agents[1:]}
                    learner = _Learner(env_fn, algo, 0, n_copies, [agents[0]], others, True, hyper)
                learner.learn(
                    128
                )  # warm-up (SAC: past learning_starts; PPO: one full rollout and update)
                t0 = time.perf_counter()
                learner.learn(steps)
                rate = steps / (time.perf_counter() - t0)
                rows.append(
                    {
                        "algo": algo,
                        "env": env_name,
                        "sharing": mode,
                        "env_steps_per_s": rate,
                        "n_copies": n_copies,
                        "slots": learner.raw.num_envs,
                        "steps": steps,
                    }
                )
                printer(
                    f"{algo:4s} {env_name:22s} {mode:11s} {rate:9.1f} env steps/s  (n_copies={n_copies})"
                )
    return rows


# ----------------------------------------------------------------------------------------------
# statistics


def _ci(scores, reps: int) -> tuple[float, float]:
    """The 95% stratified-bootstrap interval of the IQM (:func:`baselines.stats.bootstrap_ci`)."""
    _, lo, hi = bootstrap_ci(scores, iqm, reps=reps)
    return lo, hi


def aggregate(rows: list, reps: int = 2000) -> dict:
    """Aggregates over training seeds of the final normalised total score and total regret.

    Per (env, method): IQM and 95% stratified-bootstrap CI; per method over the linear envs
    (tasks) likewise; performance profiles of the normalised score (fraction of runs above tau);
    the probability of improvement of the best method over the second best (by IQM on the linear
    envs) with its CI, all from :mod:`baselines.stats` (``backend`` names it).
    """
    methods = sorted({f"{r['algo']}-{r['sharing']}" for r in rows})
    envs = [e for e in ENVS if any(r["env"] == e for r in rows)]

    def scores(method, env, key):
        return np.array(
            [
                r["score"][key]
                for r in rows
                if f"{r['algo']}-{r['sharing']}" == method and r["env"] == env
            ]
        )

    def interval(x):
        pt, lo, hi = bootstrap_ci(x, iqm, reps=reps)
        return pt, [lo, hi]

    out = {
        "backend": "baselines.stats",
        "per_env": [],
        "linear": {},
        "profiles": {},
        "probability_of_improvement": None,
    }
    for env in envs:
        for m in methods:
            for key in ("normalised_total", "regret_total"):
                x = scores(m, env, key)
                if len(x) == 0:
                    continue
                pt, ci = interval(x[:, None])
                out["per_env"].append(
                    {
                        "env": env,
                        "method": m,
                        "metric": key,
                        "iqm": pt,
                        "ci95": ci,
                        "runs": len(x),
                        "median": float(np.median(x)),
                        "min": float(x.min()),
                        "max": float(x.max()),
                    }
                )
    lin = [e for e in envs if e in LINEAR_ENVS]
    complete = {}
    for (
        m
    ) in methods:  # methods with the same number of runs on every linear env (stratified over envs)
        cols = [scores(m, e, "normalised_total") for e in lin]
        if lin and all(len(c) == len(cols[0]) and len(c) for c in cols):
            complete[m] = np.stack(cols, axis=1)
            pt, ci = interval(complete[m])
            out["linear"][m] = {
                "iqm_normalised": pt,
                "ci95": ci,
                "envs": lin,
                "runs_per_env": len(cols[0]),
            }
    taus = np.linspace(-1.0, 1.5, 51)
    for m in methods:
        x = np.concatenate([scores(m, e, "normalised_total") for e in envs])
        out["profiles"][m] = {
            "tau": taus.tolist(),
            "fraction_above": [float(np.mean(x > t)) for t in taus],
        }
    if len(complete) >= 2:
        best = sorted(complete, key=lambda m: -out["linear"][m]["iqm_normalised"])[:2]
        x, y = complete[best[0]], complete[best[1]]
        p, lo, hi = probability_of_improvement(x, y, reps=reps, seed=1)
        c = [lo, hi]
        out["probability_of_improvement"] = {"x": best[0], "y": best[1], "p": p, "ci95": c}
    return out


# ----------------------------------------------------------------------------------------------
# figures


def _label(ax, title, xlabel, ylabel):
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def plot_curves(rows, path, reps: int = 500, target: float = REGRET_TARGET):
    """Per env, against env steps, IQM over seeds with a 95% bootstrap band: the normalised total
    score (top); on the linear envs the summed relative regret (middle, log scale, the target
    dashed), (1 - score) (R_Nash - R_weak) / |R_Nash| with the exact references; and the relative
    Nash gap of the affine fit (bottom, log scale)."""
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    envs = [e for e in ENVS if any(r["env"] == e for r in rows)]
    fig, axes = plt.subplots(3, len(envs), figsize=(4.2 * len(envs), 9.2), squeeze=False)
    for j, env in enumerate(envs):
        for m in sorted({f"{r['algo']}-{r['sharing']}" for r in rows if r["env"] == env}):
            mine = [r for r in rows if r["env"] == env and f"{r['algo']}-{r['sharing']}" == m]
            runs = [r["curve"] for r in mine]
            k = min(len(c) for c in runs)
            steps = np.mean([[float(c[i][0]) for i in range(k)] for c in runs], axis=0)
            score = np.array([[float(c[i][1]) for i in range(k)] for c in runs])
            scale = np.array(
                [
                    (r["score"]["nash_return_total"] - r["score"]["weak_return_total"])
                    / abs(r["score"]["nash_return_total"])
                    for r in mine
                ]
            )[:, None]
            gap = np.array(
                [[np.nan if c[i][2] is None else float(c[i][2]) for i in range(k)] for c in runs]
            )
            panels = [(0, score)]
            if env in LINEAR_ENVS:
                panels += [(1, (1.0 - score) * scale), (2, gap)]
            for row, val in panels:
                ok = [
                    i
                    for i in range(k)
                    if np.all(np.isfinite(val[:, i])) and (row != 1 or steps[i] > 0)
                ]
                if not ok:
                    continue
                mid = [iqm(val[:, i]) for i in ok]
                band = np.array([_ci(val[:, i], reps) for i in ok])
                ax = axes[row, j]
                ax.plot(steps[ok], mid, marker="o", label=m)
                ax.fill_between(steps[ok], band[:, 0], band[:, 1], alpha=0.2)
        axes[0, j].axhline(1.0, color="k", lw=0.8, ls="--")
        axes[0, j].axhline(0.0, color="gray", lw=0.8, ls=":")
        _label(axes[0, j], env, "env steps", "normalised score (Nash 1, du = 0 is 0)")
        if env in LINEAR_ENVS:
            axes[1, j].axhline(target, color="k", lw=0.8, ls="--")
            axes[1, j].set_yscale("symlog", linthresh=1e-2)
            _label(
                axes[1, j],
                f"{env}: regret (target {target:g})",
                "env steps",
                "(J - J_Nash) / |J_Nash|, summed",
            )
            axes[2, j].set_yscale("log")
            _label(
                axes[2, j], f"{env}: Nash gap of the fit", "env steps", "sum of gaps / |sum J_Nash|"
            )
        else:
            for row in (1, 2):
                axes[row, j].axis("off")
            axes[1, j].text(
                0.5,
                0.5,
                "no exact regret or Nash gap\nduring training (nonlinear world)",
                ha="center",
                va="center",
                transform=axes[1, j].transAxes,
            )
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_profiles(agg, path):
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    for m, prof in agg["profiles"].items():
        ax.plot(prof["tau"], prof["fraction_above"], label=m)
    _label(
        ax,
        "performance profiles (all envs)",
        "normalised score tau",
        "fraction of runs with score > tau",
    )
    return save_figure(fig, path)


def plot_iqm(agg, path):
    """Per (env, method): the IQM normalised score with its 95% CI (bars), and the reference rows
    (Nash, expert: one evaluation, +- 1.96 SE) beside them in grey."""
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    rows = [
        (r["env"], r["method"], r["iqm"], r["ci95"], "tab:blue")
        for r in agg["per_env"]
        if r["metric"] == "normalised_total"
    ]
    rows += [
        (r["env"], r["method"], r["normalised"], r["normalised_ci95"], "tab:gray")
        for r in agg.get("references", [])
        if "normalised" in r
    ]
    rows.sort(key=lambda r: list(ENVS).index(r[0]))
    labels = [f"{env}\n{m}" for env, m, *_ in rows]
    fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(rows)), 3.6))
    y = [r[2] for r in rows]
    err = np.array([[r[2] - r[3][0], r[3][1] - r[2]] for r in rows]).T.reshape(2, len(rows))
    ax.bar(range(len(rows)), y, yerr=err, capsize=3, color=[r[4] for r in rows])
    ax.set_xticks(range(len(rows)), labels, fontsize=6, rotation=60)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_ylabel("normalised score (95% CI)")
    ax.set_title("learned: IQM over seeds (blue); references: Nash, expert (grey)", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


# ----------------------------------------------------------------------------------------------
# the sweep's cells


def cells_of(cfg: Config) -> list[dict]:
    """The training runs of ``cfg``: one :func:`train_cell` cell per (env, algo, sharing, seed)."""
    budgets, hyper = budgets_of(cfg), hyperparameters_of(cfg)
    out = []
    for env in cfg.envs:
        for algo in cfg.algos:
            budget = budgets.get(algo, {}).get(env)
            if budget is None:
                continue
            for sharing in cfg.sharing:
                for seed in range(cfg.seed, cfg.seed + cfg.seeds):
                    name = f"{env}-{algo}-{sharing}-s{seed}-b{budget}"
                    out.append(
                        dict(
                            env=env,
                            algo=algo,
                            sharing=sharing,
                            seed=int(seed),
                            budget=int(budget),
                            n_copies=cfg.n_copies,
                            rounds=cfg.rounds,
                            normalize=cfg.normalize,
                            hyperparameters=hyper.get(algo, {}),
                            eval_episodes=cfg.eval_episodes,
                            eval_entropy=cfg.eval_entropy,
                            curve_points=cfg.curve_points,
                            curve_episodes=cfg.curve_episodes,
                            br_budget=cfg.br_budget,
                            model_dir=str(Path(cfg.out) / "models" / name),
                        )
                    )
    return out


def reference_cells(cfg: Config) -> list[dict]:
    """The reference rows of ``cfg``: one :func:`reference_cell` cell per (env, reference)."""
    if not cfg.references:
        return []
    return [
        dict(
            env=env,
            reference=ref,
            eval_episodes=cfg.eval_episodes,
            eval_entropy=cfg.eval_entropy,
            expert_demos=cfg.expert_demos,
            demo_seed=cfg.seed,
        )
        for env in cfg.envs
        for ref in REFERENCES
    ]


def reference_cell(cell: dict) -> dict:
    """One reference row (a :func:`~baselines.sweep.run_sweep` cell) -> JSON row shaped as a run's.

    ``cell``: env, reference (``"Nash"`` or ``"expert"``), eval_episodes, eval_entropy (the learned
    runs' evaluation), expert_demos, demo_seed.  The score is None (and ``error`` says why) when the
    expert's identified game has no equilibrium.
    """
    from baselines.expert import InverseLQGExpert
    from baselines.scores import score_policy
    from ilqg_envs.errors import InfeasibleConstraintsError, SolverError
    from ilqg_envs.wrappers.policies import StrategyPolicy, game_view

    env = env_factory(cell["env"])()
    t0 = time.perf_counter()
    info: dict = {}
    policy, error = None, ""
    if cell["reference"] == "Nash":
        policy = StrategyPolicy(game_view(env))
    else:
        try:
            expert = InverseLQGExpert.from_demonstrations(
                env,
                n_episodes=int(cell["expert_demos"]),
                seed=int(cell["demo_seed"]),
                require_success=False,
            )
        except (SolverError, InfeasibleConstraintsError) as e:
            error = f"{type(e).__name__}: {e}"
        else:
            policy = expert.policy
            ident = expert.identification
            info = {
                "identified": bool(ident.success),
                "max_qp_residual": float(ident.max_qp_residual),
                "demonstrations": int(cell["expert_demos"]),
                "demo_fit_residual": float(np.mean(expert.estimate.relative_residual)),
            }
    score = None
    if policy is not None:
        score = score_policy(
            env,
            policy,
            name=cell["reference"],
            n_episodes=int(cell["eval_episodes"]),
            entropy=int(cell["eval_entropy"]),
        ).to_dict()
    return {
        "env": cell["env"],
        "algo": cell["reference"],
        "sharing": "reference",
        "seed": None,
        "budget": 0,
        "seconds": time.perf_counter() - t0,
        "score": score,
        "error": error,
        "expert": info,
    }


def summed_nash_gap(score: dict) -> float | None:
    """The Nash gap of the affine fit summed over the players, relative to |sum J_Nash|, of a
    score dict (:meth:`~baselines.scores.GameScore.to_dict`); None when the score has no gap."""
    if score.get("nash_gap") is None:
        return None
    return float(np.sum(score["nash_gap"]) / abs(score["nash_return_total"]))


def run_rows(rows: list) -> list[dict]:
    """Flat CSV rows: one per run (or reference) and agent, plus the total."""
    flat = []
    for r in rows:
        s = r["score"]
        if s is None:
            continue
        br = r.get("best_response_gap")
        for k, a in enumerate(list(s["agents"]) + ["total"]):
            tot = a == "total"
            flat.append(
                dict(
                    env=r["env"],
                    algo=r["algo"],
                    sharing=r["sharing"],
                    seed=r["seed"],
                    budget=r["budget"],
                    agent=a,
                    return_mean=s["return_total"] if tot else s["return_mean"][k],
                    return_se=s["return_total_se"] if tot else s["return_se"][k],
                    regret=s["regret_total"] if tot else s["regret"][k],
                    normalised=s["normalised_total"] if tot else s["normalised"][k],
                    normalised_se=s["normalised_total_se"] if tot else s["normalised_se"][k],
                    nash_gap_relative=(
                        None
                        if s["nash_gap_relative"] is None
                        else summed_nash_gap(s)
                        if tot
                        else s["nash_gap_relative"][k]
                    ),
                    fit_residual=s["fit_residual"],
                    env_steps_per_s=r.get("env_steps_per_s"),
                    br_gain_relative=br["relative"] if br and br["agent"] == a else None,
                )
            )
    return flat


def reference_summary(refs: list) -> list[dict]:
    """Per (env, reference): summed normalised score and regret with +- 1.96 SE over the evaluation
    episodes, the summed Nash gap of the affine fit relative to |J_Nash| (linear envs), and notes."""
    out = []
    for r in refs:
        s = r["score"]
        row = {"env": r["env"], "method": r["algo"], "error": r.get("error", "")}
        if s is not None:
            n, n_se, g, g_se = (
                s["normalised_total"],
                s["normalised_total_se"],
                s["regret_total"],
                s["regret_total_se"],
            )
            row.update(
                normalised=n,
                normalised_se=n_se,
                normalised_ci95=[n - 1.96 * n_se, n + 1.96 * n_se],
                regret=g,
                regret_se=g_se,
                regret_ci95=[g - 1.96 * g_se, g + 1.96 * g_se],
                nash_gap_relative=summed_nash_gap(s),
                exact_references=s["exact_references"],
                n_episodes=s["n_episodes"],
            )
        row.update({k: v for k, v in (r.get("expert") or {}).items()})
        out.append(row)
    return out


def _certificates(runs: list, reps: int) -> dict:
    """IQM over runs (95% bootstrap CI) of the summed Nash gap of the affine fit relative to
    |sum J_Nash| (linear envs) and of the worst agent's relative regret: what the summed regret can
    hide in a general-sum game (some players better off than at Nash, others worse)."""
    out: dict = {}
    gaps = [g for g in (summed_nash_gap(r["score"]) for r in runs) if g is not None]
    if runs and len(gaps) == len(runs):
        lo, hi = _ci(np.array(gaps), reps)
        out.update(nash_gap=iqm(gaps), nash_gap_lo=lo, nash_gap_hi=hi)
    if runs:
        worst = [float(np.max(r["score"]["regret"])) for r in runs]
        lo, hi = _ci(np.array(worst), reps)
        out.update(
            worst_agent_regret=iqm(worst), worst_agent_regret_lo=lo, worst_agent_regret_hi=hi
        )
    return out


def _headline(cfg: Config, agg: dict, rows: list | None = None) -> dict:
    """The results table: per env, the learned methods (IQM over seeds, 95% bootstrap CI, with the
    median training throughput and wall time of their runs) and the references (one evaluation,
    +- 1.96 SE)."""
    speed: dict = {}
    for r in rows or []:
        speed.setdefault((r["env"], f"{r['algo']}-{r['sharing']}"), []).append(r)
    table = []
    by = {(r["env"], r["method"], r["metric"]): r for r in agg["per_env"]}
    for env in cfg.envs:
        for (e, m, metric), r in by.items():
            if e != env or metric != "normalised_total":
                continue
            g = by[(e, m, "regret_total")]
            mine = speed.get((e, m), [])
            extra = _certificates(mine, cfg.bootstrap_reps)
            table.append(
                {
                    **extra,
                    "env": env,
                    "method": m,
                    "runs": r["runs"],
                    "normalised": r["iqm"],
                    "normalised_lo": r["ci95"][0],
                    "normalised_hi": r["ci95"][1],
                    "regret": g["iqm"],
                    "regret_lo": g["ci95"][0],
                    "regret_hi": g["ci95"][1],
                    "interval": "IQM, bootstrap over seeds",
                    "budget": mine[0]["budget"] if mine else None,
                    "env_steps_per_s": float(np.median([x["env_steps_per_s"] for x in mine]))
                    if mine
                    else None,
                    "train_seconds": float(np.median([x["train_seconds"] for x in mine]))
                    if mine
                    else None,
                }
            )
        for r in agg["references"]:
            if r["env"] != env:
                continue
            if "normalised" not in r:
                table.append({"env": env, "method": r["method"], "runs": 0, "error": r["error"]})
                continue
            table.append(
                {
                    "env": env,
                    "method": r["method"],
                    "runs": 1,
                    "normalised": r["normalised"],
                    "normalised_lo": r["normalised_ci95"][0],
                    "normalised_hi": r["normalised_ci95"][1],
                    "regret": r["regret"],
                    "regret_lo": r["regret_ci95"][0],
                    "regret_hi": r["regret_ci95"][1],
                    "interval": "+- 1.96 SE over episodes",
                }
            )
    return {
        "table": table,
        "backend": agg["backend"],
        "eval_episodes": cfg.eval_episodes,
        "eval_entropy": cfg.eval_entropy,
    }


def run(cfg: Config) -> Result:
    """Run (or resume) the training sweep and the reference rows, then aggregate.

    Writes only the sweeps' resumable state in ``cfg.out`` (``runs.jsonl``, ``references.jsonl``,
    ``models/``); the tables and figures are :func:`write_files` and :func:`make_figures`.
    """
    from baselines.sweep import run_sweep

    out = Path(cfg.out)
    if cfg.report_only:
        rows, refs = (
            finished(cells_of(cfg), out / "runs.jsonl"),
            finished(reference_cells(cfg), out / "references.jsonl"),
        )
    else:
        rows = run_sweep(
            train_cell,
            cells_of(cfg),
            out / "runs.jsonl",
            executor=cfg.executor,
            max_workers=cfg.workers,
            address=cfg.address,
            progress=cfg.progress,
            desc="rl runs",
        )
        refs = run_sweep(
            reference_cell,
            reference_cells(cfg),
            out / "references.jsonl",
            executor=cfg.executor,
            max_workers=cfg.workers,
            address=cfg.address,
            progress=cfg.progress,
            desc="references",
        )
    agg = (
        aggregate(rows, reps=cfg.bootstrap_reps)
        if rows
        else {
            "backend": "none (no runs)",
            "per_env": [],
            "linear": {},
            "profiles": {},
            "probability_of_improvement": None,
        }
    )
    agg["references"] = reference_summary(refs)
    agg["cells"] = {
        "runs_finished": len(rows),
        "runs_planned": len(cells_of(cfg)),
        "references_finished": len(refs),
        "references_planned": len(reference_cells(cfg)),
    }
    return Result(cfg, rows, refs, agg, _headline(cfg, agg, rows))


def finished(cells: list, path) -> list[dict]:
    """The results of the ``cells`` already in the sweep file ``path``, in the cells' order (no training)."""
    from baselines.sweep import cell_key, load_rows

    done = load_rows(path) if Path(path).is_file() else {}
    return [done[k]["result"] for k in map(cell_key, cells) if k in done]


def _metadata(cfg: Config, command: str | None = None) -> dict:
    from baselines.results import run_metadata

    return run_metadata(
        cfg,
        seeds={
            "training": list(range(cfg.seed, cfg.seed + cfg.seeds)),
            "evaluation": f"SeedSequence({cfg.eval_entropy}), {cfg.eval_episodes} children",
            "expert_demonstrations": f"{cfg.seed} + e, e < {cfg.expert_demos}",
        },
        command=command,
    )


def make_figures(result: Result, out) -> dict:
    """``curves.png``, ``profiles.png`` and ``iqm.png`` in ``out`` (none without learned runs); {name: path}."""
    out = Path(out)
    if not result.runs:
        return {}
    return {
        "curves": plot_curves(
            result.runs, out / "curves.png", reps=min(result.config.bootstrap_reps, 500)
        ),
        "profiles": plot_profiles(result.aggregate, out / "profiles.png"),
        "iqm": plot_iqm(result.aggregate, out / "iqm.png"),
    }


def write_files(result: Result, out) -> dict:
    """``runs.csv`` (runs and references) and ``aggregate.json`` (with ``headline``) in ``out``; {name: path}."""
    from baselines.results import write_csv, write_json

    out = Path(out)
    meta = _metadata(result.config)
    return {
        "runs_csv": write_csv(out / "runs.csv", run_rows(result.runs + result.references), meta),
        "aggregate": write_json(
            out / "aggregate.json", {"headline": result.headline, **result.aggregate}, meta
        ),
    }


def _interval(v, lo, hi) -> str:
    return f"{v:9.4f} [{lo:.4f}, {hi:.4f}]"


def headline(h: dict) -> str:
    """The results table as printed lines: IQM normalised score and regret per env and method,
    the reference rows beside them."""
    lines = [
        f"{'env':22s} {'method':16s} {'runs':>4s}  {'IQM normalised [95% CI]':30s} {'IQM regret [95% CI]':30s}"
    ]
    for r in h["table"]:
        if "normalised" not in r:
            lines.append(
                f"{r['env']:22s} {r['method']:16s} {r['runs']:>4}  not available: {r['error']}"
            )
            continue
        lines.append(
            f"{r['env']:22s} {r['method']:16s} {r['runs']:>4}  "
            f"{_interval(r['normalised'], r['normalised_lo'], r['normalised_hi']):30s} "
            f"{_interval(r['regret'], r['regret_lo'], r['regret_hi']):30s}"
        )
    lines.append(
        f"learned: IQM over training seeds, stratified bootstrap ({h['backend']}); references (Nash, "
        f"expert): one evaluation, +- 1.96 SE; {h['eval_episodes']} evaluation episodes, "
        f"SeedSequence({h['eval_entropy']})"
    )
    return "\n".join(lines)


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


def main(argv=None) -> dict:
    """Parse ``argv``; with ``--measure`` measure the throughput (``throughput.json``), otherwise
    run, write the files and figures and print the results table.  Returns the headline numbers
    (or the throughput rows) with ``files``: {name: path}."""
    cfg = parse_args(argv)
    if cfg.measure:
        from baselines.results import write_json

        rows = measure_throughput(cfg.envs, cfg.algos, n_copies=cfg.n_copies, sharing=cfg.sharing)
        path = write_json(Path(cfg.out) / "throughput.json", {"rows": rows}, _metadata(cfg))
        return {"throughput": rows, "files": {"throughput": str(path)}}
    from baselines.experiments import run_main

    return run_main(sys.modules[__name__], argv)


if __name__ == "__main__":
    main()
