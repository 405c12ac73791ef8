"""Reward recovery: PPO on the true reward vs PPO on the identified reward, both evaluated on the
true reward (and AIRL from the ``imitation`` package when it is importable).

    python -m baselines.experiments.benchmark_reward_recovery            # default (~10 min on 2 cores)
    python -m baselines.experiments.benchmark_reward_recovery --quick    # smoke test (< 1 min)

Setting: the paper's 3-player linear-Gaussian game (Section IV.A, unconstrained, game seed 0).
The identified costs theta_hat come from demonstrations of the equilibrium collected in the env
(least-squares policy estimate, then Algorithm 1).  For each agent k, PPO learns agent k's policy
while the others play the equilibrium (:class:`~ilqg_envs.wrappers.SingleAgentEnv`), once on the
true reward and once on ``IdentifiedReward(env, theta_hat)``, with the same seeds and budget.
Against equilibrium opponents the optimum of agent k is its own equilibrium strategy, whose
return is known exactly (-expected_costs), so every method reports its gap to that optimum on
the true reward, the paired difference to PPO-on-true-reward (common evaluation seeds), and the
exact suboptimality of its behaviour fitted as an affine policy (the Nash gap of agent k).
Training curves are the true-reward return of the deterministic policy, evaluated periodically.

Writes ``reward_recovery.csv``, ``reward_recovery.json``, ``reward_recovery_curves.png`` and
``reward_recovery_returns.png`` to ``--out`` (default ``results/baselines``).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.expert import InverseLQGExpert
from baselines.metrics import fit_affine_strategy, mean_se, run_episodes
from baselines.results import run_metadata, write_csv, write_json
from baselines.sb3_agents import PeriodicEvaluation, TrainedModel, train_single_agent
from ilqg_envs.core.best_response import nash_gap
from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.envs import make_paper_linear_env
from ilqg_envs.errors import ConfigError
from ilqg_envs.wrappers import (
    IdentifiedReward,
    SingleAgentEnv,
    StrategyPolicy,
    equilibrium_strategy,
    game_view,
)

IMITATION_PIP = (
    "`pip install imitation` (1.0.1, the latest) would downgrade gymnasium 1.4.0 -> 0.29.1 and "
    "stable-baselines3 2.9.2 -> 2.2.1 (its requirements pin gymnasium~=0.29 and stable-baselines3~=2.2.1); "
    "`pip install --no-deps imitation==1.0.1` installs without downgrading and its AIRL runs here"
)


def env_fn():
    return make_paper_linear_env(constrained=False)


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in every result file)."""

    QUICK: ClassVar[dict] = dict(
        timesteps=2048,
        agents=("agent_0",),
        eval_episodes=30,
        demo_episodes=20,
        curve_points=4,
        curve_episodes=10,
    )
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/baselines", "output folder")
    seed: int = param(0, "training seed (agent k uses seed + 1000 k)", min=0)
    timesteps: int = param(150_000, "learner steps per run", min=1)
    agents: tuple[str, ...] = param(
        ("agent_0", "agent_1", "agent_2"),
        "learning agents (comma-separated)",
        choices=("agent_0", "agent_1", "agent_2"),
    )
    eval_episodes: int = param(300, "final evaluation episodes", min=2)
    demo_episodes: int = param(100, "demonstration episodes of the identification", min=1)
    irl: str = param(
        "auto",
        "run AIRL from `imitation` (auto: when importable)",
        choices=("auto", "airl", "none"),
    )
    curve_points: int = param(12, "points of each training curve", min=1)
    curve_episodes: int = param(30, "evaluation episodes per training-curve point", min=1)

    def check(self) -> None:
        if not self.agents:
            raise ConfigError(
                "agents: expected at least one of agent_0, agent_1, agent_2, found ()"
            )


def parse(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


def learner_returns(policy_k, agent, nash, n, seed):
    """Agent ``agent``'s true-reward returns (n,) with the others on the equilibrium."""
    env = env_fn()
    pols = {a: (policy_k if a == agent else nash) for a in env.possible_agents}
    ep = run_episodes(env, pols, n, seed)
    return ep, ep.returns[:, env.possible_agents.index(agent)]


def model_policy(model, action_map, agent):
    return TrainedModel(model, "PPO", (agent,), [action_map]).policy()


def exact_suboptimality(ep, agent_index, game, view):
    """Exact Nash gap of agent k for its behaviour fitted as an affine policy (others: equilibrium)."""
    xs, us = ep.game_data(view)
    fit = fit_affine_strategy(xs, us, game.input_dims)
    return float(nash_gap(game, fit.strategy)[agent_index]), float(fit.relative_residual.mean())


def run_airl(agent, demos_env_seed, args, demonstrator, eval_fn, log_dir):
    """AIRL (imitation) for agent ``agent`` on its SingleAgentEnv, from the demonstrator's episodes (the same
    seeds as the identification's demonstrations): (policy, curve, seconds)."""
    import torch
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.data import types
    from imitation.rewards.reward_nets import BasicShapedRewardNet
    from imitation.util import logger as imitation_logger
    from imitation.util.networks import RunningNorm
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.sb3_agents import DEFAULT_HYPERPARAMETERS

    torch.manual_seed(args.seed)
    view = SingleAgentEnv(env_fn(), agent)
    trajs = []
    for e in range(args.demo_episodes):
        o, _ = view.reset(seed=demos_env_seed + e)
        obs, acts, done = [o], [], False
        while not done:
            a = view.action_map.to_normalised(demonstrator(agent, o)).astype(np.float32)
            o, _, te, tr, _ = view.step(a)
            obs.append(o)
            acts.append(a)
            done = te or tr
        trajs.append(
            types.Trajectory(obs=np.array(obs), acts=np.array(acts), infos=None, terminal=True)
        )
    venv = DummyVecEnv([lambda: Monitor(SingleAgentEnv(env_fn(), agent)) for _ in range(4)])
    learner = PPO(
        "MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0, **DEFAULT_HYPERPARAMETERS["PPO"]
    )
    net = BasicShapedRewardNet(
        venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm
    )
    airl = AIRL(
        demonstrations=trajs,
        demo_batch_size=256,
        gen_replay_buffer_capacity=1024,
        n_disc_updates_per_round=4,
        venv=venv,
        gen_algo=learner,
        reward_net=net,
        allow_variable_horizon=True,
        init_tensorboard=False,
        custom_logger=imitation_logger.configure(str(log_dir), ["csv"]),
    )
    curve = []
    round_steps = airl.gen_train_timesteps
    every = max(1, args.timesteps // args.curve_points // round_steps)

    def cb(r):
        if r % every == 0:
            curve.append(
                ((r + 1) * round_steps, eval_fn(model_policy(learner, view.action_map, agent)))
            )

    t0 = time.perf_counter()
    with contextlib.redirect_stderr(io.StringIO()):  # imitation's own per-round progress bars
        airl.train(args.timesteps, callback=cb)
    return model_policy(learner, view.action_map, agent), curve, time.perf_counter() - t0


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`run` computed: one row per (agent, method), the training curves, the identification."""

    config: Config
    rows: list
    curves: dict
    identification: dict
    irl: dict
    methods: list
    optimum: np.ndarray
    all_agents: list
    seeds: dict


def run(cfg: Config) -> Result:
    """Identify, train every method for every agent, evaluate on the true reward (SB3 logs and models
    are written under ``cfg.out``)."""
    import torch
    from tqdm import tqdm

    args = cfg
    torch.set_num_threads(1)
    out = Path(cfg.out)
    env = env_fn()
    game, view = env.game, game_view(env)
    nash_s = equilibrium_strategy(game)
    nash = StrategyPolicy(view, nash_s)
    optimum = -expected_costs(game, nash_s)
    demo_seed, eval_seed, curve_seed = 50_000, 10_000, 20_000

    t0 = time.perf_counter()
    expert = InverseLQGExpert.from_demonstrations(
        env, n_episodes=args.demo_episodes, seed=demo_seed
    )
    ident = expert.identification
    theta = expert.game.costs
    ident_info = {
        "success": bool(ident.success),
        "max_qp_residual": ident.max_qp_residual,
        "policy_estimate_relative_residual": float(expert.estimate.relative_residual.max()),
        "K_error_vs_truth": float(np.abs(expert.strategy.K_all - nash_s.K_all).max()),
        "seconds": time.perf_counter() - t0,
    }

    irl = args.irl
    irl_status = None
    if irl != "none":
        if importlib.util.find_spec("imitation") is None:
            irl_status = f"imitation not importable: {IMITATION_PIP}"
            if irl == "airl":
                raise ConfigError(
                    f"irl: expected 'auto' or 'none' ('airl' needs imitation), found 'airl'; {irl_status}"
                )
            irl = "none"
        else:
            irl = "airl"
            irl_status = f"imitation importable ({IMITATION_PIP})"

    methods = ["ppo_true", "ppo_identified"] + (["airl"] if irl == "airl" else [])
    rows, curves = [], {}
    bar = tqdm(
        total=len(args.agents) * len(methods),
        desc="reward recovery",
        unit="run",
        disable=not cfg.progress,
    )
    for agent in args.agents:
        k = env.possible_agents.index(agent)
        seed_k = args.seed + 1000 * k
        every = max(1, args.timesteps // args.curve_points)

        def eval_fn(policy, n=args.curve_episodes):
            return float(learner_returns(policy, agent, nash, n, curve_seed)[1].mean())

        ref_ep, ref = learner_returns(nash, agent, nash, args.eval_episodes, eval_seed)
        base = {}
        for method in methods:
            t0 = time.perf_counter()
            if method == "airl":
                pol, curve, secs = run_airl(
                    agent, demo_seed, args, nash, eval_fn, out / "logs" / f"airl_{agent}"
                )
            else:
                wrapper = (
                    (lambda e: IdentifiedReward(e, theta)) if method == "ppo_identified" else None
                )
                holder = {}

                def cb_eval(model):
                    return eval_fn(model_policy(model, holder["map"], agent))

                holder["map"] = SingleAgentEnv(env_fn(), agent).action_map
                cb = PeriodicEvaluation(cb_eval, every)
                tm = train_single_agent(
                    env_fn,
                    agent,
                    others=None,
                    algo="PPO",
                    total_timesteps=args.timesteps,
                    seed=seed_k,
                    n_envs=4,
                    log_dir=out / "logs" / f"{method}_{agent}",
                    save_path=out / "models" / f"{method}_{agent}",
                    env_wrapper=wrapper,
                    callback=cb,
                )
                pol, curve, secs = tm.policy(), cb.curve, time.perf_counter() - t0
            ep, r = learner_returns(pol, agent, nash, args.eval_episodes, eval_seed)
            m, se = mean_se(r)
            sub, fit_res = exact_suboptimality(ep, k, game, view)
            base[method] = r
            d_m, d_se = mean_se(r - base["ppo_true"]) if method != "ppo_true" else (0.0, 0.0)
            rows.append(
                {
                    "agent": agent,
                    "method": method,
                    "return_mean": float(m),
                    "return_se": float(se),
                    "optimum": float(optimum[k]),
                    "gap_to_optimum": float(m - optimum[k]),
                    "diff_vs_ppo_true": float(d_m),
                    "diff_vs_ppo_true_se": float(d_se),
                    "exact_suboptimality": sub,
                    "affine_fit_relative_residual": fit_res,
                    "equilibrium_mc_return": float(ref.mean()),
                    "timesteps": args.timesteps,
                    "train_seconds": round(secs, 2),
                }
            )
            curves[f"{method}/{agent}"] = curve
            bar.update(1)
    bar.close()

    seeds = {
        "train": args.seed,
        "demonstrations": demo_seed,
        "evaluation": eval_seed,
        "curves": curve_seed,
    }
    return Result(
        cfg,
        rows,
        curves,
        ident_info,
        {"method": irl, "status": irl_status},
        methods,
        optimum,
        list(env.possible_agents),
        seeds,
    )


def write_files(result: Result, out) -> dict:
    """``reward_recovery.csv`` and ``reward_recovery.json`` with the run's metadata; {name: path}."""
    out = Path(out)
    meta = run_metadata(result.config, seeds=result.seeds)
    return {
        "csv": write_csv(out / "reward_recovery.csv", result.rows, meta),
        "json": write_json(
            out / "reward_recovery.json",
            {
                "rows": result.rows,
                "curves": result.curves,
                "identification": result.identification,
                "irl": result.irl,
                "optimum": result.optimum.tolist(),
            },
            meta,
        ),
    }


def make_figures(result: Result, out) -> dict:
    """The training curves and the final returns; {name: path}."""
    return plot(
        Path(out),
        result.rows,
        result.curves,
        list(result.config.agents),
        result.methods,
        result.optimum,
        result.all_agents,
    )


def headline(result: Result) -> str:
    lines = [
        f"{r['agent']:8s} {r['method']:15s} return {r['return_mean']:9.3f} +- {r['return_se']:.3f}  "
        f"optimum {r['optimum']:8.3f}  gap {r['gap_to_optimum']:8.3f}  exact subopt {r['exact_suboptimality']:.4f}"
        for r in result.rows
    ]
    lines += [f"identification: {result.identification}", f"irl: {result.irl['status']}"]
    return "\n".join(lines)


def main(argv=None) -> list:
    """Parse ``argv``, run, write the files and figures, print the rows; returns the rows."""
    cfg = parse(argv)
    result = run(cfg)
    write_files(result, cfg.out)
    make_figures(result, cfg.out)
    print(headline(result))
    print(
        f"wrote {cfg.out}/reward_recovery.{{csv,json}}, reward_recovery_curves.png, reward_recovery_returns.png"
    )
    return result.rows


def plot(out, rows, curves, agents, methods, optimum, all_agents):
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, len(agents), figsize=(4.2 * len(agents), 3.4), squeeze=False)
    for ax, agent in zip(axes[0], agents):
        opt = optimum[all_agents.index(agent)]
        for method in methods:
            c = np.asarray(curves[f"{method}/{agent}"])
            if len(c):
                ax.plot(c[:, 0], c[:, 1] - opt, marker="o", ms=3, label=method)
        ax.axhline(0.0, color="k", ls="--", lw=1, label="optimum (equilibrium)")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_title(agent)
        ax.set_xlabel("learner steps")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("true-reward return - optimum")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Training curves on the true reward (others at equilibrium)")
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    files = {"curves": save_figure(fig, out / "reward_recovery_curves.png")}

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    width = 0.8 / len(methods)
    x = np.arange(len(agents))
    for j, method in enumerate(methods):
        rs = [next(r for r in rows if r["agent"] == a and r["method"] == method) for a in agents]
        ax.bar(
            x + j * width,
            [r["gap_to_optimum"] for r in rs],
            width,
            yerr=[2 * r["return_se"] for r in rs],
            label=method,
            capsize=3,
        )
    ax.set_xticks(x + 0.4 - width / 2)
    ax.set_xticklabels(agents)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylabel("true return - optimum (+-2 se)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    files["returns"] = save_figure(fig, out / "reward_recovery_returns.png")
    return files


if __name__ == "__main__":
    main()
