"""The ``ilqg`` command line: one entry point, one subcommand per job.

    ilqg demo                      the core demo (paper's example, unconstrained)
    ilqg solve GAME [--out FILE]   solve a saved game (Nash, or GNE when it has constraints)
    ilqg envs                      list the registered environments
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _table(rows, header) -> str:
    cols = [header] + [[f"{v:.6g}" if isinstance(v, float) else str(v) for v in r] for r in rows]
    w = [max(len(r[k]) for r in cols) for k in range(len(header))]
    line = lambda r: "  ".join(s.rjust(w[k]) for k, s in enumerate(r))  # noqa: E731
    return "\n".join([line(cols[0]), line(["-" * x for x in w])] + [line(r) for r in cols[1:]])


def cmd_demo(args) -> int:
    import ilqg_envs as il
    from ilqg_envs.plotting import plot_mean_trajectories
    from ilqg_envs.scenarios import paper_linear_game

    game = paper_linear_game(seed=args.seed, constrained=False)
    sol = il.solve_nash(game)
    J = il.expected_costs(game, sol.strategy)
    gap = il.nash_gap(game, sol.strategy)
    print(f"Paper's linear-Gaussian game (Section IV.A, unconstrained), N=3, n=3, T={game.T}, seed={args.seed}")
    print(_table([[f"agent_{i}", float(J[i]), float(gap[i])] for i in range(3)], ["player", "expected cost", "Nash gap"]))
    out = plot_mean_trajectories(il.propagate(game, sol.strategy), Path(args.out) / "demo_core_mean_trajectories.png",
                                 title="Paper's example: Nash mean states with one-sigma bands")
    print(f"figure: {out}")
    return 0


def cmd_solve(args) -> int:
    import ilqg_envs as il

    game = il.load_game(args.game)
    if game.is_constrained:
        from ilqg_envs.core.gne import solve_gne

        sol = solve_gne(game)
    else:
        sol = il.solve_nash(game)
    J = il.expected_costs(game, sol.strategy)
    gap = il.nash_gap(game, sol.strategy)
    print(_table([[f"agent_{i}", float(J[i]), float(gap[i])] for i in range(game.n_players)], ["player", "expected cost", "Nash gap"]))
    if args.out:
        il.save_strategy(args.out, sol.strategy)
        print(f"strategy: {args.out}")
    return 0


def cmd_envs(args) -> int:
    from ilqg_envs.envs.registry import list_envs

    envs = list_envs()
    print(_table([[k, v] for k, v in envs.items()], ["env id", "description"]))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ilqg", description="Inverse LQG games: solvers, identification, transfer, envs.")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="solve the paper's example and write a figure")
    p.add_argument("--seed", type=int, default=0, help="cost draw of the paper's example (default 0)")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser("solve", help="solve a saved game file (.npz or .json)")
    p.add_argument("game", help="game file written by ilqg_envs.save_game")
    p.add_argument("--out", default=None, help="write the equilibrium strategy to this .npz/.json file")
    p.set_defaults(func=cmd_solve)
    p = sub.add_parser("envs", help="list the registered environments")
    p.set_defaults(func=cmd_envs)
    return ap


def main(argv=None) -> int:
    from ilqg_envs.errors import IlqgError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except IlqgError as exc:
        print(f"ilqg {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
