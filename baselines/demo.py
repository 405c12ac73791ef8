"""The main job at demo size: one short, real run of each thing users come for.

``ilqg demo`` (``make demo``) runs five steps and writes their tables and figures to ``--out``:

1. **equilibrium and identification**: the generalized Nash equilibrium of the paper's constrained
   linear-Gaussian game, and Algorithm 1 recovering costs and dual that reproduce it;
2. **an env episode**: the equilibrium of the intersection's LQ game driving the nonlinear
   three-car world (``ilqg/IntersectionNonlinear-v0``), with a picture of the episode;
3. **RL against the equilibrium**: PPO with one shared policy trained briefly on
   ``ilqg/LinearGaussian-v0`` and scored against the exact equilibrium (the RL benchmark's
   scores, at a demo budget far below the benchmark's);
4. **one reward-recovery cell**: Algorithm 1 and behaviour cloning on partial observations of the
   paper's linear game, scored on held-out dynamics;
5. **one transfer curve**: the cost value perturbation of the intersection's identified costs
   against the size of a dynamics perturbation, with Monte Carlo over perturbation draws.

Every step is seeded; the full-size experiments are ``ilqg reproduce`` (``make reproduce``).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import ilqg_envs as il
from baselines.plotting import plot_mean_trajectories, pyplot, save_figure
from ilqg_envs.scenarios import intersection_scenario, paper_linear_game
from ilqg_envs.wrappers import StrategyPolicy

#: PPO env steps of the demo's training step (the RL benchmark's runs take 250,000).
DEMO_TIMESTEPS = 100_000
#: ... and with ``--quick`` (a smoke test of the steps, not a result).
QUICK_TIMESTEPS = 768


@dataclass(frozen=True)
class DemoStep:
    """One step: a title, what it shows, ``run(out, seed, quick) -> (rows, header, files)``."""

    title: str
    what: str
    run: Callable[[Path, int, bool], tuple[list[list], list[str], list[Path]]]


def step_equilibrium(out: Path, seed: int, quick: bool = False):
    game = paper_linear_game(seed=seed, constrained=True)
    gne = il.solve_gne(game)
    ident = il.identify(game.dynamics, gne.strategy, game.constraints)
    err = il.reproduction_errors(ident, gne.strategy)
    J = il.expected_costs(game, gne.strategy)
    rows = [[f"agent_{i}", float(J[i])] for i in range(game.n_players)]
    rows += [
        ["identified: largest QP residual", float(ident.max_qp_residual)],
        ["identified: policy reproduction error", float(err["policy"])],
        ["identified: mean-state reproduction error", float(err["mean_states"])],
        ["shared constraints active", int(np.sum(ident.active))],
    ]
    fig = plot_mean_trajectories(
        il.propagate(game, gne.strategy),
        out / "demo_equilibrium_mean_states.png",
        title="Paper's constrained game: generalized Nash mean states, one-sigma bands",
    )
    return rows, ["quantity", "value"], [fig]


def step_env_episode(out: Path, seed: int, quick: bool = False):
    env = il.make("ilqg/IntersectionNonlinear-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    policy = StrategyPolicy(env)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    frames, at = [], {0, env.T // 2, env.T - 1}
    while env.agents:
        if env.t in at:
            frames.append(env.render())
        obs, rew, _, _, _ = env.step(policy.act(obs))
        for a, r in rew.items():
            returns[a] += float(r)
    env.close()
    plt = pyplot()
    fig, axes = plt.subplots(1, len(frames), figsize=(4 * len(frames), 4))
    for ax, frame, t in zip(axes, frames, sorted(at)):
        ax.imshow(frame)
        ax.set_title(f"t = {t}")
        ax.set_axis_off()
    fig.suptitle("IntersectionNonlinear-v0: the LQ game's equilibrium driving the nonlinear cars")
    path = save_figure(fig, out / "demo_intersection_episode.png")
    rows = [[a, r] for a, r in returns.items()]
    return rows, ["agent", "episode return"], [path]


def step_rl(out: Path, seed: int, quick: bool = False):
    import torch

    from baselines.experiments import rl_benchmark as rl

    torch.set_num_threads(1)
    cfg = rl.parse_args(
        ["--envs", "LinearGaussian", "--algos", "PPO", "--sharing", "shared", "--seeds", "2"]
        + ["--seed", str(seed), "--ppo-budget", str(QUICK_TIMESTEPS if quick else DEMO_TIMESTEPS)]
        + ["--curve-points", "1"]
        + ["--hyperparameters", *rl.override_entries(rl.TUNED), "PPO.n_epochs=5"]
        + (["PPO.n_steps=64", "PPO.batch_size=64"] if quick else [])
        + ["--out", str(out / "demo_rl")]
    )
    row = rl.train_cell(rl.cells_of(cfg)[0])
    sc = row["score"]
    gap = sc["nash_gap_relative"]
    rows = [
        [a, sc["regret"][i], sc["regret_se"][i], "n/a" if gap is None else gap[i]]
        for i, a in enumerate(sc["agents"])
    ]
    header = ["agent", "regret vs Nash", "s.e.", "Nash gap of the affine fit / |J_Nash|"]
    return rows, header, []


def step_irl_cell(out: Path, seed: int, quick: bool = False):
    from ilqg_envs import irl

    ds = irl.make_dataset("paper_linear_game", "partial", 100, seed=seed)
    held = irl.held_out_dynamics(ds)
    rows = []
    for method in ("algorithm1", "behaviour_cloning"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            options = (
                {"joint_fallback": False} if method == "algorithm1" else {}
            )  # as the benchmark
            recovered = irl.METHODS[method](ds, **options)
        s = irl.score(ds, recovered, held)
        nominal = [
            _finite_or(v, "no equilibrium") for v in (s.policy_deviation, s.mean_state_deviation)
        ]
        rows.append([method, nominal[0], s.transfer_regret, nominal[1]])
    header = ["method", "policy deviation", "transfer regret (held out)", "mean-state deviation"]
    return rows, header, []


def _finite_or(value: float, text: str):
    """``value``, or ``text`` where the score is infinite (the recovered costs have no equilibrium
    on the nominal dynamics)."""
    return value if np.isfinite(value) else text


def step_transfer_curve(out: Path, seed: int, quick: bool = False):
    draws = 2 if quick else 10
    scenario = intersection_scenario()
    game = scenario.game
    nash = il.solve_nash(game)
    costs = il.identify(game.dynamics, nash.strategy).costs
    epsilons = np.array([1e-3, 3e-3, 1e-2, 3e-2, 1e-1])
    rng = np.random.default_rng(seed)
    values = np.empty((epsilons.size, draws))
    for k, eps in enumerate(epsilons):
        for d in range(draws):
            dyn = il.perturb_dynamics(game.dynamics, float(eps), seed=rng)
            values[k, d] = float(np.sum(il.cost_value_perturbation(game, costs, dyn).per_player))
    mean = values.mean(axis=1)
    se = values.std(axis=1, ddof=1) / np.sqrt(draws)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.errorbar(epsilons, np.abs(mean), yerr=se, marker="o", capsize=3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("dynamics perturbation epsilon")
    ax.set_ylabel("|summed cost value perturbation|")
    ax.set_title(f"Intersection: identified costs on perturbed dynamics ({draws} draws)")
    path = save_figure(fig, out / "demo_transfer_curve.png")
    rows = [[float(e), float(m), float(s)] for e, m, s in zip(epsilons, mean, se)]
    return rows, ["epsilon", "summed cost value perturbation", "s.e."], [path]


STEPS = (
    DemoStep(
        "equilibrium and identification",
        "GNE of the paper's constrained game; Algorithm 1 recovers costs that reproduce it",
        step_equilibrium,
    ),
    DemoStep(
        "an env episode",
        "the LQ equilibrium driving the nonlinear intersection, with a picture",
        step_env_episode,
    ),
    DemoStep(
        "RL against the equilibrium",
        f"PPO (shared) for {DEMO_TIMESTEPS} steps on LinearGaussian, scored against the exact Nash",
        step_rl,
    ),
    DemoStep(
        "one reward-recovery cell",
        "Algorithm 1 vs behaviour cloning, partial observations of the paper's linear game",
        step_irl_cell,
    ),
    DemoStep(
        "one transfer curve",
        "cost value perturbation of identified costs vs dynamics perturbation size",
        step_transfer_curve,
    ),
)


def plan() -> str:
    """What the demo will run, printed before it starts."""
    lines = [f"ilqg demo: {len(STEPS)} steps (the full-size experiments: `ilqg reproduce`)"]
    lines += [f"  {k}. {s.title}: {s.what}" for k, s in enumerate(STEPS, 1)]
    return "\n".join(lines)


def run_demo(out: Path, seed: int = 0, table=None, quick: bool = False) -> list[list]:
    """Run every step, print its table (``table(rows, header) -> str``), return the summary.

    ``quick`` shrinks the training and the Monte Carlo to smoke-test sizes."""
    print(plan(), flush=True)
    summary = []
    for k, step in enumerate(STEPS, 1):
        print(f"\n== {k}. {step.title}", flush=True)
        t0 = time.perf_counter()
        rows, header, files = step.run(out, seed, quick)
        if table is not None:
            print(table(rows, header))
        for f in files:
            print(f"figure: {f}")
        summary.append([f"{k}. {step.title}", f"{time.perf_counter() - t0:.1f} s"])
    return summary
