"""Reproduce the paper's Table I and Fig. 7 (Section IV.C): costs identified on the lab floor, transferred
to the robots on paper, fabric and a wet floor.

    python -m baselines.experiments.reproduce_robots            # full run (seconds)
    python -m baselines.experiments.reproduce_robots --quick    # smoke run

Pipeline:

1. The robots' LQ game on the lab floor (``ilqg_envs.scenarios.unicycle``; three JetBots, deviation
   coordinates along a straight nominal, T = 25, dt = 0.2 s) and its feedback Nash policy (the
   expert).  ``identify`` (Algorithm 1, unconstrained) recovers theta_id from that policy alone.
2. For each surface s (lab floor, paper, fabric, wet floor; only the wheel gains, hence only B,
   change): epsilon_s = eq. (15) of the surface's game against the lab floor's (the
   gains are calibrated so that this column is the paper's), the expert's Nash policy
   NE(A, B_s, theta_E) with its exact expected costs J^i_E(s) (the "expected" trajectory, dark in
   Fig. 7), and the identified costs' Nash policy NE(A, B_s, theta_id), which drives the robots.
3. A **run** r = 0..runs-1 is one seeded noisy episode of the nonlinear robots
   (``UnicycleRobotsEnv`` on surface s: the unicycle kinematics with the surface's wheel gains,
   forward Euler by default, wheel commands clipped to [-1, 1], x_0 ~ N(xbar_0, Sigma0), process
   noise w_t ~ N(0, W)), reset with seed ``10**6 seed + r``, controlled by NE(A, B_s, theta_id).
   Its realised cost C^i_r is robot i's return negated: the expert's LQ cost of eq. (2) on the
   realised deviations from the nominal (the same theta_E on every surface).  The run's cost value
   perturbation is eq. (16) with the executed run in place of the identified
   expectation, Delta_r = sum_i [J^i_E(s) - C^i_r]: expected-with-expert minus executed-with-
   identified, as Fig. 7 compares them.
4. Table I's column is the average over the runs of |Delta_r| (the paper reports positive values,
   also on the lab floor where no perturbation exists, so it averages magnitudes of run-to-run
   deviations).  Next to it: the signed mean of Delta_r with its standard error; Definition 2
   exactly on the linear model, sum_i J^i_E(NE(A, B_s, theta_E)) - J^i_E(NE(A, B_s, theta_id)); and
   Definition 2 by Monte Carlo on the nonlinear robots (the expert's policy run with the same seeds,
   ``cost_value_perturbation_mc(paired=True)``).  ``--precision-runs`` more runs estimate the
   population value of the average |Delta| (how far a 10-run average can be from it).

Outputs in ``--out`` (default ``results/robots/``): ``fig7_trajectories.png``, ``table1.csv`` (one
row per surface), ``runs.csv`` (one row per surface and run) and ``robots.json`` (every number,
with version, git commit, seeds and configuration).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from tqdm import tqdm

from baselines.config import ExperimentConfig, param
from baselines.plotting import pyplot, save_figure
from baselines.results import run_metadata, write_csv, write_json
from ilqg_envs.core.evaluate import expected_costs, propagate
from ilqg_envs.core.game import LQGame
from ilqg_envs.core.inverse import identify, reproduction_errors
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.core.transfer import cost_value_perturbation, cost_value_perturbation_mc
from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv
from ilqg_envs.scenarios.unicycle import (
    SURFACES,
    TABLE_I_EPSILON,
    dynamics_epsilon,
    unicycle_scenario,
)

#: The paper's Table I, column "Avg. cost value perturbation" (mean over 10 real-robot runs).
TABLE_I_PERTURBATION = {"lab_floor": 0.77, "paper": 2.46, "fabric": 6.13, "wet_floor": 42.25}
LABELS = {
    "lab_floor": "Lab floor (expert)",
    "paper": "Paper",
    "fabric": "Fabric",
    "wet_floor": "Wet floor",
}
COLORS = ("tab:blue", "tab:green", "tab:red")


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in every result file)."""

    QUICK: ClassVar[dict] = dict(precision_runs=20)
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/robots", "output folder")
    seed: int = param(0, "base seed of the runs", min=0)
    runs: int = param(10, "runs per surface in Table I (the paper's 10)", min=2)
    precision_runs: int = param(200, "runs for the population estimate of avg |Delta|", min=2)
    integrator: str = param(
        "euler",
        "nonlinear robots: forward Euler (the linearised model) or RK4",
        choices=("euler", "rk4"),
    )
    surfaces: tuple[str, ...] = param(
        SURFACES, "surfaces of Table I (comma-separated)", choices=SURFACES
    )
    identify_tau: float = param(
        1.0, "identify(tau=...): scale of the identified costs", gt=0.0, flag="--tau"
    )


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


def run_episodes(env: UnicycleRobotsEnv, strategy, seeds) -> dict:
    """One episode per seed with the LQ strategy: realised costs (R, N), states (R, T+1, n), clipped steps (R,)."""
    sc = env.scenario
    agents = env.possible_agents
    N = len(agents)
    costs = np.zeros((len(seeds), N))
    states = np.zeros((len(seeds), sc.T + 1, sc.game.n_states))
    clipped = np.zeros(len(seeds), dtype=int)
    for k, s in enumerate(seeds):
        env.reset(seed=int(s))
        while env.agents:
            u = sc.absolute_inputs(strategy, env.t, env.state())
            _, rew, _, _, info = env.step({a: u[2 * i : 2 * i + 2] for i, a in enumerate(agents)})
            for i, a in enumerate(agents):
                costs[k, i] -= rew[a]
                clipped[k] += bool(info[a]["clipped"])
        states[k] = env.trajectory()[0]
    return {"costs": costs, "states": states, "clipped": clipped}


def measure_surface(
    cfg: Config, lab, surface: str, identified_costs, seeds, precision_seeds
) -> dict:
    sc = lab.on_surface(surface)
    game = sc.game
    expert = solve_nash(game).strategy
    ident = solve_nash(LQGame(game.dynamics, identified_costs)).strategy
    J_E = expected_costs(game, expert)
    exact = cost_value_perturbation(game, identified_costs)
    env = UnicycleRobotsEnv(scenario=sc, integrator=cfg.integrator, dtype=np.float64)
    run_id = run_episodes(env, ident, seeds)
    run_ex = run_episodes(env, expert, seeds)
    prec = run_episodes(env, ident, precision_seeds)
    env.close()
    delta = J_E.sum() - run_id["costs"].sum(axis=1)
    delta_p = J_E.sum() - prec["costs"].sum(axis=1)
    mc = cost_value_perturbation_mc(run_ex["costs"], run_id["costs"], paired=True)
    mean_x = propagate(game, expert).mean_states + sc.reference_states
    n = len(delta)
    goals = sc.goals
    final = run_id["states"][:, -1].reshape(n, -1, 3)[..., :2]
    return {
        "surface": surface,
        "scenario": sc,
        "expected_states": mean_x,
        "run_states": run_id["states"],
        "runs": [
            {
                "surface": surface,
                "run": k,
                "seed": int(seeds[k]),
                "expected_total": float(J_E.sum()),
                "executed_total": float(run_id["costs"][k].sum()),
                "delta": float(delta[k]),
                "abs_delta": float(abs(delta[k])),
                "expert_executed_total": float(run_ex["costs"][k].sum()),
                "paired_difference": float(run_ex["costs"][k].sum() - run_id["costs"][k].sum()),
                "clipped_steps": int(run_id["clipped"][k]),
                "final_goal_distance_max": float(np.linalg.norm(final[k] - goals, axis=-1).max()),
            }
            for k in range(n)
        ],
        "summary": {
            "surface": surface,
            "epsilon": dynamics_epsilon(game, lab.game),
            "paper_epsilon": TABLE_I_EPSILON[surface],
            "gains_left": float(sc.gains[0, 0]),
            "gains_right": float(sc.gains[0, 1]),
            "avg_abs_perturbation": float(np.abs(delta).mean()),
            "paper_perturbation": TABLE_I_PERTURBATION[surface],
            "mean_perturbation": float(delta.mean()),
            "se_perturbation": float(delta.std(ddof=1) / np.sqrt(n)),
            "precision_runs": len(delta_p),
            "precision_avg_abs": float(np.abs(delta_p).mean()),
            "precision_avg_abs_se": float(np.abs(delta_p).std(ddof=1) / np.sqrt(len(delta_p))),
            "precision_mean": float(delta_p.mean()),
            "precision_mean_se": float(delta_p.std(ddof=1) / np.sqrt(len(delta_p))),
            "expected_total": float(J_E.sum()),
            "executed_mean_total": float(run_id["costs"].sum(axis=1).mean()),
            "def2_exact": exact.total,
            "def2_mc": mc.total,
            "def2_mc_se": mc.total_se,
            "policy_gap_K": exact.policy_gap_K,
            "mean_clipped_steps": float(run_id["clipped"].mean()),
            "mean_final_goal_distance_max": float(
                np.linalg.norm(final - goals, axis=-1).max(axis=1).mean()
            ),
            "expected_final_goal_distance_max": float(
                np.linalg.norm(mean_x[-1].reshape(-1, 3)[:, :2] - goals, axis=-1).max()
            ),
        },
    }


def figure7(results: list[dict], path: Path):
    plt = pyplot()
    k = len(results)
    cols = 2 if k > 1 else 1
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.6 * cols, 4.4 * rows + 0.5), squeeze=False, layout="constrained"
    )
    for ax, res in zip(axes.ravel(), results):
        sc = res["scenario"]
        N = sc.n_robots
        ex = res["expected_states"].reshape(-1, N, 3)
        runs = res["run_states"].reshape(res["run_states"].shape[0], -1, N, 3)
        for i in range(N):
            c = COLORS[i % 3]
            for r, tr in enumerate(runs):
                ax.plot(
                    tr[:, i, 0],
                    tr[:, i, 1],
                    color=c,
                    alpha=0.35,
                    lw=0.9,
                    label="executed, identified costs" if (i == 0 and r == 0) else None,
                )
            ax.plot(
                ex[:, i, 0],
                ex[:, i, 1],
                color=c,
                lw=2.2,
                alpha=1.0,
                label="expected, expert costs" if i == 0 else None,
            )
            ax.plot(*sc.starts[i, :2], "o", color=c, ms=4, label="start" if i == 0 else None)
            ax.plot(*sc.goals[i], "x", color="k", ms=6, label="goal" if i == 0 else None)
        s = res["summary"]
        ax.set_title(
            f"{LABELS.get(res['surface'], res['surface'])}: $\\epsilon$ = {s['epsilon']:.3g}\n"
            f"mean |cost value perturbation| = {s['avg_abs_perturbation']:.3g}",
            fontsize=10,
        )
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_xlabel("$p_x$ [m]")
        ax.set_ylabel("$p_y$ [m]")
    for ax in axes.ravel()[k:]:
        ax.axis("off")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(
        handles,
        [lab + " (one colour per robot)" if lab.startswith("executed") else lab for lab in labels],
        loc="outside lower center",
        ncol=4,
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(
        "Fig. 7: robots on each surface: expected trajectory under the expert's costs (dark) vs\n"
        f"{len(results[0]['run_states'])} executed runs under the identified costs (light)"
    )
    return save_figure(fig, path)


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`run` computed: one measurement per surface (see :func:`measure_surface`) and the headline."""

    config: Config
    surfaces: list
    headline: dict
    data: dict
    seeds: dict


def run(cfg: Config) -> Result:
    """Identify on the lab floor, then measure every surface (no files)."""
    t_start = time.perf_counter()
    lab = unicycle_scenario("lab_floor")
    expert = solve_nash(lab.game).strategy
    ident = identify(lab.game.dynamics, expert, tau=cfg.identify_tau)
    if not ident.success:
        raise RuntimeError(f"identify failed on the robots' lab-floor game: {ident.message}")
    rep = {k: float(v) for k, v in reproduction_errors(ident).items() if k != "solution"}
    seeds = [10**6 * cfg.seed + r for r in range(cfg.runs)]
    precision_seeds = [10**6 * cfg.seed + 500_000 + r for r in range(cfg.precision_runs)]
    results = []
    for surface in tqdm(cfg.surfaces, desc="surfaces", disable=not cfg.progress, file=sys.stderr):
        results.append(measure_surface(cfg, lab, surface, ident.costs, seeds, precision_seeds))
    table = [r["summary"] for r in results]
    headline = {
        "table": {
            s["surface"]: {
                k: s[k]
                for k in (
                    "epsilon",
                    "paper_epsilon",
                    "avg_abs_perturbation",
                    "paper_perturbation",
                    "mean_perturbation",
                    "se_perturbation",
                    "precision_avg_abs",
                    "precision_avg_abs_se",
                    "precision_mean",
                    "precision_mean_se",
                    "def2_exact",
                    "def2_mc",
                    "def2_mc_se",
                )
            }
            for s in table
        },
        "runs": cfg.runs,
        "precision_runs": cfg.precision_runs,
        "wall_time_s": time.perf_counter() - t_start,
    }
    data = {
        "headline": headline,
        "table1": table,
        "identification": {
            "success": ident.success,
            "constraint_set": ident.constraint_set,
            "max_qp_residual": ident.max_qp_residual,
            "reproduction_errors": rep,
            "tau": cfg.identify_tau,
        },
        "runs": [row for r in results for row in r["runs"]],
    }
    seed_info = {
        "base": cfg.seed,
        "runs": seeds,
        "precision_runs": f"10**6 * seed + 500000 + r, r < {cfg.precision_runs}",
    }
    return Result(cfg, results, headline, data, seed_info)


def make_figures(result: Result, out) -> dict:
    """Fig. 7, written to ``out``; {name: path}."""
    return {"fig7": figure7(result.surfaces, Path(out) / "fig7_trajectories.png")}


def write_files(result: Result, out) -> dict:
    """``table1.csv``, ``runs.csv`` and ``robots.json`` with the run's metadata; {name: path}."""
    out = Path(out)
    meta = run_metadata(result.config, result.seeds)
    return {
        "table1_csv": write_csv(out / "table1.csv", result.data["table1"], meta),
        "runs_csv": write_csv(out / "runs.csv", result.data["runs"], meta),
        "json": write_json(out / "robots.json", result.data, meta),
    }


def headline(h: dict) -> str:
    """Table I as printed lines (ours beside the paper's real robots)."""
    lines = [
        f"Table I ({h['runs']} runs per surface; ours vs the paper's real robots)",
        f"{'surface':20s} {'eps':>7s} {'paper':>7s} {'avg |D|':>9s} {'paper':>7s} {'mean D +- SE':>17s} "
        f"{'Def.2 exact':>12s} {'Def.2 MC +- SE':>19s}",
    ]
    for s, v in h["table"].items():
        lines.append(
            f"{LABELS.get(s, s):20s} {v['epsilon']:7.3f} {v['paper_epsilon']:7.3f} "
            f"{v['avg_abs_perturbation']:9.4g} {v['paper_perturbation']:7.2f} "
            f"{v['mean_perturbation']:9.3g} +- {v['se_perturbation']:<6.2g}"
            f"{v['def2_exact']:12.3g} {v['def2_mc']:11.3g} +- {v['def2_mc_se']:<6.2g}"
        )
    lines.append(f"wall time {h['wall_time_s']:.1f} s")
    return "\n".join(lines)


def main(argv=None) -> dict:
    """Parse ``argv``, run, write the figures and files, print the headline; returns the headline
    numbers (also in ``robots.json``) with ``files``: {name: path}."""
    from baselines.experiments import run_main

    return run_main(sys.modules[__name__], argv)


if __name__ == "__main__":
    main()
