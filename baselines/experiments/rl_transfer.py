"""Transfer with the RL benchmark's statistics: the learned agents and the inverse-LQG expert, all
built on the nominal world, scored on perturbed worlds (issue 12, section 4).

    python -m baselines.experiments.rl_transfer --source docs/rl-benchmark/full --out docs/rl-benchmark/transfer
    python -m baselines.experiments.rl_transfer --quick --source results/rl_benchmark   # after rl_benchmark --quick

Worlds:

* the linear games (``LinearGaussian``, ``RandomLQGame``, ``IntersectionLinear``) under
  :class:`~ilqg_envs.wrappers.DynamicsPerturbation` (uniform, A and B) over ``--epsilons``,
  ``--draws`` perturbation seeds per epsilon (one world at epsilon 0);
* the robots (``UnicycleRobots``) on every floor surface (:class:`~ilqg_envs.wrappers.SurfaceSwitch`).

Methods on each world (all agents play the method):

* ``equilibrium``: the true costs re-solved on the world (score 1 by definition on the linear
  worlds: the reference);
* ``expert_transfer``: the costs the expert identified on the nominal world, re-solved on the world
  (the paper's transfer);
* ``expert_fixed``: the expert's nominal policy, unchanged;
* every learned method of the source benchmark (``PPO-shared``, ``SAC-independent``, ...), each
  training seed's saved models unchanged.

Scores are those of the benchmark (:func:`baselines.scores.score_policy`, the same evaluation
seeds): the normalised score of the summed return on *that* world, 1 at the world's own
equilibrium and 0 at its weak reference, and the relative regret against the world's equilibrium.
Strategies on linear worlds are scored exactly, everything else by Monte Carlo
(``--eval-episodes``).  The samples of a (env, epsilon, method) cell are the (perturbation draw x
training seed) pairs (the expert has one demonstration seed: draws only); they are aggregated like
the benchmark: interquartile mean with a 95% stratified-bootstrap interval.

Every world is one :func:`~baselines.sweep.run_sweep` cell (``worlds.jsonl`` in ``--out``,
resumable).  Outputs: ``transfer.csv`` (one row per world, method and seed), ``transfer.json``
(aggregates and provenance), ``transfer_scores.png`` (normalised score against epsilon, one panel
per env, and the robots per surface).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.stats import bootstrap_ci, iqm
from baselines.sweep import EXECUTORS
from ilqg_envs.errors import ConfigError

__all__ = [
    "LINEAR_WORLDS",
    "SURFACE_ENVS",
    "STRATEGY_METHODS",
    "Config",
    "learned_runs",
    "cells_of",
    "world_cell",
    "aggregate",
    "run",
    "plot",
    "main",
]

LINEAR_WORLDS = ("LinearGaussian", "RandomLQGame", "IntersectionLinear")
SURFACE_ENVS = ("UnicycleRobots",)
STRATEGY_METHODS = ("equilibrium", "expert_transfer", "expert_fixed")


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """The transfer evaluation's settings (recorded in every result file)."""

    QUICK: ClassVar[dict] = dict(
        epsilons=(0.1,),
        draws=2,
        expert_demos=20,
        executor="serial",
        envs=("LinearGaussian",),
        bootstrap_reps=200,
    )
    DESCRIPTION: ClassVar[str] = __doc__

    source: str = param(
        "docs/rl-benchmark/full", "output folder of rl_benchmark (its runs.jsonl and models/)"
    )
    out: str = param(
        "results/rl_transfer", "output folder (worlds.jsonl, transfer.csv, transfer.json, figure)"
    )
    envs: tuple[str, ...] = param(
        LINEAR_WORLDS + SURFACE_ENVS, "envs (comma-separated)", choices=LINEAR_WORLDS + SURFACE_ENVS
    )
    epsilons: tuple[float, ...] = param(
        (0.05, 0.2), "perturbation sizes of the linear worlds (epsilon 0 is always added)", min=0.0
    )
    draws: int = param(5, "perturbation seeds per epsilon", min=1)
    eval_episodes: int = param(100, "Monte Carlo episodes per evaluation (at least 100)", min=100)
    eval_entropy: int = param(20_261_215, "SeedSequence entropy of the evaluation seeds", min=0)
    expert_demos: int = param(
        200, "demonstration episodes of the expert on the nominal world", min=2
    )
    demo_seed: int = param(0, "the expert's demonstration seed (reset seeds demo_seed + e)", min=0)
    executor: str = param("process", "sweep executor", choices=EXECUTORS)
    workers: int = param(2, "worlds at once", min=1)
    bootstrap_reps: int = param(2000, "bootstrap resamples of the confidence intervals", min=1)


def learned_runs(source) -> list[dict]:
    """The finished runs of an rl_benchmark folder: [{env, method, seed, models}] (models: zip paths)."""
    from baselines.sweep import load_rows

    path = Path(source) / "runs.jsonl"
    if not path.is_file():
        raise ConfigError(
            f"source: expected an rl_benchmark output folder with runs.jsonl, found {str(source)!r} "
            "(run `ilqg reproduce rl-benchmark` or `python -m baselines.experiments.rl_benchmark` first)"
        )
    out = []
    for row in load_rows(path).values():
        r = row["result"]
        out.append(
            {
                "env": r["env"],
                "method": f"{r['algo']}-{r['sharing']}",
                "seed": int(r["seed"]),
                "models": list(r["models"]),
            }
        )
    return sorted(out, key=lambda r: (r["env"], r["method"], r["seed"]))


def _worlds(cfg: Config, env: str) -> list[dict]:
    if env in SURFACE_ENVS:
        from ilqg_envs.scenarios.unicycle import SURFACES

        return [{"world": "surface", "surface": s, "epsilon": None, "draw": 0} for s in SURFACES]
    eps = sorted(set((0.0,) + tuple(float(e) for e in cfg.epsilons)))
    return [
        {"world": "dynamics", "surface": None, "epsilon": e, "draw": d}
        for e in eps
        for d in (range(cfg.draws) if e > 0 else [0])
    ]


def cells_of(cfg: Config, runs: list | None = None) -> list[dict]:
    """One cell per (env, world): the learned runs (default: those of ``cfg.source``) on that env
    travel with it."""
    runs = learned_runs(cfg.source) if runs is None else runs
    cells = []
    for env in cfg.envs:
        mine = [r for r in runs if r["env"] == env]
        for w in _worlds(cfg, env):
            cells.append(
                {
                    "env": env,
                    **w,
                    "runs": mine,
                    "eval_episodes": cfg.eval_episodes,
                    "eval_entropy": cfg.eval_entropy,
                    "expert_demos": cfg.expert_demos,
                    "demo_seed": cfg.demo_seed,
                }
            )
    return cells


@cache
def _expert(env: str, demos: int, seed: int):
    """The inverse-LQG expert of an env's nominal world (one per process and env)."""
    from baselines.experiments.rl_benchmark import env_factory
    from baselines.expert import InverseLQGExpert

    return InverseLQGExpert.from_demonstrations(
        env_factory(env)(), n_episodes=demos, seed=seed, require_success=False
    )


def _world_env(cell: dict):
    from baselines.experiments.rl_benchmark import env_factory
    from ilqg_envs.wrappers import DynamicsPerturbation, SurfaceSwitch

    base = env_factory(cell["env"])()
    if cell["world"] == "surface":
        return SurfaceSwitch(base, cell["surface"])
    return DynamicsPerturbation(base, float(cell["epsilon"]), seed=int(cell["draw"]))


@lru_cache(maxsize=64)
def _learned_policy(models: tuple):
    """The joint policy of a run's model files, loaded once per process (every world of an env
    evaluates the same runs)."""
    from baselines.sb3_agents import TrainedModel, joint_policy

    loaded = [TrainedModel.load(p) for p in models]
    if len(loaded) == 1:
        return joint_policy(loaded[0])
    return joint_policy({a: m for m in loaded for a in m.agents})


def world_cell(cell: dict) -> dict:
    """Every method on one world -> {"world": ..., "rows": [per method and seed: scores]}."""
    from baselines.scores import exact_scores, score_policy
    from ilqg_envs.errors import InfeasibleConstraintsError, SolverError
    from ilqg_envs.wrappers import StrategyPolicy, equilibrium_strategy, game_view

    env = _world_env(cell)
    world = {k: cell[k] for k in ("env", "world", "surface", "epsilon", "draw")}
    world["dynamics_epsilon"] = float(env.perturbation["dynamics_epsilon"])
    linear = bool(getattr(env.unwrapped, "is_linear_game", False))
    n_ep, entropy = int(cell["eval_episodes"]), int(cell["eval_entropy"])
    view = game_view(env)
    rows = []

    def add(method, seed, score, error=""):
        rows.append(
            {
                **world,
                "method": method,
                "seed": seed,
                "error": error,
                "normalised": None if score is None else float(score.normalised_total),
                "regret": None if score is None else float(score.regret_total),
                "return": None if score is None else float(score.return_total),
                "return_se": None if score is None else float(score.return_total_se),
            }
        )

    expert = _expert(cell["env"], int(cell["expert_demos"]), int(cell["demo_seed"]))
    strategies = {
        "equilibrium": lambda: equilibrium_strategy(view.game),
        "expert_transfer": lambda: expert.transfer(env).strategy,
        "expert_fixed": lambda: expert.strategy,
    }
    for method, make in strategies.items():
        try:
            st = make()
        except (SolverError, InfeasibleConstraintsError) as e:
            add(method, None, None, f"{type(e).__name__}: {e}")
            continue
        score = (
            exact_scores(view.game, st, name=method)
            if linear
            else score_policy(
                env,
                StrategyPolicy(view, st),
                name=method,
                n_episodes=n_ep,
                entropy=entropy,
                fit_affine=False,
            )
        )
        add(method, None, score)
    for run in cell["runs"]:
        policy = _learned_policy(tuple(run["models"]))
        add(
            run["method"],
            run["seed"],
            score_policy(
                env, policy, name=run["method"], n_episodes=n_ep, entropy=entropy, fit_affine=False
            ),
        )
    return {"world": world, "rows": rows}


def aggregate(rows: list, reps: int = 2000) -> list[dict]:
    """Per (env, world kind, epsilon or surface, method): IQM of the normalised score and of the
    regret over the (draw x seed) samples, with 95% stratified-bootstrap intervals (one stratum)."""
    groups: dict = {}
    for r in rows:
        if r["normalised"] is None:
            continue
        key = (
            r["env"],
            r["world"],
            r["surface"] if r["world"] == "surface" else r["epsilon"],
            r["method"],
        )
        groups.setdefault(key, []).append(r)
    out = []
    for (env, kind, where, method), rs in groups.items():
        n = np.array([r["normalised"] for r in rs])
        g = np.array([r["regret"] for r in rs])
        _, lo, hi = bootstrap_ci(n, iqm, reps=reps)
        _, glo, ghi = bootstrap_ci(g, iqm, reps=reps)
        out.append(
            {
                "env": env,
                "world": kind,
                "where": where,
                "method": method,
                "samples": len(rs),
                "draws": len({r["draw"] for r in rs}),
                "seeds": len({r["seed"] for r in rs}),
                "iqm_normalised": iqm(n),
                "normalised_ci95": [lo, hi],
                "iqm_regret": iqm(g),
                "regret_ci95": [glo, ghi],
            }
        )
    return sorted(out, key=lambda a: (a["env"], a["method"], str(a["where"])))


def run(cfg: Config) -> dict:
    """Run (or resume) the world sweep; write transfer.csv, transfer.json and the figure."""
    from baselines.results import run_metadata, write_csv, write_json
    from baselines.sweep import run_sweep

    out = Path(cfg.out)
    runs = learned_runs(cfg.source)
    cells = cells_of(cfg, runs)
    results = run_sweep(
        world_cell,
        cells,
        out / "worlds.jsonl",
        executor=cfg.executor,
        max_workers=cfg.workers,
        progress=cfg.progress,
        desc="transfer worlds",
    )
    rows = [r for res in results for r in res["rows"]]
    agg = aggregate(rows, reps=cfg.bootstrap_reps)
    meta = run_metadata(
        cfg,
        seeds={
            "perturbations": f"DynamicsPerturbation(seed=draw), draw < {cfg.draws}",
            "evaluation": f"SeedSequence({cfg.eval_entropy}), {cfg.eval_episodes} children",
            "training": sorted({r["seed"] for r in runs}),
        },
    )
    files = {
        "csv": write_csv(out / "transfer.csv", rows, meta),
        "json": write_json(
            out / "transfer.json",
            {
                "headline": [
                    {
                        "env": a["env"],
                        "where": a["where"],
                        "method": a["method"],
                        "samples": a["samples"],
                        "iqm_normalised": a["iqm_normalised"],
                        "ci95_lo": a["normalised_ci95"][0],
                        "ci95_hi": a["normalised_ci95"][1],
                    }
                    for a in agg
                ],
                "aggregate": agg,
                "source": str(cfg.source),
            },
            meta,
        ),
    }
    files["figure"] = plot(agg, out / "transfer_scores.png")
    return {"aggregate": agg, "rows": rows, "files": {k: str(v) for k, v in files.items()}}


def plot(agg: list, path) -> Path:
    """Normalised score against epsilon per method (one panel per linear env, IQM and 95% band),
    and per surface for the robots."""
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    envs = list(dict.fromkeys(a["env"] for a in agg))
    every = list(dict.fromkeys(a["method"] for a in agg))
    color = {m: f"C{k % 10}" for k, m in enumerate(every)}  # one colour per method in every panel
    fig, axes = plt.subplots(
        1, max(1, len(envs)), figsize=(4.6 * max(1, len(envs)), 3.8), squeeze=False
    )
    for ax, env in zip(axes[0], envs):
        mine = [a for a in agg if a["env"] == env]
        methods = list(dict.fromkeys(a["method"] for a in mine))
        if mine and mine[0]["world"] == "surface":
            wheres = list(dict.fromkeys(a["where"] for a in mine))
            width = 0.8 / max(1, len(methods))
            for k, m in enumerate(methods):
                pts = {a["where"]: a for a in mine if a["method"] == m}
                xs = [j + k * width for j, w in enumerate(wheres) if w in pts]
                ys = [pts[w]["iqm_normalised"] for w in wheres if w in pts]
                err = np.array(
                    [
                        [
                            pts[w]["iqm_normalised"] - pts[w]["normalised_ci95"][0],
                            pts[w]["normalised_ci95"][1] - pts[w]["iqm_normalised"],
                        ]
                        for w in wheres
                        if w in pts
                    ]
                ).T
                ax.bar(xs, ys, width, yerr=err, label=m, capsize=2, color=color[m])
            ax.set_xticks([j + 0.4 - width / 2 for j in range(len(wheres))], wheres, rotation=20)
            ax.set_xlabel("floor surface")
            ax.set_yscale("symlog", linthresh=1.0)
        else:
            for m in methods:
                pts = sorted((a for a in mine if a["method"] == m), key=lambda a: a["where"])
                x = [a["where"] for a in pts]
                ax.plot(x, [a["iqm_normalised"] for a in pts], marker="o", label=m, color=color[m])
                ax.fill_between(
                    x,
                    [a["normalised_ci95"][0] for a in pts],
                    [a["normalised_ci95"][1] for a in pts],
                    alpha=0.2,
                    color=color[m],
                )
            ax.set_xlabel("perturbation size epsilon")
        ax.set_title(env)
        ax.set_ylabel("normalised score (world's Nash = 1)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    return save_figure(fig, path)


def main(argv=None) -> dict:
    cfg = Config.from_argv(argv)
    res = run(cfg)
    for a in res["aggregate"]:
        lo, hi = a["normalised_ci95"]
        print(
            f"{a['env']:20s} {str(a['where']):10s} {a['method']:18s} n={a['samples']:3d}  "
            f"IQM normalised {a['iqm_normalised']:8.4f} [{lo:.4f}, {hi:.4f}]"
        )
    print(json.dumps(res["files"]))
    return res


if __name__ == "__main__":
    main()
