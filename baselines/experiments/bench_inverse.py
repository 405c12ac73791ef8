"""Benchmark of the constrained solvers and the identifier: median wall time of repeated runs, printed.

    python -m baselines.experiments.bench_inverse [--repeats 30] [--json docs/results/bench/bench_inverse.json]

Measures, on the paper's example (``paper_linear_game()``: N = 3, n = 3, T = 20, O = 40 shared
constraints): ``solve_gne`` (exact C~, d~ and Lemke), its MILP variant (``method="milp"``, HiGHS,
a few repeats only), ``identify`` (Algorithm 1 with the default options: 20 stage QPs, the dual
step and its verification), the same with ``dual="paper"``, and ``estimate_strategy`` from 1000
demonstrations.  The cvxpy problems are compiled once (first call, reported separately) and then
re-solved, which is how ``identify`` is meant to be used.  Targets: solve_gne < 20 ms,
identify < 150 ms.

The identifier against the forward solvers (:func:`identifier_ratios`), as medians of rounds that
run each call once in rotated order: ``identify`` (PSD set) on the authors' published
intersection (N = 3, n = 12, m_i = 2, T = 49) against one ``solve_nash`` of the same game, and on
the chance-constrained intersection against one ``solve_gne``; each against the frozen reference
copies of the solvers (:mod:`baselines.experiments.reference_solvers`, the goals' fixed
denominators: at most 20x) and against the current ones, with the conic stage solver
(``stage_solver="conic"``) beside it, and the identification's exactness (the re-solved
equilibrium against the observed policy, the costs against the conic path's).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from baselines.bench import median_time, report, run_benchmark
from baselines.config import BenchConfig
from ilqg_envs.core.estimate import estimate_strategy, sample_demonstrations
from ilqg_envs.core.gne import solve_gne
from ilqg_envs.core.inverse import identify
from ilqg_envs.errors import SolverError
from ilqg_envs.scenarios.linear_gaussian import paper_linear_game


@dataclass(frozen=True)
class Config(BenchConfig):
    QUICK: ClassVar[dict] = dict(repeats=3)
    DESCRIPTION: ClassVar[str] = __doc__


def main(argv=None) -> dict:
    return run_benchmark(Config, _measure, argv)


def _measure(cfg: Config) -> dict:
    r = cfg.repeats
    milp_repeats = min(5, r)

    game = paper_linear_game(seed=0)
    gne = solve_gne(game)
    dyn, st, cons = game.dynamics, gne.strategy, game.constraints
    t0 = time.perf_counter()
    identify(dyn, st, cons)  # compiles the DPP stage problems once per process
    first = time.perf_counter() - t0
    X, U = sample_demonstrations(game, st, 1000, input_noise=0.05, seed=0)
    res = {
        "solve_gne paper (N=3, n=3, T=20, O=40) [ms]": 1e3
        * median_time(lambda: solve_gne(game), r),
        "identify paper, defaults [ms]": 1e3 * median_time(lambda: identify(dyn, st, cons), r),
        "identify paper, dual='paper' [ms]": 1e3
        * median_time(lambda: identify(dyn, st, cons, dual="paper"), r),
        "identify paper, first call incl. cvxpy compilation [ms]": 1e3 * first,
        "estimate_strategy, 1000 demonstrations [ms]": 1e3
        * median_time(lambda: estimate_strategy(X, U), r),
    }
    key = f"solve_gne paper, method='milp' [ms] ({milp_repeats} runs)"
    try:  # the MILP (bounded by nodes, not seconds) is the comparison; a failure is reported
        res[key] = 1e3 * median_time(lambda: solve_gne(game, method="milp"), milp_repeats, 1)
    except SolverError as exc:
        res[key] = f"failed: {str(exc)[:160]}"
    res.update(constrained_intersection_timings(r))
    res.update(identifier_ratios(max(3, min(9, r))))
    return report("constrained-solver and identifier benchmark", res, cfg)


def identifier_ratios(rounds: int) -> dict:
    """identify (PSD) on the authors' intersection and on the constrained intersection, against
    the frozen and current forward solvers (module docstring): ms, ratios and exactness."""
    from baselines.experiments import reference_solvers
    from baselines.experiments.bench_core import rotated_medians
    from ilqg_envs.core.inverse import reproduction_errors
    from ilqg_envs.core.nash import solve_nash
    from ilqg_envs.scenarios.authors import authors_game
    from ilqg_envs.scenarios.intersection import intersection_game

    authors = authors_game("intersection").game
    cons = intersection_game(constrained=True)
    cases = {
        "authors' intersection": (
            authors,
            solve_nash(authors).strategy,
            {"frozen": reference_solvers.solve_nash, "current": solve_nash},
            "solve_nash",
        ),
        "constrained intersection": (
            cons,
            solve_gne(cons).strategy,
            {"frozen": reference_solvers.solve_gne, "current": solve_gne},
            "solve_gne",
        ),
    }
    res = {}
    for name, (game, st, solvers, solver) in cases.items():
        dyn, c = game.dynamics, game.constraints
        fns = {k: (lambda f=f: f(game)) for k, f in solvers.items()}
        fns["identify"] = lambda: identify(dyn, st, c, constraint_set="psd")
        fns["conic"] = lambda: identify(dyn, st, c, constraint_set="psd", stage_solver="conic")
        for f in fns.values():
            f()  # compiles the cvxpy problems of the conic path once
        med = rotated_medians(fns, rounds)
        ident = identify(dyn, st, c, constraint_set="psd")
        conic = identify(dyn, st, c, constraint_set="psd", stage_solver="conic")
        res.update(
            {
                f"{solver} frozen reference, {name} [ms]": 1e3 * med["frozen"],
                f"{solver} current, {name} [ms]": 1e3 * med["current"],
                f"identify psd, {name} [ms]": 1e3 * med["identify"],
                f"identify psd, stage_solver='conic', {name} [ms]": 1e3 * med["conic"],
                f"identify / {solver} frozen, {name} [x]": med["identify"] / med["frozen"],
                f"identify / {solver} current, {name} [x]": med["identify"] / med["current"],
                f"identify conic / {solver} frozen, {name} [x]": med["conic"] / med["frozen"],
                f"identify, {name}: policy reproduction error": reproduction_errors(ident)[
                    "policy"
                ],
                f"identify, {name}: costs against the conic path (relative)": _cost_gap(
                    ident, conic
                ),
            }
        )
    return res


def _cost_gap(a, b) -> float:
    """Largest relative difference of two identifications' Q, lbar and R (each stacked)."""
    gaps = []
    for x, y in ((a.costs.Q, b.costs.Q), (a.lbar, b.lbar), (a.costs.R, b.costs.R)):
        x, y = (np.concatenate([np.ravel(v) for v in z]) for z in (x, y))
        gaps.append(float(np.abs(x - y).max() / max(np.abs(y).max(), 1e-300)))
    return max(gaps)


def constrained_intersection_timings(repeats: int) -> dict:
    """The chance-constrained intersection (the paper's Example 1; ``intersection_game(constrained=True)``:
    N = 3, n = 12, T = 50, O = 3 x 50 rows): median ms of ``solve_gne`` (``repeats`` runs) and of
    ``identify`` on its GNE (PSD stage QPs, the mode this time-varying game needs; repeats // 10
    runs, 1 to 3, after a first call that compiles the stage problems: it takes seconds), with the
    players' stage problems in parallel threads (the default) and one after the other
    (``threads=1``).  Goals: solve_gne <= 50 ms, identify <= 1 s."""
    from ilqg_envs.scenarios.intersection import intersection_game

    game = intersection_game(constrained=True)
    sol = solve_gne(game)
    dyn, st, cons = game.dynamics, sol.strategy, game.constraints
    identify(dyn, st, cons, constraint_set="psd")
    runs = max(1, min(3, repeats // 10))
    return {
        "solve_gne intersection (N=3, n=12, T=50, O=150) [ms]": 1e3
        * median_time(lambda: solve_gne(game), repeats),
        f"identify intersection, psd [ms] ({runs} runs)": 1e3
        * median_time(lambda: identify(dyn, st, cons, constraint_set="psd"), runs, 0),
        f"identify intersection, psd, threads=1 [ms] ({runs} runs)": 1e3
        * median_time(lambda: identify(dyn, st, cons, constraint_set="psd", threads=1), runs, 0),
    }


if __name__ == "__main__":
    main()
