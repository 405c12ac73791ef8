"""Benchmark of the transferability math (ilqg_envs.core.transfer): median wall time of repeated runs.

    .venv/bin/python scripts/bench_transfer.py            # full sizes
    .venv/bin/python scripts/bench_transfer.py --quick    # tiny sizes (smoke test)

Measures, per game: one perturbation of the dynamics and of the costs, one exact cost value
perturbation (two Nash solves + two exact evaluations), the bound, and a Fig.-5-like sweep
(n_eps epsilons x n_real noise realisations).
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np

from ilqg_envs.core.transfer import cost_value_perturbation, perturb_costs, perturb_dynamics, transfer_bound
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


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny sizes and few repeats (smoke test)")
    p.add_argument("--repeats", type=int, default=None, help="repeats per measurement (default 20, quick 3)")
    args = p.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 20)
    games = {
        "paper linear (N=3, n=3, T=20)": paper_linear_game(constrained=False),
        "random (N=3, n=12, T=50)": random_game(3, 12, 2, 50, seed=0),
    }
    if args.quick:
        games = {"paper linear (N=3, n=3, T=5)": paper_linear_game(constrained=False, horizon=5)}
    n_eps, n_real = (2, 2) if args.quick else (10, 30)
    print(f"median of {repeats} runs; sweep = {n_eps} epsilons x {n_real} realisations")
    print(f"{'game':32s} {'perturb (ms)':>13s} {'cost value pert. (ms)':>22s} {'bound (ms)':>11s} {'sweep (s)':>10s}")
    for name, g in games.items():
        d = perturb_dynamics(g.dynamics, 1e-2, seed=0)
        c = perturb_costs(g.costs, 1e-2, seed=1).costs
        t_pert = median_time(
            lambda: (perturb_dynamics(g.dynamics, 1e-2, seed=0), perturb_costs(g.costs, 1e-2, seed=1)), repeats
        )
        t_cvp = median_time(lambda: cost_value_perturbation(g, c, d), repeats)
        t_bound = median_time(lambda: transfer_bound(g, None, 1e-2), repeats)
        eps = np.geomspace(1e-3, 0.2, n_eps)
        t_sweep = median_time(lambda: sweep(g, eps, n_real), max(1, repeats // 10))
        print(f"{name:32s} {1e3 * t_pert:13.3f} {1e3 * t_cvp:22.3f} {1e3 * t_bound:11.3f} {t_sweep:10.3f}")


if __name__ == "__main__":
    main()
