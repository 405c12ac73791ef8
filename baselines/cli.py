"""The ``ilqg`` command line: one entry point, one subcommand per job.

    ilqg demo                                  the core demo (paper's example, unconstrained)
    ilqg solve GAME [--out FILE]               solve a saved game (Nash, or GNE when constrained)
    ilqg identify GAME [--strategy FILE]       Algorithm 1 on a game's equilibrium (or a given strategy)
    ilqg reproduce constrained|intersection|robots|baselines|all [--quick]
                                               the paper's figures and tables, written to results/
    ilqg train --env ID [--algo PPO|SAC]       train stable-baselines3 agents on an env
    ilqg evaluate --env ID --policy nash|expert|MODEL.zip
    ilqg bench [--quick]                       the speed benchmarks
    ilqg envs                                  the registered environments

The experiment subcommands (``reproduce``, ``bench``) run the modules of ``baselines.experiments``,
so they work from an installed wheel as from a source checkout.
Every subcommand ends with a summary table; errors of ilqg-envs end the command with exit code 2
and a one-line message, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPRODUCTIONS = {
    "constrained": ("reproduce_constrained.py", "Sec. IV.A: GNE, Algorithm 1 over randomised games (Fig. 2, Fig. 3)"),
    "intersection": ("reproduce_intersection.py", "Sec. IV.B: transfer at the intersection (Fig. 4, Fig. 5)"),
    "robots": ("reproduce_robots.py", "Sec. IV.C: robots on four surfaces (Table I, Fig. 7)"),
    "baselines": ("benchmark_reward_recovery.py", "baselines: PPO on true vs identified reward"),
    "transfer-baselines": ("benchmark_transfer.py", "baselines: expert vs RL agents on perturbed envs"),
}
#: Budgets of the RL baselines in ``ilqg reproduce`` (their scripts' full defaults take ~11 min each):
#: a few minutes on 2 cores, large enough for PPO to come near the optimum on the linear game.
DEMO_BUDGETS = {
    "baselines": ["--timesteps", "30000", "--eval-episodes", "100"],
    "transfer-baselines": ["--timesteps", "20000", "--realisations", "3", "--episodes", "30"],
}
BENCHES = ("bench_core.py", "bench_inverse.py", "bench_envs.py", "bench_transfer.py")


def _table(rows, header) -> str:
    cols = [list(header)] + [[f"{v:.6g}" if isinstance(v, float) else str(v) for v in r] for r in rows]
    w = [max(len(r[k]) for r in cols) for k in range(len(header))]
    line = lambda r: "  ".join(s.ljust(w[k]) for k, s in enumerate(r)).rstrip()  # noqa: E731
    return "\n".join([line(cols[0]), line(["-" * x for x in w])] + [line(r) for r in cols[1:]])


def _script(name: str):
    """The experiment module ``baselines.experiments.<name>`` (``name`` may end in ``.py``)."""
    import importlib

    return importlib.import_module(f"baselines.experiments.{Path(name).stem}")


def _cost_table(game, strategy) -> str:
    import ilqg_envs as il

    J = il.expected_costs(game, strategy)
    gap = il.nash_gap(game, strategy)
    return _table([[f"agent_{i}", float(J[i]), float(gap[i])] for i in range(game.n_players)],
                  ["player", "expected cost", "Nash gap"])


# ------------------------------------------------------------------------------------------------


def cmd_demo(args) -> int:
    import ilqg_envs as il
    from baselines.plotting import plot_mean_trajectories
    from ilqg_envs.scenarios import paper_linear_game

    game = paper_linear_game(seed=args.seed, constrained=False)
    sol = il.solve_nash(game)
    print(f"Paper's linear-Gaussian game (Section IV.A, unconstrained), N=3, n=3, T={game.T}, seed={args.seed}")
    print(_cost_table(game, sol.strategy))
    out = plot_mean_trajectories(il.propagate(game, sol.strategy), Path(args.out) / "demo_core_mean_trajectories.png",
                                 title="Paper's example: Nash mean states with one-sigma bands")
    print(f"figure: {out}")
    return 0


def _equilibrium(game):
    import ilqg_envs as il

    return il.solve_gne(game) if game.is_constrained else il.solve_nash(game)


def cmd_solve(args) -> int:
    import ilqg_envs as il

    game = il.load_game(args.game)
    sol = _equilibrium(game)
    kind = "generalized Nash equilibrium" if game.is_constrained else "feedback Nash equilibrium"
    print(f"{args.game}: N={game.n_players}, n={game.n_states}, T={game.T}: {kind}")
    print(_cost_table(game, sol.strategy))
    if game.is_constrained:
        print(f"lambda: {sol.lam.size} rows, {int((sol.lam > 0).sum())} positive; "
              f"complementarity residual {sol.complementarity_residual:.3g}")
    if args.out:
        il.save_strategy(args.out, sol.strategy)
        print(f"strategy: {args.out}")
    return 0


def cmd_identify(args) -> int:
    import numpy as np

    import ilqg_envs as il

    game = il.load_game(args.game)
    strategy = il.load_strategy(args.strategy) if args.strategy else _equilibrium(game).strategy
    ident = il.identify(game.dynamics, strategy, game.constraints, constraint_set=args.constraint_set, dual=args.dual)
    err = il.reproduction_errors(ident, strategy)
    rows = [["success", str(ident.success)], ["constraint set", ident.constraint_set],
            ["largest QP residual r_t^i", float(ident.max_qp_residual)]]
    if game.is_constrained:
        rows += [["dual method", ident.dual_method], ["LCP/dual residual", float(ident.lcp_residual)],
                 ["active constraints", int(np.sum(ident.active))]]
    rows += [[f"reproduction: {k}", float(v)] for k, v in err.items() if np.isscalar(v)]
    print(_table(rows, ["identification", "value"]))
    if ident.message:
        print(ident.message)
    if args.out:
        il.save_game(args.out, ident.game())
        print(f"identified game: {args.out}")
    return 0 if ident.success else 1


def cmd_reproduce(args) -> int:
    names = list(REPRODUCTIONS) if args.what == "all" else [args.what]
    out_root = Path(args.out)
    summary = []
    for name in names:
        script, what = REPRODUCTIONS[name]
        if args.quick:
            size = ["--quick"]
        elif args.full:
            size = []
        else:
            size = DEMO_BUDGETS.get(name, [])
        argv = ["--out", str(out_root / name)] + size
        print(f"== {name}: {what}")
        t0 = time.perf_counter()
        _script(script).main(argv)
        summary.append([name, what, f"{time.perf_counter() - t0:.1f} s", str(out_root / name)])
    print(_table(summary, ["part", "what", "wall time", "results"]))
    if args.what == "all":
        from baselines.report import write_report

        print(f"report: {write_report(out_root, [(n, REPRODUCTIONS[n][1]) for n in names])}")
    return 0


def cmd_train(args) -> int:
    import torch

    import ilqg_envs as il
    from baselines.sb3_agents import train_per_agent, train_shared

    torch.set_num_threads(1)
    env_fn = lambda: il.make(args.env)  # noqa: E731
    out = Path(args.out)
    kw = dict(algo=args.algo, total_timesteps=args.timesteps, seed=args.seed, progress_bar=not args.no_progress)
    t0 = time.perf_counter()
    if args.mode == "shared":
        model = train_shared(env_fn, log_dir=out / "logs", save_path=out / f"{args.algo.lower()}_shared", **kw)
        paths = [model.model_path]
    else:
        models = train_per_agent(env_fn, log_dir=out / "logs", save_dir=out, **kw)
        paths = [m.model_path for m in models.values()]
    print(_table([[str(p)] for p in paths], ["saved model"]))
    print(f"trained {args.algo} ({args.mode}) on {args.env} for {args.timesteps} steps in {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_evaluate(args) -> int:
    import torch

    import ilqg_envs as il
    from baselines.expert import InverseLQGExpert
    from baselines.metrics import evaluate_policy
    from baselines.sb3_agents import TrainedModel, joint_policy
    from ilqg_envs.wrappers.policies import StrategyPolicy, game_view

    torch.set_num_threads(1)
    env = il.make(args.env)
    if args.policy == "nash":
        policy = StrategyPolicy(game_view(env))
    elif args.policy == "expert":
        policy = InverseLQGExpert.from_strategy(env)
    else:
        models = [TrainedModel.load(p) for p in args.policy.split(",")]
        by_agent = {a: m for m in models for a in m.agents}
        policy = joint_policy(by_agent, fallback=StrategyPolicy(game_view(env)), agents=env.possible_agents)
    rep = evaluate_policy(env, policy, name=args.policy, n_episodes=args.episodes, seed=args.seed)
    rows = [[r["agent"], r["return_mean"], r["return_se"], r["nash_return"], r["gap_to_nash"],
             "-" if r["nash_gap"] is None else r["nash_gap"]] for r in rep.rows()]
    print(_table(rows, ["agent", "return", "s.e.", "Nash return", "gap to Nash", "Nash gap (affine fit)"]))
    return 0


def cmd_bench(args) -> int:
    summary = []
    for script in BENCHES:
        print(f"== {script}")
        argv = ["--quick"] if args.quick and script in ("bench_envs.py", "bench_transfer.py") else []
        if args.quick and script in ("bench_core.py", "bench_inverse.py"):
            argv = ["--repeats", "3"]
        t0 = time.perf_counter()
        _script(script).main(argv)
        summary.append([script, f"{time.perf_counter() - t0:.1f} s"])
    print(_table(summary, ["benchmark", "wall time"]))
    return 0


def cmd_envs(args) -> int:
    from ilqg_envs.envs.registry import list_envs

    print(_table([[k, v] for k, v in list_envs().items()], ["env id", "description"]))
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

    p = sub.add_parser("identify", help="identify costs (Algorithm 1) from a game's equilibrium or a saved strategy")
    p.add_argument("game", help="game file: its dynamics (and constraints) are known; its costs are not used "
                                "when --strategy is given")
    p.add_argument("--strategy", default=None, help="observed strategy file (default: the game's own equilibrium)")
    p.add_argument("--constraint-set", default="auto", choices=["auto", "box", "psd"], help="QP constraint set (default auto)")
    p.add_argument("--dual", default="nnls", choices=["nnls", "paper"], help="dual step (default nnls, ours)")
    p.add_argument("--out", default=None, help="write the identified game to this .npz/.json file")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("reproduce", help="reproduce the paper's figures and tables into results/")
    p.add_argument("what", choices=list(REPRODUCTIONS) + ["all"])
    p.add_argument("--quick", action="store_true", help="smoke-test sizes for every part")
    p.add_argument("--full", action="store_true",
                   help="the RL baselines at their scripts' full budgets (~11 min each) instead of the "
                        "demo budgets (a few minutes; the paper reproductions always run at full size)")
    p.add_argument("--out", default="results", help="output root (default results/)")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("train", help="train stable-baselines3 agents on a registered env")
    p.add_argument("--env", required=True, help="env id (see `ilqg envs`)")
    p.add_argument("--algo", default="PPO", choices=["PPO", "SAC"])
    p.add_argument("--mode", default="per-agent", choices=["per-agent", "shared"],
                   help="one model per agent (others on the Nash strategy) or one shared model")
    p.add_argument("--timesteps", type=int, default=20_000, help="environment steps per model (default 20000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/train", help="folder for models and logs (default runs/train)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="evaluate the Nash strategy, the inverse-LQG expert or saved SB3 models")
    p.add_argument("--env", required=True, help="env id (see `ilqg envs`)")
    p.add_argument("--policy", default="nash", help="nash | expert | comma-separated MODEL.zip files")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("bench", help="run the speed benchmarks (medians of repeated runs)")
    p.add_argument("--quick", action="store_true", help="few repeats, small sizes")
    p.set_defaults(func=cmd_bench)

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
