"""The ``ilqg`` command line: one entry point, one subcommand per job.

    ilqg demo                                  the core demo (paper's example, unconstrained)
    ilqg solve GAME [--out FILE]               solve a saved game (Nash, or GNE when constrained)
    ilqg identify GAME [--strategy FILE]       Algorithm 1 on a game's equilibrium (or a given strategy)
    ilqg reproduce constrained|intersection|robots|baselines|transfer-baselines|all [--quick|--full]
                                               the paper's figures and tables, written to results/
    ilqg train --env ID [--algo PPO|SAC]       train stable-baselines3 agents on an env
    ilqg evaluate --env ID --policy nash|expert|MODEL.zip
    ilqg bench [--quick]                       the speed benchmarks
    ilqg tables [ARGS...]                      the README's tables from the results JSON (baselines.tables)
    ilqg envs                                  the registered environments

The experiment subcommands (``reproduce``, ``bench``) run the modules of ``baselines.experiments``
(imported by name), so they work from an installed wheel as from a source checkout.
Every subcommand ends with a summary table.  A user's mistake (a bad option, an ``--out`` that
cannot be written, a file that is not what it should be) and every error of ilqg-envs end the
command with exit code 2 and a one-line message, without a traceback; options that can be
checked before any work starts are checked first.  ``ilqg train`` writes into a temporary folder
beside ``--out`` and moves its files into place only when training has finished, so a failure
half-way leaves nothing behind.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPRODUCTIONS = {
    "constrained": (
        "reproduce_constrained.py",
        "Sec. IV.A: GNE, Algorithm 1 over randomised games (Fig. 2, Fig. 3)",
    ),
    "intersection": (
        "reproduce_intersection.py",
        "Sec. IV.B: transfer at the intersection (Fig. 4, Fig. 5)",
    ),
    "robots": ("reproduce_robots.py", "Sec. IV.C: robots on four surfaces (Table I, Fig. 7)"),
    "baselines": ("benchmark_reward_recovery.py", "baselines: PPO on true vs identified reward"),
    "transfer-baselines": (
        "benchmark_transfer.py",
        "baselines: expert vs RL agents on perturbed envs",
    ),
    "example1": (
        "reproduce_example1.py",
        "Example 1: the chance-constrained intersection, identified",
    ),
    "authors-fig5": (
        "authors_fig5.py",
        "Fig. 5 on the authors' published intersection game and ours",
    ),
    "rl-search": ("rl_search.py", "RL benchmark's hyperparameter search (training seeds only)"),
    "rl-benchmark": (
        "rl_benchmark.py",
        "RL benchmark: PPO/SAC scored against the exact equilibrium",
    ),
    "rl-transfer": ("rl_transfer.py", "RL benchmark's agents and the expert on perturbed worlds"),
    "irl-benchmark": (
        "irl_benchmark.py",
        "Reward-recovery benchmark: inverse methods on exact ground truth",
    ),
}
#: Budgets of the RL baselines in ``ilqg reproduce`` (their scripts' full defaults take ~11 min each):
#: a few minutes on 2 cores, large enough for PPO to come near the optimum on the linear game.
DEMO_BUDGETS = {
    "baselines": ["--timesteps", "30000", "--eval-episodes", "100"],
    "transfer-baselines": ["--timesteps", "20000", "--realisations", "3", "--episodes", "30"],
    "rl-search": ["--quick"],
    "rl-benchmark": ["--quick"],
    "rl-transfer": ["--quick"],
    "irl-benchmark": [
        "--quick"
    ],  # the full benchmark takes 1-2 h on 2 cores: `ilqg reproduce irl-benchmark --full`  # the full benchmark takes ~3 h on 2 cores: `ilqg reproduce rl-benchmark --full`
}
#: Flags a part needs for ``--full`` (the others run their full size without flags).
FULL_FLAGS = {"rl-benchmark": ["--full"], "irl-benchmark": ["--full"]}
#: Parts that read another part's output (``ilqg reproduce`` runs them after it, in this order).
SOURCES = {"rl-transfer": "rl-benchmark"}
BENCHES = (
    "bench_core.py",
    "bench_inverse.py",
    "bench_envs.py",
    "bench_transfer.py",
    "bench_clients.py",
)
#: a standard error needs two episodes
MIN_EPISODES = 2
POLICY_CHOICES = "nash, expert, or comma-separated MODEL.zip files saved by `ilqg train`"


def _table(rows, header) -> str:
    cols = [list(header)] + [
        [f"{v:.6g}" if isinstance(v, float) else str(v) for v in r] for r in rows
    ]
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
    return _table(
        [[f"agent_{i}", float(J[i]), float(gap[i])] for i in range(game.n_players)],
        ["player", "expected cost", "Nash gap"],
    )


# ------------------------------------------------------------------------------------------------
# checks made before any work starts


def _usage(message: str):
    from ilqg_envs.errors import ConfigError

    return ConfigError(message)


def _writable_ancestor(path: Path, option: str) -> None:
    """Raise unless ``path`` (not existing yet) can be created: its nearest existing ancestor must
    be a writable folder."""
    anc = path
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise _usage(f"{option}: cannot create {str(path)!r}: {str(anc)!r} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise _usage(
            f"{option}: cannot create {str(path)!r}: the folder {str(anc)!r} is not writable"
        )


def check_out_folder(path, option: str = "--out") -> Path:
    """``path`` as an output folder: an existing writable folder, or one that can be created."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise _usage(f"{option}: expected a folder, found an existing file {str(p)!r}")
        if not os.access(p, os.W_OK | os.X_OK):
            raise _usage(f"{option}: the folder {str(p)!r} is not writable")
        return p
    _writable_ancestor(p, option)
    return p


def check_out_file(path, option: str = "--out", suffixes=(".npz", ".json")) -> Path:
    """``path`` as an output file with one of ``suffixes`` whose folder exists or can be created."""
    p = Path(path)
    if p.is_dir():
        raise _usage(
            f"{option}: expected a file name ending in {' or '.join(suffixes)}, found a folder {str(p)!r}"
        )
    if p.suffix not in suffixes:
        raise _usage(
            f"{option}: expected a file name ending in {' or '.join(suffixes)}, found {p.name!r}"
        )
    folder = p.parent
    if folder.is_dir():
        if not os.access(folder, os.W_OK | os.X_OK):
            raise _usage(f"{option}: the folder {str(folder)!r} is not writable")
    else:
        _writable_ancestor(folder, option)
    return p


def _int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer >= {low}, found {text!r}"
            ) from None
        if value < low:
            reason = " (a standard error needs two episodes)" if low == MIN_EPISODES else ""
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}{reason}, found {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def _env_kwarg(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE read as JSON (true, 3, 0.5, "s", [1, 2]) or else as a string."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip().isidentifier():
        raise argparse.ArgumentTypeError(
            f"expected KEY=VALUE (e.g. constrained=false), found {text!r}"
        )
    low = raw.strip().lower()
    if low in ("true", "false", "none", "null"):
        return key.strip(), {"true": True, "false": False}.get(low)
    try:
        value = json.loads(raw)
    except ValueError:
        value = raw
    return key.strip(), value


def _make_env(env_id: str, env_kwargs):
    """The env ``env_id`` made with the ``--env-kwarg`` options; unknown options are a user error."""
    import ilqg_envs as il

    kw = dict(env_kwargs or [])
    try:
        return il.make(env_id, **kw)
    except TypeError as exc:
        raise _usage(f"--env-kwarg: {env_id} does not accept {sorted(kw)}: {exc}") from None


def _env_options(env_id: str) -> list[str]:
    """The keyword options of an env's entry point (for messages)."""
    import inspect

    from ilqg_envs.envs.registry import ENV_SPECS

    try:
        params = inspect.signature(ENV_SPECS[env_id].load()).parameters
    except (TypeError, ValueError):
        return []
    return [p for p, v in params.items() if v.kind in (v.POSITIONAL_OR_KEYWORD, v.KEYWORD_ONLY)]


def parse_policy(text: str) -> list[Path] | str:
    """``nash``, ``expert`` or a list of model zips (each with the JSON sidecar `ilqg train` writes)."""
    if text in ("nash", "expert"):
        return text
    paths = [Path(p) for p in text.split(",") if p]
    if not paths:
        raise _usage(f"--policy: expected {POLICY_CHOICES}, found {text!r}")
    for p in paths:
        if p.suffix != ".zip":
            raise _usage(
                f"--policy: expected {POLICY_CHOICES}, found {str(p)!r} (not a .zip model)"
            )
        if not p.is_file():
            raise _usage(f"--policy: expected {POLICY_CHOICES}, found no model file {str(p)!r}")
        if not p.with_suffix(".json").is_file():
            raise _usage(
                f"--policy: {str(p)!r} has no sidecar {p.with_suffix('.json').name!r} "
                "(models saved by `ilqg train` have one)"
            )
    return paths


# ------------------------------------------------------------------------------------------------


def cmd_demo(args) -> int:
    import ilqg_envs as il
    from baselines.plotting import plot_mean_trajectories
    from ilqg_envs.scenarios import paper_linear_game

    out_dir = check_out_folder(args.out)
    game = paper_linear_game(seed=args.seed, constrained=False)
    sol = il.solve_nash(game)
    print(
        f"Paper's linear-Gaussian game (Section IV.A, unconstrained), N=3, n=3, T={game.T}, seed={args.seed}"
    )
    print(_cost_table(game, sol.strategy))
    out = plot_mean_trajectories(
        il.propagate(game, sol.strategy),
        out_dir / "demo_core_mean_trajectories.png",
        title="Paper's example: Nash mean states with one-sigma bands",
    )
    print(f"figure: {out}")
    return 0


def _equilibrium(game):
    import ilqg_envs as il

    return il.solve_gne(game) if game.is_constrained else il.solve_nash(game)


def cmd_solve(args) -> int:
    import ilqg_envs as il

    if args.out:
        check_out_file(args.out)
    game = il.load_game(args.game)
    sol = _equilibrium(game)
    kind = "generalized Nash equilibrium" if game.is_constrained else "feedback Nash equilibrium"
    print(f"{args.game}: N={game.n_players}, n={game.n_states}, T={game.T}: {kind}")
    print(_cost_table(game, sol.strategy))
    if game.is_constrained:
        print(
            f"lambda: {sol.lam.size} rows, {int((sol.lam > 0).sum())} positive; "
            f"complementarity residual {sol.complementarity_residual:.3g}"
        )
    if args.out:
        il.save_strategy(args.out, sol.strategy)
        print(f"strategy: {args.out}")
    return 0


def cmd_identify(args) -> int:
    import numpy as np

    import ilqg_envs as il

    if args.out:
        check_out_file(args.out)
    game = il.load_game(args.game)
    strategy = il.load_strategy(args.strategy) if args.strategy else _equilibrium(game).strategy
    ident = il.identify(
        game.dynamics,
        strategy,
        game.constraints,
        constraint_set=args.constraint_set,
        dual=args.dual,
    )
    err = il.reproduction_errors(ident, strategy)
    rows = [
        ["success", str(ident.success)],
        ["constraint set", ident.constraint_set],
        ["largest QP residual r_t^i", float(ident.max_qp_residual)],
    ]
    if game.is_constrained:
        rows += [
            ["dual method", ident.dual_method],
            ["LCP/dual residual", float(ident.lcp_residual)],
            ["active constraints", int(np.sum(ident.active))],
        ]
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
    out_root = check_out_folder(args.out)
    summary = []
    for name in names:
        script, what = REPRODUCTIONS[name]
        if args.quick:
            size = ["--quick"]
        elif args.full:
            size = FULL_FLAGS.get(name, [])
        else:
            size = DEMO_BUDGETS.get(name, [])
        argv = ["--out", str(out_root / name)] + size
        if name in SOURCES:
            argv += ["--source", str(out_root / SOURCES[name])]
        print(f"== {name}: {what}")
        t0 = time.perf_counter()
        _script(script).main(argv)
        summary.append([name, what, f"{time.perf_counter() - t0:.1f} s", str(out_root / name)])
        from baselines.report import part_headlines

        headline = part_headlines(out_root / name, keys=("headline",))  # e.g. robots: Table I
        if headline:
            print("\n".join(headline).rstrip())
    print(_table(summary, ["part", "what", "wall time", "results"]))
    if args.what == "all":
        from baselines.report import write_report

        print(f"report: {write_report(out_root, [(n, REPRODUCTIONS[n][1]) for n in names])}")
    return 0


def _progress_callback(total: int, desc: str):
    """A tqdm progress bar as an SB3 callback (SB3's own bar needs ``rich``, not a dependency)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class TqdmProgress(BaseCallback):
        def _on_training_start(self) -> None:
            steps = self.locals.get("total_timesteps", total) - self.model.num_timesteps
            self.bar = tqdm(total=steps, desc=desc, unit="step", dynamic_ncols=True)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmProgress()


def _move_into(src: Path, dst: Path) -> list[Path]:
    """Move every entry of the folder ``src`` into ``dst`` (replacing entries of the same name)."""
    dst.mkdir(parents=True, exist_ok=True)
    moved = []
    for entry in sorted(src.iterdir()):
        target = dst / entry.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        elif target.exists() or target.is_symlink():
            target.unlink()
        os.replace(entry, target)
        moved.append(target)
    return moved


def cmd_train(args) -> int:
    import torch

    from baselines.sb3_agents import train_per_agent, train_shared

    out = check_out_folder(args.out)
    _make_env(
        args.env, args.env_kwarg
    ).close()  # a bad env id or option fails here, before training
    env_kwargs = dict(args.env_kwarg or [])
    torch.set_num_threads(1)
    env_fn = lambda: _make_env(args.env, env_kwargs.items())  # noqa: E731
    created = [
        p for p in reversed(out.parents) if not p.exists()
    ]  # folders this run makes, outermost first
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    done = False
    kw = dict(algo=args.algo, total_timesteps=args.timesteps, seed=args.seed, progress_bar=False)
    t0 = time.perf_counter()
    try:
        if args.mode == "shared":
            if not args.no_progress:
                kw["callback"] = _progress_callback(args.timesteps, f"{args.algo} shared")
            model = train_shared(
                env_fn, log_dir=tmp / "logs", save_path=tmp / f"{args.algo.lower()}_shared", **kw
            )
            paths = [model.model_path]
        else:
            if not args.no_progress:
                kw["callback"] = _progress_callback(args.timesteps, f"{args.algo} per agent")
            models = train_per_agent(env_fn, log_dir=tmp / "logs", save_dir=tmp, **kw)
            paths = [m.model_path for m in models.values()]
        finals = [out / Path(p).relative_to(tmp) for p in paths]
        _move_into(tmp, out)
        done = True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if not done and created:  # the folders made for --out go too
            shutil.rmtree(created[0], ignore_errors=True)
    print(_table([[str(p)] for p in finals], ["saved model"]))
    print(
        f"trained {args.algo} ({args.mode}) on {args.env} for {args.timesteps} steps in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def _reference_note(env_id: str, view, linear: bool) -> str:
    """What the "Nash return" column is, in words."""
    game = view.game
    if not linear:
        return (
            "reference: the Nash strategy of the env's LQ game (its linearisation), run in this nonlinear "
            "env on the same seeds (Monte Carlo; the gap's standard error is paired)"
        )
    if not game.is_constrained:
        return "reference: the feedback Nash equilibrium of the env's game, exact (minus its expected costs)"
    hint = (
        " (the unconstrained game: --env-kwarg constrained=false)"
        if "constrained" in _env_options(env_id)
        else ""
    )
    return (
        "reference: the generalized Nash equilibrium of the env's constrained game, exact. The reward is minus "
        "the stage cost and ignores the shared constraints, so a policy that violates them can earn more than "
        f"the reference: a positive gap to Nash is possible and does not mean a better equilibrium{hint}"
    )


def _nash_gap_reason(rep, view, linear: bool) -> str | None:
    """Why the report has no exact Nash gap of the affine fit (None when it has one)."""
    if rep.nash_gap is not None:
        return None
    if not linear:
        return "needs a linear env (the exact Nash gap is a property of the LQ game; this env steps other dynamics)"
    n = view.game.n_states
    if rep.n_episodes < n + 2:
        return f"the affine fit needs at least n + 2 = {n + 2} episodes, found {rep.n_episodes} (--episodes)"
    return rep.extra.get("nash_gap_error", "not computed")


def cmd_evaluate(args) -> int:
    import torch

    from baselines.expert import InverseLQGExpert
    from baselines.metrics import evaluate_policy, is_linear_env
    from baselines.sb3_agents import TrainedModel, joint_policy
    from ilqg_envs.wrappers.policies import StrategyPolicy, game_view

    policy_spec = parse_policy(args.policy)
    env = _make_env(args.env, args.env_kwarg)
    torch.set_num_threads(1)
    view = game_view(env)
    if policy_spec == "nash":
        policy = StrategyPolicy(view)
    elif policy_spec == "expert":
        policy = InverseLQGExpert.from_strategy(env)
    else:
        models = [TrainedModel.load(p) for p in policy_spec]
        by_agent = {a: m for m in models for a in m.agents}
        policy = joint_policy(by_agent, fallback=StrategyPolicy(view), agents=env.possible_agents)
    rep = evaluate_policy(env, policy, name=args.policy, n_episodes=args.episodes, seed=args.seed)
    linear = is_linear_env(env)
    reason = _nash_gap_reason(rep, view, linear)
    rows = [
        [
            r["agent"],
            r["return_mean"],
            r["return_se"],
            r["nash_return"],
            r["gap_to_nash"],
            "n/a (see below)" if r["nash_gap"] is None else r["nash_gap"],
        ]
        for r in rep.rows()
    ]
    print(
        _table(
            rows, ["agent", "return", "s.e.", "Nash return", "gap to Nash", "Nash gap (affine fit)"]
        )
    )
    print(_reference_note(args.env, view, linear))
    if reason:
        print(f"Nash gap (affine fit) n/a: {reason}")
    print(
        f"{args.episodes} episodes, seed {args.seed} (independent episode seeds: SeedSequence({args.seed}).spawn)"
    )
    return 0


def cmd_bench(args) -> int:
    summary = []
    for script in BENCHES:
        print(f"== {script}")
        argv = (
            ["--quick"]
            if args.quick and script in ("bench_envs.py", "bench_transfer.py", "bench_clients.py")
            else []
        )
        if args.quick and script in ("bench_core.py", "bench_inverse.py"):
            argv = ["--repeats", "3"]
        t0 = time.perf_counter()
        _script(script).main(argv)
        summary.append([script, f"{time.perf_counter() - t0:.1f} s"])
    print(_table(summary, ["benchmark", "wall time"]))
    return 0


def cmd_tables(args) -> int:
    import importlib

    try:
        tables = importlib.import_module("baselines.tables")
    except ModuleNotFoundError as exc:
        if exc.name not in ("baselines.tables",):
            raise
        raise _usage(
            "this installation has no baselines.tables (the README table generator); "
            "install an ilqg-envs version that ships it"
        ) from None
    out = tables.main(list(args.args))
    return out if isinstance(out, int) else 0


def cmd_envs(args) -> int:
    from ilqg_envs.envs.registry import list_envs

    print(_table([[k, v] for k, v in list_envs().items()], ["env id", "description"]))
    return 0


class _DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default: ``(default: X)``, ``(default: none)`` or ``(required)``."""

    def _get_help_string(self, action):
        text = action.help or ""
        if not action.option_strings or action.default is argparse.SUPPRESS or "%(default)" in text:
            return text
        if action.required:
            return text + " (required)"
        return text + (" (default: none)" if action.default is None else " (default: %(default)s)")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2) and every option's default in its help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="ilqg", description="Inverse LQG games: solvers, identification, transfer, envs."
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    seed = _int_at_least(0)

    p = sub.add_parser("demo", help="solve the paper's example and write a figure")
    p.add_argument("--seed", type=seed, default=0, help="cost draw of the paper's example")
    p.add_argument("--out", default="results", help="output folder")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("solve", help="solve a saved game file (.npz or .json)")
    p.add_argument("game", help="game file written by ilqg_envs.save_game")
    p.add_argument(
        "--out", default=None, help="write the equilibrium strategy to this .npz/.json file"
    )
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser(
        "identify",
        help="identify costs (Algorithm 1) from a game's equilibrium or a saved strategy",
    )
    p.add_argument(
        "game",
        help="game file: its dynamics (and constraints) are known; its costs are not used "
        "when --strategy is given",
    )
    p.add_argument(
        "--strategy", default=None, help="observed strategy file (none: the game's own equilibrium)"
    )
    p.add_argument(
        "--constraint-set", default="auto", choices=["auto", "box", "psd"], help="QP constraint set"
    )
    p.add_argument(
        "--dual", default="nnls", choices=["nnls", "paper"], help="dual step (nnls: ours)"
    )
    p.add_argument("--out", default=None, help="write the identified game to this .npz/.json file")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("reproduce", help="reproduce the paper's figures and tables into results/")
    p.add_argument(
        "what",
        choices=list(REPRODUCTIONS) + ["all"],
        help="the part to reproduce (all: every part and results/report.md)",
    )
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="smoke-test sizes for every part")
    size.add_argument(
        "--full",
        action="store_true",
        help="every part at its full size instead of the demo budgets: the RL baselines ~6-12 min "
        "each, rl-benchmark ~3 h, irl-benchmark ~1-2 h on 2 cores (the paper reproductions "
        "always run at full size)",
    )
    p.add_argument("--out", default="results", help="output root")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("train", help="train stable-baselines3 agents on a registered env")
    p.add_argument("--env", required=True, help="env id (see `ilqg envs`)")
    p.add_argument(
        "--env-kwarg",
        type=_env_kwarg,
        action="append",
        metavar="KEY=VALUE",
        help="an option of the env (repeatable), e.g. constrained=false",
    )
    p.add_argument(
        "--algo", default="PPO", choices=["PPO", "SAC"], help="stable-baselines3 algorithm"
    )
    p.add_argument(
        "--mode",
        default="per-agent",
        choices=["per-agent", "shared"],
        help="one model per agent (others on the Nash strategy) or one shared model",
    )
    p.add_argument(
        "--timesteps", type=_int_at_least(1), default=20_000, help="environment steps per model"
    )
    p.add_argument("--seed", type=seed, default=0, help="training seed")
    p.add_argument(
        "--out",
        default="runs/train",
        help="folder for models and logs (written when training ends)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "evaluate", help="evaluate the Nash strategy, the inverse-LQG expert or saved SB3 models"
    )
    p.add_argument("--env", required=True, help="env id (see `ilqg envs`)")
    p.add_argument(
        "--env-kwarg",
        type=_env_kwarg,
        action="append",
        metavar="KEY=VALUE",
        help="an option of the env (repeatable), e.g. constrained=false",
    )
    p.add_argument("--policy", default="nash", help=POLICY_CHOICES)
    p.add_argument(
        "--episodes", type=_int_at_least(MIN_EPISODES), default=100, help="evaluation episodes"
    )
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="root of the episode seeds (episode e: child e of numpy's SeedSequence(seed))",
    )
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("bench", help="run the speed benchmarks (medians of repeated runs)")
    p.add_argument("--quick", action="store_true", help="few repeats, small sizes")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser(
        "tables",
        help="write the README's tables from the results JSON (baselines.tables)",
        add_help=False,
    )
    p.add_argument(
        "args", nargs=argparse.REMAINDER, help="arguments of baselines.tables (try --help)"
    )
    p.set_defaults(func=cmd_tables)

    p = sub.add_parser("envs", help="list the registered environments")
    p.set_defaults(func=cmd_envs)
    return ap


def main(argv=None) -> int:
    from ilqg_envs.errors import IlqgError

    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    parser = build_parser()
    if argv[:1] == ["tables"]:  # everything after `tables` belongs to baselines.tables, verbatim
        args = argparse.Namespace(command="tables", args=argv[1:], func=cmd_tables)
    else:
        args = parser.parse_args(argv)
    try:
        return args.func(args)
    except IlqgError as exc:
        print(f"ilqg {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"ilqg {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
