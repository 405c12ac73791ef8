"""Benchmark of the transferability math (ilqg_envs.core.transfer): median wall time of repeated runs.

    python -m baselines.experiments.bench_transfer [--json docs/results/bench/bench_transfer.json]
    python -m baselines.experiments.bench_transfer --quick    # tiny sizes (smoke test)

Measures, per game: one perturbation of the dynamics and of the costs, one exact cost value
perturbation (two Nash solves + two exact evaluations), the bound, and a Fig.-5-like sweep
(n_eps epsilons x n_real noise realisations).
"""

from __future__ import annotations

import timeit
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from baselines.bench import blas_threads, report
from baselines.config import BenchConfig, param
from ilqg_envs.core.transfer import (
    cost_value_perturbation,
    perturb_costs,
    perturb_dynamics,
    transfer_bound,
)
from ilqg_envs.scenarios import paper_linear_game, random_game


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    return float(np.median(timeit.repeat(fn, number=1, repeat=repeats)))


def sweep(game, epsilons, n_real):
    for eps in epsilons:
        for r in range(n_real):
            d = perturb_dynamics(game.dynamics, eps, seed=2 * r)
            c = perturb_costs(game.costs, eps, seed=2 * r + 1).costs
            cost_value_perturbation(game, c, d)


@dataclass(frozen=True)
class Config(BenchConfig):
    QUICK: ClassVar[dict] = dict(repeats=3)
    DESCRIPTION: ClassVar[str] = __doc__

    repeats: int = param(20, "timed repetitions per measurement (the median is reported)", min=1)


def main(argv=None) -> dict:
    """Parse ``argv``, measure, print the table; returns {label: value} (also written with --json)."""
    cfg = Config.from_argv(argv)
    with blas_threads(cfg.blas_threads):
        return _measure(cfg)


def _measure(cfg: Config) -> dict:
    repeats = cfg.repeats
    games = {
        "paper linear (N=3, n=3, T=20)": paper_linear_game(constrained=False),
        "random (N=3, n=12, T=50)": random_game(3, 12, 2, 50, seed=0),
    }
    if cfg.quick:
        games = {"paper linear (N=3, n=3, T=5)": paper_linear_game(constrained=False, horizon=5)}
    n_eps, n_real = (2, 2) if cfg.quick else (10, 30)
    res = {}
    for name, g in games.items():
        d = perturb_dynamics(g.dynamics, 1e-2, seed=0)
        c = perturb_costs(g.costs, 1e-2, seed=1).costs
        res[f"{name}: perturb dynamics and costs [ms]"] = 1e3 * median_time(
            lambda: (
                perturb_dynamics(g.dynamics, 1e-2, seed=0),
                perturb_costs(g.costs, 1e-2, seed=1),
            ),
            repeats,
        )
        res[f"{name}: cost value perturbation [ms]"] = 1e3 * median_time(
            lambda: cost_value_perturbation(g, c, d), repeats
        )
        res[f"{name}: transfer bound [ms]"] = 1e3 * median_time(
            lambda: transfer_bound(g, None, 1e-2), repeats
        )
        eps = np.geomspace(1e-3, 0.2, n_eps)
        res[f"{name}: sweep {n_eps} epsilons x {n_real} realisations [s]"] = median_time(
            lambda: sweep(g, eps, n_real), max(1, repeats // 10)
        )
    return report("transferability benchmark", res, cfg)


if __name__ == "__main__":
    main()
