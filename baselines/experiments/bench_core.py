"""Benchmark of the math core: median wall time of repeated runs, printed.

    python scripts/bench_core.py [--repeats 30]

Measures solve_nash on the paper's example (N=3, n=3, T=20) and on a larger game (N=4, n=16,
m_i=2, T=100), expected_costs on both, simulate with 100,000 rollouts of the paper's example, and
solve_nash_batch on 100 copies of the paper's example against a Python loop over solve_nash.
"""

from __future__ import annotations

import numpy as np

import ilqg_envs as il
from baselines.bench import median_time, report, run_benchmark
from ilqg_envs.scenarios import paper_linear_game, random_game


def main(argv=None) -> dict:
    return run_benchmark(__doc__.splitlines()[0], _measure, argv)


def _measure(args) -> dict:

    paper = paper_linear_game(constrained=False)
    large = random_game(4, 16, 2, 100, seed=0)
    s_paper = il.solve_nash(paper).strategy
    s_large = il.solve_nash(large).strategy
    copies = [paper_linear_game(seed=k, constrained=False) for k in range(100)]
    r = args.repeats
    res = {
        "solve_nash paper (N=3, n=3, T=20) [ms]": 1e3 * median_time(lambda: il.solve_nash(paper), r),
        "solve_nash large (N=4, n=16, m=2, T=100) [ms]": 1e3 * median_time(lambda: il.solve_nash(large), r),
        "expected_costs paper [ms]": 1e3 * median_time(lambda: il.expected_costs(paper, s_paper), r),
        "expected_costs large [ms]": 1e3 * median_time(lambda: il.expected_costs(large, s_large), r),
        "simulate paper, 100,000 rollouts [s]": median_time(lambda: il.simulate(paper, s_paper, 100_000, seed=0), max(3, r // 5), 1),
    }
    loop = median_time(lambda: [il.solve_nash(g) for g in copies], max(3, r // 5), 1)
    batch = median_time(lambda: il.solve_nash_batch(copies), max(3, r // 5), 1)
    res["100 x solve_nash loop [ms]"] = 1e3 * loop
    res["solve_nash_batch of 100 [ms]"] = 1e3 * batch
    res["batch speed-up per game [x]"] = loop / batch
    return report("core benchmark", res, r, args.json, args.blas_threads)


if __name__ == "__main__":
    main()
