"""The ``ilqg`` command line: one entry point, one subcommand per job.

    ilqg demo                                  the core demo (paper's example, unconstrained)
    ilqg make-game SCENARIO [--out FILE]       write a built-in scenario's game (--list: the names)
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
checked before any work starts are checked first (an ``--out`` by writing a probe file into it).
Ctrl-C ends any subcommand with one line and exit code 130.  ``ilqg train`` writes into a
temporary folder beside ``--out`` and moves its files into place only when training has
finished, so a failure or an interrupt half-way leaves nothing behind; messages name ``--out``,
never the temporary folder.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from baselines.cli_options import BOOL_WORDS, env_bool_options, read_options, split_option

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
#: The largest ``--seed``: ``ilqg train`` derives seeds ``seed + 1000 k`` (agent k) and
#: ``seed + c`` (env copy c), which numpy's legacy seeding (used by stable-baselines3) needs below
#: 2**32; one range for every subcommand.
SEED_MAX = 2**31 - 1
SEED_RANGE = "an integer from 0 to 2**31 - 1"
#: Exit code of a command ended by Ctrl-C (128 + SIGINT, as shells report it).
EXIT_INTERRUPTED = 130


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


def check_out_folder(path, option: str = "--out") -> Path:
    """:func:`baselines.config.check_out_folder`, imported when used (``ilqg --help`` stays fast)."""
    from baselines.config import check_out_folder as check

    return check(path, option)


def check_out_file(path, option: str = "--out") -> Path:
    """:func:`baselines.config.check_out_file` for a game or strategy file (.npz or .json)."""
    from baselines.config import check_out_file as check

    return check(path, option)


def _usage(message: str):
    from ilqg_envs.errors import ConfigError

    return ConfigError(message)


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


def _seed(text: str) -> int:
    """A ``--seed``: an integer in [0, SEED_MAX] (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"expected {SEED_RANGE}, found {text!r}")
    return value


def _check_env_id(env_id: str) -> None:
    from ilqg_envs.envs.registry import ENV_SPECS

    if env_id not in ENV_SPECS:
        raise _usage(f"--env: env_id: expected one of {sorted(ENV_SPECS)}, found {env_id!r}")


def _env_kwargs(env_id: str, pairs) -> dict:
    """The ``--env-kwarg`` pairs of ``env_id`` as typed values (bool options: :data:`BOOL_WORDS`)."""
    _check_env_id(env_id)
    return read_options(pairs, env_bool_options(env_id), "--env-kwarg")


#: How Python names a keyword a callable does not take.
_UNEXPECTED_KEYWORD = re.compile(r"unexpected keyword argument '(\w+)'")


def _make_env(env_id: str, kw: dict):
    """The env ``env_id`` made with the typed options ``kw``: an option the env does not take and
    a value it refuses are user errors, told apart."""
    import ilqg_envs as il
    from ilqg_envs.errors import IlqgError

    try:
        return il.make(env_id, **kw)
    except TypeError as exc:
        unknown = _UNEXPECTED_KEYWORD.search(str(exc))
        if unknown:
            raise _usage(
                f"--env-kwarg: {env_id} does not accept [{unknown.group(1)!r}] (an unknown option)"
            ) from None
        raise _usage(f"--env-kwarg: {env_id} refused the options {kw}: {exc}") from None
    except IlqgError as exc:
        if not kw:
            raise
        raise _usage(f"--env-kwarg: {env_id}: {exc}") from None


def _benchmark_env_kwargs(env_id: str) -> dict:
    """The options the RL benchmark makes ``env_id`` with ({} for an env it does not use)."""
    from baselines.experiments.rl_benchmark import ENV_KWARGS, ENVS

    names = [name for name, eid in ENVS.items() if eid == env_id]
    return dict(ENV_KWARGS.get(names[0], {})) if names else {}


def _rl_env_kwargs(env_id: str, pairs) -> tuple[dict, str]:
    """The options ``train`` and ``evaluate`` make ``env_id`` with (the RL benchmark's, then the
    ``--env-kwarg`` pairs) and a line saying where each came from."""
    given = _env_kwargs(env_id, pairs)
    defaults = {k: v for k, v in _benchmark_env_kwargs(env_id).items() if k not in given}
    show = lambda kw: ", ".join(f"{k}={v!r}" for k, v in kw.items())  # noqa: E731
    parts = []
    if defaults:
        parts.append(f"{show(defaults)} (the RL benchmark's defaults; override with --env-kwarg)")
    if given:
        parts.append(f"{show(given)} (--env-kwarg)")
    return {**defaults, **given}, "env options: " + ("; ".join(parts) or "the env's defaults")


@contextlib.contextmanager
def _errors_name(path: Path, inside: Path | None = None):
    """OSErrors of the block name ``path`` (the user's ``--out``) instead of a temporary name: every
    one, or with ``inside`` only those about files under that folder (as ``path`` / their
    relative name)."""
    try:
        yield
    except OSError as exc:
        name = exc.filename
        if inside is None:
            name = path
        elif name is not None and Path(name).is_relative_to(inside):
            name = path / Path(name).relative_to(inside)
        else:
            raise
        raise OSError(exc.errno, exc.strerror, str(name)) from None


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
    from baselines.demo import run_demo

    out_dir = check_out_folder(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary = run_demo(out_dir, seed=args.seed, table=_table, quick=args.quick)
    print()
    print(_table(summary, ["step", "wall time"]))
    print(f"demo finished in {time.perf_counter() - t0:.0f} s; tables above, figures in {out_dir}")
    return 0


def _scenario_list() -> str:
    """The built-in scenarios, what each is and the options it takes (``make-game --list``)."""
    import inspect
    import textwrap

    from baselines.cli_options import scenario_options
    from ilqg_envs.scenarios import SCENARIOS

    lines = ["scenarios (ilqg make-game SCENARIO [--seed S] [--option KEY=VALUE ...]):"]
    for name, builder in SCENARIOS.items():
        doc = (inspect.getdoc(builder) or "").split("\n\n")[0]
        lines.append(f"  {name}: {' '.join(doc.replace('``', '').split())}")
        options = "options: " + (", ".join(scenario_options(name)) or "none")
        lines += textwrap.wrap(options, 96, initial_indent=" " * 4, subsequent_indent=" " * 6)
    return "\n".join(lines)


def _scenario_kwargs(name: str, args) -> dict:
    """The builder keywords of ``make-game``: the ``--option`` pairs (typed) and ``--seed``."""
    from baselines.cli_options import scenario_options

    options = scenario_options(name)
    bools = {k for k, (_, is_bool) in options.items() if is_bool}
    kw = read_options(args.option, bools, "--option")
    unknown = sorted(set(kw) - set(options))
    if unknown:
        raise _usage(
            f"--option: the scenario {name!r} has no option {unknown}; its options: "
            f"{', '.join(options) or 'none'}"
        )
    if args.seed is not None:
        if "seed" not in options:
            raise _usage(f"--seed: the scenario {name!r} draws nothing at random (it has no seed)")
        if "seed" in kw:
            raise _usage("--seed: given twice (also as --option seed=...); give one")
        kw["seed"] = args.seed
    return kw


def cmd_make_game(args) -> int:
    import ilqg_envs as il
    from ilqg_envs.errors import IlqgError
    from ilqg_envs.scenarios import SCENARIOS

    if args.list or args.scenario is None:
        print(_scenario_list())
        return 0
    out = check_out_file(args.out)
    kw = _scenario_kwargs(args.scenario, args)
    try:
        game = SCENARIOS[args.scenario](**kw).game
    except (TypeError, IlqgError) as exc:
        raise _usage(f"--option: the scenario {args.scenario!r} refused {kw}: {exc}") from None
    with _errors_name(out):
        il.save_game(out, game)
    shared = game.constraints.n_constraints if game.is_constrained else 0
    rows = [
        ["scenario", args.scenario],
        ["options", ", ".join(f"{k}={v!r}" for k, v in kw.items()) or "the defaults"],
        ["players N, states n, horizon T", f"{game.n_players}, {game.n_states}, {game.T}"],
        ["shared constraint rows", shared],
        ["game file", str(out)],
    ]
    print(_table(rows, ["game", "value"]))
    print(f"next: ilqg solve {out}  |  ilqg identify {out}")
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
        with _errors_name(Path(args.out)):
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
        with _errors_name(Path(args.out)):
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


def _learners(vec_env) -> list[str]:
    """The agents an SB3 model learns for, read from its VecEnv (shared or single-agent)."""
    if hasattr(vec_env, "learners"):
        return list(vec_env.learners)
    first = getattr(vec_env, "envs", [None])[0]
    agent = getattr(getattr(first, "unwrapped", None), "agent", None)
    return [] if agent is None else [agent]


def _rollout_steps(model) -> int:
    """The env steps an SB3 model collects between two checks of its budget: ``learn`` trains a
    whole number of these, so it rounds ``total_timesteps`` up to a multiple."""
    n_envs = int(model.n_envs)
    n_steps = getattr(model, "n_steps", None)  # on-policy (PPO): whole rollouts
    if n_steps:
        return int(n_steps) * n_envs
    freq = getattr(model, "train_freq", None)  # off-policy (SAC): train_freq steps per round
    if freq is not None and freq.unit.value == "step":
        return int(freq.frequency) * n_envs
    return n_envs


class _Progress:
    """One tqdm bar per trained model (SB3's own bar needs ``rich``, not a dependency): its total
    is the steps the model will train (the budget rounded up to whole rollouts), its label the
    algorithm and the agents it learns for; :meth:`close` ends a bar left open by an error."""

    def __init__(self, algo: str):
        self.algo = algo
        self.bar = None

    def callback(self):
        from stable_baselines3.common.callbacks import BaseCallback
        from tqdm import tqdm

        progress = self

        class TqdmProgress(BaseCallback):
            def _on_training_start(self) -> None:
                per = _rollout_steps(self.model)
                asked = self.locals.get("total_timesteps", 0) - self.model.num_timesteps
                agents = ", ".join(_learners(self.training_env)) or "all agents"
                progress.bar = tqdm(
                    total=math.ceil(asked / per) * per,
                    desc=f"{progress.algo} {agents}",
                    unit="steps",
                    dynamic_ncols=True,
                )

            def _on_step(self) -> bool:
                progress.bar.update(self.training_env.num_envs)
                return True

            def _on_training_end(self) -> None:
                progress.close()

        return TqdmProgress()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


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


@contextlib.contextmanager
def _staged(out: Path):
    """A temporary folder beside ``out`` whose entries move into ``out`` when the block ends; on an
    error or Ctrl-C it goes, with the folders made for ``out``.  Errors name ``out``."""
    created = [p for p in reversed(out.parents) if not p.exists()]  # outermost first
    done = False
    try:
        with _errors_name(out):
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
        try:
            with _errors_name(out, inside=tmp):
                yield tmp
            with _errors_name(out):
                _move_into(tmp, out)
            done = True
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    finally:
        if not done and created:
            shutil.rmtree(created[0], ignore_errors=True)


def _train_models(args, env_fn, tmp: Path) -> list:
    """Train the models of ``ilqg train`` into ``tmp``; returns the TrainedModels."""
    from baselines.sb3_agents import train_per_agent, train_shared

    kw = dict(algo=args.algo, total_timesteps=args.timesteps, seed=args.seed, progress_bar=False)
    progress = _Progress(args.algo)
    if not args.no_progress:
        kw["callback"] = progress.callback()
    try:
        if args.mode == "shared":
            save = tmp / f"{args.algo.lower()}_shared"
            return [train_shared(env_fn, log_dir=tmp / "logs", save_path=save, **kw)]
        return list(train_per_agent(env_fn, log_dir=tmp / "logs", save_dir=tmp, **kw).values())
    finally:
        progress.close()


def _steps_note(models, asked: int) -> str:
    """The steps each model trained, and why that differs from ``--timesteps`` when it does."""
    trained = sorted({int(m.model.num_timesteps) for m in models})
    per = sorted({_rollout_steps(m.model) for m in models})
    text = f"{' / '.join(map(str, trained))} steps per model"
    if trained != [asked]:
        text += (
            f" ({asked} asked, rounded up to whole rollouts of {' / '.join(map(str, per))} steps, "
            "as stable-baselines3 trains)"
        )
    return text


def cmd_train(args) -> int:
    import torch

    out = check_out_folder(args.out)
    env_kwargs, options_note = _rl_env_kwargs(args.env, args.env_kwarg)
    _make_env(args.env, env_kwargs).close()  # a bad option fails here, before training
    print(f"training {args.algo} ({args.mode}) on {args.env}; {options_note}", flush=True)
    torch.set_num_threads(1)
    env_fn = lambda: _make_env(args.env, env_kwargs)  # noqa: E731
    t0 = time.perf_counter()
    with _staged(out) as tmp:
        models = _train_models(args, env_fn, tmp)
        rows = [
            [str(out / Path(m.model_path).relative_to(tmp)), ", ".join(m.agents)] for m in models
        ]
    rows = [r + [int(m.model.num_timesteps)] for r, m in zip(rows, models)]
    print(_table(rows, ["saved model", "agents", "steps trained"]))
    print(
        f"trained {args.algo} ({args.mode}) on {args.env}: {_steps_note(models, args.timesteps)}, "
        f"in {time.perf_counter() - t0:.1f} s"
    )
    print(options_note)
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


def _model_fits(env, model, path: Path) -> None:
    """Raise unless ``model`` acts in ``env``: its agents exist and its observation and action
    sizes are theirs."""
    import numpy as np

    unknown = [a for a in model.agents if a not in env.possible_agents]
    if unknown:
        raise _usage(
            f"--policy: {str(path)!r} controls {unknown}, which the env does not have "
            f"(its agents: {list(env.possible_agents)}; a model of another env?)"
        )
    extra = len(model.agents) if model.agent_index else 0  # the one-hot agent index
    for a, amap in zip(model.agents, model.action_maps):
        obs = int(np.prod(env.observation_space(a).shape)) + extra
        want = int(np.prod(model.model.observation_space.shape))
        act = int(np.prod(env.action_space(a).shape))
        if obs != want or act != np.size(amap.center):
            raise _usage(
                f"--policy: {str(path)!r} was trained for {a} with {want} observations and "
                f"{np.size(amap.center)} actions, the env's {a} has {obs} and {act} "
                "(a model of another env?)"
            )


def _models_by_agent(env, paths) -> dict:
    """{agent: (path, TrainedModel)} of the ``--policy`` models: each fits the env and no agent
    is controlled twice."""
    from baselines.sb3_agents import TrainedModel

    by_agent = {}
    for path in paths:
        model = TrainedModel.load(path)
        _model_fits(env, model, path)
        for a in model.agents:
            if a in by_agent:
                raise _usage(
                    f"--policy: {a} is controlled by both {str(by_agent[a][0])!r} and "
                    f"{str(path)!r}; give at most one model per agent"
                )
            by_agent[a] = (path, model)
    return by_agent


def _evaluated_policy(args, env, view) -> tuple[object, dict]:
    """The joint policy of ``--policy`` and {agent: what it plays} (for the output)."""
    from baselines.expert import InverseLQGExpert
    from baselines.sb3_agents import joint_policy
    from ilqg_envs.wrappers.policies import StrategyPolicy

    spec = parse_policy(args.policy)
    if spec == "nash":
        return StrategyPolicy(view), dict.fromkeys(env.possible_agents, "Nash strategy")
    if spec == "expert":
        played = dict.fromkeys(env.possible_agents, "inverse-LQG expert")
        return InverseLQGExpert.from_strategy(env), played
    by_agent = _models_by_agent(env, spec)
    policy = joint_policy(
        {a: m for a, (_, m) in by_agent.items()},
        fallback=StrategyPolicy(view),
        agents=env.possible_agents,
    )
    played = {
        a: Path(by_agent[a][0]).name if a in by_agent else "Nash strategy (no model)"
        for a in env.possible_agents
    }
    return policy, played


def cmd_evaluate(args) -> int:
    import torch

    from baselines.metrics import evaluate_policy, is_linear_env
    from ilqg_envs.wrappers.policies import game_view

    parse_policy(args.policy)  # a bad --policy fails before the env is made
    env_kwargs, options_note = _rl_env_kwargs(args.env, args.env_kwarg)
    env = _make_env(args.env, env_kwargs)
    torch.set_num_threads(1)
    view = game_view(env)
    policy, played = _evaluated_policy(args, env, view)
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
            played[r["agent"]],
        ]
        for r in rep.rows()
    ]
    header = ["agent", "return", "s.e.", "Nash return", "gap to Nash", "Nash gap (affine fit)"]
    print(_table(rows, header + ["played by"]))
    fallback = [a for a, what in played.items() if what == "Nash strategy (no model)"]
    if fallback:
        print(f"no model given for {', '.join(fallback)}: played the Nash strategy of the game")
    print(_reference_note(args.env, view, linear))
    if reason:
        print(f"Nash gap (affine fit) n/a: {reason}")
    print(
        f"{args.episodes} episodes, seed {args.seed} (independent episode seeds: "
        f"SeedSequence({args.seed}).spawn); {options_note}"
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
    seed = _seed
    env_kwarg_help = (
        "an option of the env (repeatable), e.g. constrained=false; a bool option takes "
        f"{BOOL_WORDS}"
    )

    p = sub.add_parser(
        "demo", help="the main job at demo size: equilibrium, env, RL, reward recovery, transfer"
    )
    p.add_argument("--seed", type=seed, default=0, help=f"seed of every step ({SEED_RANGE})")
    p.add_argument("--quick", action="store_true", help="smoke-test sizes (not a result)")
    p.add_argument("--out", default="results", help="output folder")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "make-game",
        help="write the game of a built-in scenario to a file (for solve and identify)",
        description="Write the LQ game of a scenario of ilqg_envs.scenarios to a .npz or .json "
        "file.\n\n" + "(`ilqg make-game --list` lists the scenarios and their options)",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        choices=_scenario_names(),
        metavar="SCENARIO",
        help=f"a built-in scenario: {', '.join(_scenario_names())} (none: the list)",
    )
    p.add_argument("--list", action="store_true", help="list the scenarios and their options")
    p.add_argument(
        "--seed",
        type=seed,
        default=None,
        help=f"the scenario's random draw, for those that have one ({SEED_RANGE}; none: the "
        "scenario's default)",
    )
    p.add_argument(
        "--option",
        type=split_option,
        action="append",
        metavar="KEY=VALUE",
        help=f"an option of the scenario (repeatable), e.g. horizon=10; a bool takes {BOOL_WORDS}",
    )
    p.add_argument("--out", default="game.npz", help="the game file to write (.npz or .json)")
    p.set_defaults(func=cmd_make_game)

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

    p = sub.add_parser(
        "train",
        help="train stable-baselines3 agents on a registered env",
        description="Train stable-baselines3 agents on a registered env, made with the options "
        "the RL benchmark uses for it (ilqg/LinearGaussian-v0: constrained=False, the game its "
        "reward describes) unless --env-kwarg says otherwise.",
    )
    p.add_argument("--env", required=True, help="env id (see `ilqg envs`)")
    p.add_argument(
        "--env-kwarg",
        type=split_option,
        action="append",
        metavar="KEY=VALUE",
        help=env_kwarg_help,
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
    p.add_argument("--seed", type=seed, default=0, help=f"training seed ({SEED_RANGE})")
    p.add_argument(
        "--out",
        default="runs/train",
        help="folder for models and logs (written when training ends)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "evaluate",
        help="evaluate the Nash strategy, the inverse-LQG expert or saved SB3 models",
        description="Evaluate a policy on a registered env, made with the options the RL "
        "benchmark uses for it (as `ilqg train`) unless --env-kwarg says otherwise.  Models "
        "must fit the env, at most one per agent; agents without a model play the Nash strategy.",
    )
    p.add_argument("--env", required=True, help="env id (see `ilqg envs`)")
    p.add_argument(
        "--env-kwarg",
        type=split_option,
        action="append",
        metavar="KEY=VALUE",
        help=env_kwarg_help,
    )
    p.add_argument("--policy", default="nash", help=POLICY_CHOICES)
    p.add_argument(
        "--episodes", type=_int_at_least(MIN_EPISODES), default=100, help="evaluation episodes"
    )
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="root of the episode seeds (episode e: child e of numpy's SeedSequence(seed); "
        f"{SEED_RANGE})",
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


def _scenario_names() -> list[str]:
    from ilqg_envs.scenarios import SCENARIOS

    return list(SCENARIOS)


def main(argv=None) -> int:
    from ilqg_envs.errors import IlqgError
    from ilqg_envs.extras import EXTRA_OF, missing_extra_message

    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    parser = build_parser()
    if argv[:1] == ["tables"]:  # everything after `tables` belongs to baselines.tables, verbatim
        args = argparse.Namespace(command="tables", args=argv[1:], func=cmd_tables)
    else:
        args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:  # the commands' own cleanup has run; a traceback says nothing more
        print(f"ilqg {args.command}: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except IlqgError as exc:
        print(f"ilqg {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:  # an optional package of an extra that is not installed
        if (exc.name or "").split(".")[0] not in EXTRA_OF:
            raise
        message = missing_extra_message(exc.name, f"ilqg {args.command}")
        print(f"ilqg {args.command}: error: {message}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"ilqg {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
