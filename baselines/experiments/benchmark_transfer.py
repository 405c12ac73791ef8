"""Transfer: the inverse-LQG expert vs PPO agents, all built on the nominal world, evaluated on
perturbed worlds.

    python -m baselines.experiments.benchmark_transfer            # default (~15 min on 2 cores)
    python -m baselines.experiments.benchmark_transfer --quick    # smoke test (~1-2 min)

On the nominal world the expert identifies costs theta_hat from demonstrations of the
equilibrium (:meth:`baselines.expert.InverseLQGExpert.from_demonstrations`), and PPO trains one
policy per agent against equilibrium opponents (:func:`baselines.sb3_agents.train_per_agent`).
Then, on each perturbed world, every method plays as a profile (all agents):

* ``equilibrium``        -- NE(A', B', theta_E): the true costs re-solved on the perturbed
  dynamics (the reference the paper's Definition 2 compares with);
* ``expert_transfer``    -- NE(A', B', theta_hat): the identified costs re-solved on the perturbed
  dynamics (the paper's transfer, Section III);
* ``expert_fixed``       -- NE(A, B, theta_hat): the expert's nominal policy, unchanged;
* ``ppo``                -- the PPO agents trained on the nominal world, unchanged.

Worlds (``--parts``):

* ``linear``: the paper's linear-Gaussian game (Section IV.A, unconstrained) under
  ``DynamicsPerturbation`` (uniform, parts AB) over an epsilon grid, ``--realisations`` seeds each;
* ``intersection``: the linear intersection game under the same epsilon grid, plus the nonlinear
  (RK4) and highway-env worlds of the same cars (where the model mismatch is the perturbation);
* ``robots``: the JetBots trained on the lab floor, evaluated on each surface (``SurfaceSwitch``,
  the paper's Table I epsilon).

Returns are summed over agents, on the env's true reward (for the intersection worlds the LQ
reward, minus the game's stage cost of the deviation from the reference, comparable across the
three worlds).  Strategy profiles on linear worlds are evaluated exactly (-expected_costs), PPO
and every nonlinear world by Monte Carlo (``--episodes`` episodes, common seeds).  Degradation
is the return on the perturbed world minus the return on the nominal world.  For the linear
worlds the exact cost value perturbation of Definition 2
(:func:`~ilqg_envs.core.transfer.cost_value_perturbation`, summed, eq. (16))
is reported too.

Writes ``transfer.csv``, ``transfer.json``, ``transfer_degradation.png`` (degradation against
epsilon per method), ``transfer_worlds.png`` (surfaces and intersection worlds) and
``transfer_training_curves.png`` to ``--out`` (default ``results/baselines``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.expert import InverseLQGExpert
from baselines.metrics import mean_se, run_episodes
from baselines.results import run_metadata, write_csv, write_json
from baselines.sb3_agents import joint_policy, read_training_curve, train_per_agent
from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.transfer import cost_value_perturbation
from ilqg_envs.wrappers import (
    DynamicsPerturbation,
    StrategyPolicy,
    SurfaceSwitch,
    equilibrium_strategy,
    game_view,
)

METHODS = ("equilibrium", "expert_transfer", "expert_fixed", "ppo")
PARTS = ("linear", "intersection", "robots")


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in every result file)."""

    QUICK: ClassVar[dict] = dict(
        timesteps=1024,
        epsilons=(0.0, 0.1),
        realisations=1,
        nonlinear_realisations=1,
        episodes=4,
        demo_episodes=16,
    )
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/baselines", "output folder")
    seed: int = param(0, "training seed", min=0)
    parts: tuple[str, ...] = param(PARTS, "which worlds (comma-separated)", choices=PARTS)
    timesteps: int = param(100_000, "PPO steps per agent", min=1)
    epsilons: tuple[float, ...] = param(
        (0.0, 0.01, 0.02, 0.05, 0.1, 0.2), "epsilon grid (0 is always added)", min=0.0
    )
    realisations: int = param(10, "perturbation seeds per epsilon", min=1)
    nonlinear_realisations: int = param(
        4, "perturbation seeds per epsilon on the nonlinear intersection", min=1
    )
    episodes: int = param(100, "Monte-Carlo episodes per evaluation", min=2)
    demo_episodes: int = param(60, "demonstration episodes of the identification", min=1)

    def check(self) -> None:
        if 0.0 not in self.epsilons:
            object.__setattr__(self, "epsilons", (0.0,) + tuple(self.epsilons))


def parse(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


EVAL_SEED, DEMO_SEED = 10_000, 50_000


def mc_total(env, policy, n):
    """(mean, se) of the summed return over ``n`` episodes from EVAL_SEED, and the episodes."""
    ep = run_episodes(env, policy, n, EVAL_SEED)
    m, se = mean_se(ep.returns.sum(axis=1))
    return float(m), float(se), ep


def collisions(ep) -> float:
    """Fraction of episodes in which some car ever came within the collision distance (intersection worlds)."""
    return float(
        np.mean([any(i.get("collision", False) for i in inf.values()) for inf in ep.infos])
    )


class Part:
    """One nominal world: its expert and PPO agents."""

    def __init__(self, name, env_fn, args, out, bar):
        self.name, self.env_fn, self.args, self.out = name, env_fn, args, out
        env = env_fn()
        self.agents = list(env.possible_agents)
        t0 = time.perf_counter()
        self.expert = InverseLQGExpert.from_demonstrations(
            env, n_episodes=args.demo_episodes, seed=DEMO_SEED
        )
        self.ident_seconds = time.perf_counter() - t0
        bar.set_postfix_str(f"{name}: PPO")
        t0 = time.perf_counter()
        self.models = train_per_agent(
            env_fn,
            "PPO",
            args.timesteps,
            seed=args.seed,
            n_envs=4,
            log_dir=out / "logs" / f"transfer_{name}",
            save_dir=out / "models" / f"transfer_{name}",
        )
        self.train_seconds = time.perf_counter() - t0
        self.ppo = joint_policy(self.models)

    def identification(self) -> dict:
        i = self.expert.identification
        return {
            "success": bool(i.success),
            "max_qp_residual": i.max_qp_residual,
            "estimate_relative_residual": float(self.expert.estimate.relative_residual.max()),
            "identify_seconds": round(self.ident_seconds, 2),
            "ppo_train_seconds": round(self.train_seconds, 2),
        }

    def evaluate(self, env, exact: bool, extra: dict) -> list[dict]:
        """One row per method on ``env`` (a perturbed or other world of this part)."""
        view = game_view(env)
        # the world's game: its true costs on its (perturbed) dynamics (a perturbed nonlinear world keeps its
        # nominal env.game; its perturbed linearisation is the wrapper's perturbed_game)
        truth = getattr(env, "perturbed_game", None)
        if truth is None:
            truth = env.unwrapped.game
        strategies = {
            "equilibrium": equilibrium_strategy(truth),
            "expert_transfer": self.expert.transfer(env).strategy,
            "expert_fixed": self.expert.strategy,
        }
        rows = []
        for method in METHODS:
            row = dict(part=self.name, method=method, **extra)
            if method != "ppo" and exact:
                row.update(
                    return_mean=float(-expected_costs(truth, strategies[method]).sum()),
                    return_se=0.0,
                    evaluation="exact",
                )
            else:
                pol = self.ppo if method == "ppo" else StrategyPolicy(view, strategies[method])
                m, se, ep = mc_total(env, pol, self.args.episodes)
                row.update(
                    return_mean=m, return_se=se, evaluation=f"monte_carlo_{self.args.episodes}"
                )
                if "collision" in ep.infos[0].get(self.agents[0], {}):
                    row["collision_fraction"] = collisions(ep)
            rows.append(row)
        return rows


def epsilon_grid(part: Part, args, bar, world: str, make_env=None, realisations=None) -> list[dict]:
    """The methods on DynamicsPerturbation(world, eps, seed=r); exact on linear worlds, else Monte Carlo."""
    rows = []
    if make_env is None:
        make_env = part.env_fn
    exact = make_env is part.env_fn
    nominal_game = part.env_fn().game
    for eps in args.epsilons:
        seeds = (
            [0] if eps == 0 else range(args.realisations if realisations is None else realisations)
        )
        for r in seeds:
            env = DynamicsPerturbation(make_env(), eps, seed=int(r))
            cvp = cost_value_perturbation(
                nominal_game, part.expert.game.costs, env.perturbed_dynamics
            )
            extra = dict(
                world=world,
                epsilon=eps,
                realisation=int(r),
                dynamics_epsilon=env.perturbation["dynamics_epsilon"],
                cost_value_perturbation=cvp.total,
            )
            rows += part.evaluate(env, exact=exact, extra=extra)
            bar.update(1)
    return rows


#: worlds without an epsilon grid, and the nominal world their degradation is measured against
REFERENCE_WORLD = {
    "intersection_highway": "intersection_linear",
    "lab_floor": "lab_floor",
    "paper": "lab_floor",
    "fabric": "lab_floor",
    "wet_floor": "lab_floor",
}


def add_degradation(rows: list[dict]) -> None:
    """degradation = return - the same method's return on the nominal world (eps = 0, or REFERENCE_WORLD)."""
    nominal = {
        (r["part"], r["world"], r["method"]): r["return_mean"]
        for r in rows
        if r["epsilon"] == 0.0 or r["world"] == "lab_floor"
    }
    for r in rows:
        world = (
            r["world"] if r["epsilon"] is not None else REFERENCE_WORLD.get(r["world"], r["world"])
        )
        key = (r["part"], world, r["method"])
        if key in nominal:
            r["degradation"] = r["return_mean"] - nominal[key]


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`run` computed: one row per (part, world, epsilon, realisation, method), the parts
    (expert and PPO agents) and the worlds skipped with the reason."""

    config: Config
    rows: list
    parts: dict
    skipped: dict
    seeds: dict


def run(args: Config) -> Result:
    """Identify and train on every nominal world, evaluate every method on every world (SB3 logs and
    models are written under ``args.out``)."""
    import torch
    from tqdm import tqdm

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_grid = 1 + (len(args.epsilons) - 1) * args.realisations
    n_nl = 1 + (len(args.epsilons) - 1) * args.nonlinear_realisations
    total = sum(
        {"linear": n_grid, "intersection": n_grid + n_nl + 1, "robots": 4}[p] for p in args.parts
    )
    bar = tqdm(total=total, desc="transfer", unit="world", disable=not args.progress)
    rows, parts, skipped = [], {}, {}

    if "linear" in args.parts:
        from ilqg_envs.envs import make_paper_linear_env

        part = Part("linear", lambda: make_paper_linear_env(constrained=False), args, out, bar)
        parts["linear"] = part
        rows += epsilon_grid(part, args, bar, "linear")

    if "intersection" in args.parts:
        from ilqg_envs.envs.intersection_env import (
            IntersectionNonlinearEnv,
            make_intersection_linear_env,
        )

        part = Part("intersection", make_intersection_linear_env, args, out, bar)
        parts["intersection"] = part
        rows += epsilon_grid(part, args, bar, "intersection_linear")
        rows += epsilon_grid(
            part,
            args,
            bar,
            "intersection_nonlinear",
            lambda: IntersectionNonlinearEnv(reward="lq"),
            args.nonlinear_realisations,
        )
        try:
            from ilqg_envs.envs.highway_intersection import HighwayIntersectionEnv

            rows += part.evaluate(
                HighwayIntersectionEnv(reward="lq"),
                exact=False,
                extra=dict(world="intersection_highway", epsilon=None),
            )
        except ImportError as e:
            skipped["intersection_highway"] = f"{type(e).__name__}: {e}"
        bar.update(1)

    if "robots" in args.parts:
        from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv
        from ilqg_envs.scenarios.unicycle import SURFACES

        part = Part("robots", UnicycleRobotsEnv, args, out, bar)
        parts["robots"] = part
        for surface in SURFACES:
            env = SurfaceSwitch(UnicycleRobotsEnv(), surface)
            rows += part.evaluate(
                env,
                exact=False,
                extra=dict(
                    world=surface,
                    epsilon=None,
                    dynamics_epsilon=env.perturbation["dynamics_epsilon"],
                ),
            )
            bar.update(1)
    bar.close()
    add_degradation(rows)
    seeds = {
        "train": args.seed,
        "evaluation": EVAL_SEED,
        "demonstrations": DEMO_SEED,
        "perturbations": "realisation index r = 0..realisations-1",
    }
    return Result(args, rows, parts, skipped, seeds)


def write_files(result: Result, out) -> dict:
    """``transfer.csv`` and ``transfer.json`` with the run's metadata; {name: path}."""
    out = Path(out)
    meta = run_metadata(result.config, seeds=result.seeds)
    keys = sorted({k for r in result.rows for k in r})
    return {
        "csv": write_csv(
            out / "transfer.csv", [{k: r.get(k) for k in keys} for r in result.rows], meta
        ),
        "json": write_json(
            out / "transfer.json",
            {
                "rows": result.rows,
                "skipped": result.skipped,
                "identification": {k: p.identification() for k, p in result.parts.items()},
            },
            meta,
        ),
    }


def make_figures(result: Result, out) -> None:
    """``transfer_degradation.png``, ``transfer_worlds.png``, ``transfer_training_curves.png``."""
    plot(Path(out), result.rows, result.parts, result.config)


def summary(rows, parts, skipped):
    by = {}
    for r in rows:
        key = (r["part"], r["world"], r["epsilon"], r["method"])
        by.setdefault(key, []).append(r)
    print(
        f"{'part':13s} {'world':24s} {'eps':>6s} {'method':16s} {'return':>10s} {'degradation':>12s} {'cvp':>10s}"
    )
    for (part, world, eps, method), rs in by.items():
        ret = np.mean([r["return_mean"] for r in rs])
        deg = np.mean([r.get("degradation", np.nan) for r in rs])
        cvp = np.mean([r.get("cost_value_perturbation", np.nan) for r in rs])
        e = "" if eps is None else f"{eps:g}"
        print(f"{part:13s} {world:24s} {e:>6s} {method:16s} {ret:10.3f} {deg:12.3f} {cvp:10.4f}")
    for k, p in parts.items():
        print(f"{k}: identification {p.identification()}")
    for k, v in skipped.items():
        print(f"skipped {k}: {v}")


def plot(out, rows, parts, args):
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    grid = [
        (p, w)
        for p, w in (
            ("linear", "linear"),
            ("intersection", "intersection_linear"),
            ("intersection", "intersection_nonlinear"),
        )
        if p in parts
    ]
    if grid:
        fig, axes = plt.subplots(1, len(grid), figsize=(5.2 * len(grid), 3.8), squeeze=False)
        for ax, (part, world) in zip(axes[0], grid):
            for method in METHODS:
                rs = [
                    r
                    for r in rows
                    if r["part"] == part and r["world"] == world and r["method"] == method
                ]
                eps = sorted({r["epsilon"] for r in rs})
                m = [np.mean([r["degradation"] for r in rs if r["epsilon"] == e]) for e in eps]
                s = [np.std([r["degradation"] for r in rs if r["epsilon"] == e]) for e in eps]
                ax.errorbar(eps, m, yerr=s, marker="o", ms=3, capsize=2, label=method)
            ax.set_xscale(
                "symlog",
                linthresh=min(e for e in args.epsilons if e > 0) if len(args.epsilons) > 1 else 1,
            )
            ax.set_yscale("symlog", linthresh=1.0)
            ax.set_xlabel("epsilon (uniform entrywise perturbation of A, B)")
            ax.set_ylabel("summed return - nominal (mean +- sd)")
            ax.set_title(f"{world}: degradation vs epsilon", fontsize=9)
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=8)
        save_figure(fig, out / "transfer_degradation.png")

    panels = []
    if "intersection" in parts:
        prow = [
            r
            for r in rows
            if r["part"] == "intersection" and (r["epsilon"] == 0.0 or r["epsilon"] is None)
        ]
        panels.append(("intersection: linear game vs nonlinear worlds (LQ reward)", prow))
    if "robots" in parts:
        panels.append(
            (
                "robots: trained on the lab floor, run on each surface",
                [r for r in rows if r["part"] == "robots"],
            )
        )
    if panels:
        fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 3.8), squeeze=False)
        width = 0.8 / len(METHODS)
        for ax, (title, prow) in zip(axes[0], panels):
            worlds = list(dict.fromkeys(r["world"] for r in prow))
            x = np.arange(len(worlds))
            for j, method in enumerate(METHODS):
                pick = [
                    next((r for r in prow if r["world"] == w and r["method"] == method), None)
                    for w in worlds
                ]
                ax.bar(
                    x + j * width,
                    [np.nan if r is None else r["return_mean"] for r in pick],
                    width,
                    yerr=[0 if r is None else 2 * r["return_se"] for r in pick],
                    label=method,
                    capsize=2,
                )
            ax.set_xticks(x + 0.4 - width / 2)
            ax.set_xticklabels(worlds, rotation=15, fontsize=8)
            ax.set_yscale("symlog", linthresh=1.0)
            ax.set_ylabel("summed return (+-2 se)")
            ax.set_title(title, fontsize=9)
            ax.grid(alpha=0.3, axis="y")
        axes[0][0].legend(fontsize=8)
        save_figure(fig, out / "transfer_worlds.png")

    fig, axes = plt.subplots(
        1, max(1, len(parts)), figsize=(4.6 * max(1, len(parts)), 3.4), squeeze=False
    )
    for ax, (name, part) in zip(axes[0], parts.items()):
        for agent, tm in part.models.items():
            try:
                ts, rew = read_training_curve(tm.log_dir)
            except Exception:  # noqa: BLE001 - a missing log only loses a curve
                continue
            ax.plot(ts, rew, label=agent)
        ax.set_title(f"PPO training ({name}, vs equilibrium)")
        ax.set_xlabel("learner steps")
        ax.set_ylabel("rollout/ep_rew_mean")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_figure(fig, out / "transfer_training_curves.png")


def main(argv=None) -> list:
    """Parse ``argv``, run, write the files and figures, print the summary; returns the rows."""
    cfg = parse(argv)
    result = run(cfg)
    write_files(result, cfg.out)
    make_figures(result, cfg.out)
    summary(result.rows, result.parts, result.skipped)
    return result.rows


if __name__ == "__main__":
    main()
