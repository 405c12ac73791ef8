"""Reproduce the paper's Section IV.A (Fig. 2, Fig. 3): cost identification in the constrained LQG game.

    python -m baselines.experiments.reproduce_constrained            # full run (100 + 100 games, about 1 min on 2 cores)
    python -m baselines.experiments.reproduce_constrained --quick    # smoke run (seconds)

Pipeline, for each of ``n_games`` randomised games of the paper's example
(``paper_linear_game(seed)``: N = 3, x in R^3, A = I, B^i = e_i, diagonal Q, R uniform in
[0.5, 1.5], l = 0, the ordering constraints E[x^1 - x^2] >= 0.5, E[x^2 - x^3] >= 0.5 for t = 1..20):

1. the generalized Nash equilibrium (``solve_gne``: exact C~, d~, Lemke);
2. Algorithm 1 (``identify``, default options: box constraints falling back to PSD, our dual step);
3. the paper's dual step (``Identification.with_dual("paper")``, eq. (12)) on the same QPs;
4. each identified game re-solved (``solve_gne``) and compared with the ground truth: relative
   deviations of the policy [K, alpha], the mean states and the mean inputs (Fig. 2), and the
   absolute norm differences the paper plots.  "Reproduces" means all three relative deviations
   are <= ``reproduce_tol`` (1e-6).

Then (beyond the paper):

* the same dual-step comparison on ``random_games`` random constrained games (``random_game``:
  coupled dynamics, nonzero true l, some inactive constraints), where the paper's implicit l = 0
  fails;
* sample complexity on the paper's example (game ``seed``): demonstrations with Gaussian noise on
  the recorded inputs (``input_noise``), ``estimate_strategy`` + ``identify``
  (``identify_from_demonstrations``, ``active_tol = demo_active_tol``), and the relative policy
  error of the re-solved identified game against the true equilibrium, over ``sample_sizes`` x
  ``sample_repeats`` (log-log, with a fitted slope and the n^{-1/2} reference).

Outputs in ``--out`` (default ``results/constrained/``): ``fig2_residuals_deviations.png``,
``fig3_episodes.png``, ``sample_complexity.png``, ``paper_games.csv`` (one row per game),
``random_games.csv``, ``sample_complexity.csv`` and ``constrained.json`` (every per-game number,
the summary counts, timings, configuration, version and git commit).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from tqdm import tqdm

from baselines.cells import compare_reproduction, constrained_game_cell, flat_strategy
from baselines.config import ExperimentConfig, param
from baselines.plotting import pyplot, save_figure
from baselines.results import run_metadata, write_csv, write_json
from baselines.sweep import EXECUTORS, run_sweep
from ilqg_envs.core.estimate import identify_from_demonstrations, sample_demonstrations
from ilqg_envs.core.evaluate import simulate
from ilqg_envs.core.gne import solve_gne
from ilqg_envs.core.inverse import identify
from ilqg_envs.errors import ConfigError
from ilqg_envs.scenarios.linear_gaussian import PAPER_NOISE, paper_linear_game, random_game


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in every result file)."""

    QUICK: ClassVar[dict] = dict(
        n_games=5, episodes=3, random_games=6, sample_sizes=(100, 400, 1600), sample_repeats=2
    )
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/constrained", "output folder")
    seed: int = param(0, "first game seed", min=0)
    n_games: int = param(100, "randomised paper games", min=1)
    horizon: int = param(20, "horizon T of the paper's example", min=1)
    noise: float = param(PAPER_NOISE, "process-noise scale of the paper's example", min=0.0)
    episodes: int = param(5, "games drawn in Fig. 3 (at most n_games)", min=1)
    reproduce_tol: float = param(
        1e-6, "relative deviation below which a re-solved game reproduces", gt=0.0
    )
    random_games: int = param(100, "random constrained games for the dual-step comparison", min=1)
    random_constraints: int = param(4, "shared constraints per random game", min=1)
    sample_sizes: tuple[int, ...] = param(
        (50, 100, 200, 400, 800, 1600, 3200),
        "demonstration counts of the sample-complexity study",
        min=4,
    )
    sample_repeats: int = param(5, "demonstration sets per sample size", min=1)
    input_noise: float = param(
        0.05, "std of the Gaussian noise on the demonstrated inputs", min=0.0
    )
    demo_active_tol: float = param(1e-2, "active_tol of identify_from_demonstrations", gt=0.0)
    executor: str = param(
        "serial",
        "how the paper games run: serial, a local process pool, or Ray",
        choices=list(EXECUTORS),
    )
    workers: int | None = param(None, "pool size for --executor process/ray", min=1)
    address: str | None = param(
        None, "Ray cluster address for --executor ray (default: a local instance)"
    )

    def check(self) -> None:
        if self.episodes > self.n_games:
            raise ConfigError(
                f"episodes: expected at most n_games = {self.n_games}, found {self.episodes}"
            )
        if not self.sample_sizes:
            raise ConfigError("sample_sizes: expected at least one size >= n + 1 = 4, found ()")


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


# ----------------------------------------------------------------------------------------------


def run_paper_games(cfg: Config):
    """The randomised paper games through the sweep executor (``--executor``): one cell per game,
    each finished row appended to ``paper_games.jsonl`` so an interrupted run resumes."""
    cells = [
        dict(seed=s, horizon=cfg.horizon, noise=cfg.noise, reproduce_tol=cfg.reproduce_tol)
        for s in range(cfg.seed, cfg.seed + cfg.n_games)
    ]
    rows = run_sweep(
        constrained_game_cell,
        cells,
        Path(cfg.out) / "paper_games.jsonl",
        executor=cfg.executor,
        max_workers=cfg.workers,
        address=cfg.address,
        progress=cfg.progress,
        desc="paper games",
    )
    episodes = []
    for seed in range(
        cfg.seed, cfg.seed + cfg.episodes
    ):  # Fig. 3: strategies are not kept in the rows
        game = paper_linear_game(seed=seed, horizon=cfg.horizon, noise=cfg.noise)
        gne = solve_gne(game)
        ident = identify(game.dynamics, gne.strategy, game.constraints)
        episodes.append(
            (
                seed,
                game,
                gne.strategy,
                compare_reproduction(game, gne.strategy, ident, cfg.reproduce_tol)["strategy"],
            )
        )
    return rows, episodes


def run_random_games(cfg: Config):
    """Dual-step comparison on random constrained games with nonzero l and some inactive rows."""
    rows = []
    seed = 10_000 + cfg.seed
    bar = tqdm(total=cfg.random_games, desc="random games", disable=not cfg.progress)
    while len(rows) < cfg.random_games:
        seed += 1
        rng = np.random.default_rng(seed)
        N, n, T = int(rng.integers(2, 4)), int(rng.integers(2, 5)), int(rng.integers(4, 11))
        m = [int(rng.integers(1, min(2, n) + 1)) for _ in range(N)]
        game = random_game(
            N, n, m, T, seed=seed, constrained=True, n_constraints=min(cfg.random_constraints, T)
        )
        gne = solve_gne(game)
        if gne.active.all():
            continue  # keep games with some inactive constraints
        ident = identify(game.dynamics, gne.strategy, game.constraints)
        paper = ident.with_dual("paper")
        ours_cmp = compare_reproduction(game, gne.strategy, ident, cfg.reproduce_tol)
        paper_cmp = compare_reproduction(game, gne.strategy, paper, cfg.reproduce_tol)
        rows.append(
            dict(
                seed=seed,
                N=N,
                n=n,
                m="+".join(map(str, m)),
                T=T,
                n_constraints=game.constraints.n_constraints,
                n_active=int(gne.active.sum()),
                identify_success=ident.success,
                constraint_set=ident.constraint_set,
                qp_residual_max=ident.max_qp_residual,
                ours_dual_status=ident.dual_status,
                ours_policy=ours_cmp["policy"],
                ours_reproduces=ours_cmp["reproduces"],
                paper_dual_status=paper.dual_status,
                paper_policy=paper_cmp["policy"],
                paper_reproduces=paper_cmp["reproduces"],
                paper_resolve_error=paper_cmp["resolve_error"],
            )
        )
        bar.update(1)
    bar.close()
    return rows


def run_sample_complexity(cfg: Config):
    game = paper_linear_game(seed=cfg.seed, horizon=cfg.horizon, noise=cfg.noise)
    truth = solve_gne(game).strategy
    ref = flat_strategy(truth)
    rows = []
    jobs = [(n, r) for n in cfg.sample_sizes for r in range(cfg.sample_repeats)]
    for n, r in tqdm(jobs, desc="sample complexity", disable=not cfg.progress):
        rng = np.random.default_rng([cfg.seed, n, r])
        X, U = sample_demonstrations(game, truth, n, input_noise=cfg.input_noise, seed=rng)
        ident = identify_from_demonstrations(
            game.dynamics, X, U, game.constraints, active_tol=cfg.demo_active_tol
        )
        c = compare_reproduction(game, truth, ident, cfg.reproduce_tol)
        rows.append(
            dict(
                n_demonstrations=n,
                repeat=r,
                identify_success=ident.success,
                constraint_set=ident.constraint_set,
                estimation_error=float(
                    np.linalg.norm(flat_strategy(ident.strategy) - ref) / np.linalg.norm(ref)
                ),
                identification_error=c["policy"],
                mean_state_error=c["mean_states"],
                input_error=c["inputs"],
                resolve_error=c["resolve_error"],
                message=ident.message[:200],
            )
        )
    return rows


# ----------------------------------------------------------------------------------------------
# figures


def _log_box(ax, data, labels, title, floor=1e-17):
    vals = [np.log10(np.maximum(np.asarray(d, float)[np.isfinite(d)], floor)) for d in data]
    ax.boxplot(vals, tick_labels=labels, showfliers=True)
    ax.set_title(title, fontsize=10)
    ax.set_ylabel("log10 of the value")
    ax.grid(alpha=0.3, axis="y")
    ax.tick_params(axis="x", labelsize=8)


def fig2(rows, path):
    plt = pyplot()

    def col(k):
        return [r[k] for r in rows]

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4), layout="constrained")
    _log_box(
        axes[0],
        [
            col("qp_residual_max"),
            col("qp_relative_residual_max"),
            col("ours_lcp_residual"),
            col("paper_lcp_residual"),
        ],
        [
            "stage QP\nresidual",
            "stage QP residual\n(relative)",
            "dual step\nresidual (ours)",
            "dual LCP residual\n(paper's, eq. (12))",
        ],
        "(a) optimisation residuals (largest over t and players)",
    )
    devs = ["policy\n[K, alpha]", "mean\nstates", "mean\ninputs"]
    _log_box(
        axes[1],
        [col("ours_policy"), col("ours_mean_states"), col("ours_inputs")],
        devs,
        "(b) relative deviation of the re-solved game\nfrom the ground truth, our dual step",
    )
    _log_box(
        axes[2],
        [col("paper_policy"), col("paper_mean_states"), col("paper_inputs")],
        devs,
        "(c) the same with the paper's dual step",
    )
    fig.suptitle(
        f"Fig. 2: {len(rows)} randomised constrained games of the paper's example "
        "(values below 1e-17 drawn at 1e-17)"
    )
    return save_figure(fig, path)


def fig3(episodes, path):
    plt = pyplot()
    fig, axes = plt.subplots(
        1, len(episodes), figsize=(3.6 * len(episodes), 3.4), sharey=True, squeeze=False
    )
    colors = ["C0", "C1", "C2"]
    for ax, (seed, game, truth, hat) in zip(axes[0], episodes):
        true_roll = simulate(game, truth, 1, seed=seed).states[0]
        t = np.arange(game.T + 1)
        for k in range(3):
            ax.plot(
                t,
                true_roll[:, k],
                color=colors[k],
                lw=2.2,
                alpha=0.6,
                label=f"state $x^{k + 1}$, true equilibrium",
            )
        if hat is not None:
            id_roll = simulate(game, hat, 1, seed=seed).states[0]  # same seed: same x_0 and noise
            for k in range(3):
                ax.plot(
                    t,
                    id_roll[:, k],
                    color="k",
                    lw=0.9,
                    ls="--",
                    label="identified game, re-solved" if k == 0 else None,
                )
        ax.set_title(f"game {seed}")
        ax.set_xlabel("time step t")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("state")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(
        "Fig. 3: episodes under the true GNE and under the re-solved identified game (same noise)",
        y=1.04,
    )
    return save_figure(fig, path)


def fig_sample_complexity(rows, path):
    plt = pyplot()
    sizes = sorted({r["n_demonstrations"] for r in rows})
    fig, ax = plt.subplots(figsize=(5.6, 4))
    for key, lab, c, style in (
        ("estimation_error", "estimated policy", "C1", "-s"),
        ("identification_error", "re-solved identified game", "C0", "--o"),
    ):
        pts = [(r["n_demonstrations"], r[key]) for r in rows if np.isfinite(r[key])]
        ax.scatter(*zip(*pts), s=10, color=c, alpha=0.4)
        med = [
            np.median(
                [r[key] for r in rows if r["n_demonstrations"] == n and np.isfinite(r[key])]
                or [np.nan]
            )
            for n in sizes
        ]
        ax.plot(sizes, med, style, color=c, ms=4, label=f"{lab} (median)")
    slope, med0 = sample_complexity_slope(rows)
    ref = med0 * (np.asarray(sizes, float) / sizes[0]) ** -0.5
    ax.plot(sizes, ref, "k:", label=r"$\propto n^{-1/2}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of demonstrations n")
    ax.set_ylabel("relative policy error")
    ax.set_title(f"Sample complexity (fitted slope {slope:.2f})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def sample_complexity_slope(rows):
    """Least-squares slope of log median identification error against log n, and the first median."""
    sizes = sorted({r["n_demonstrations"] for r in rows})
    med = np.array(
        [
            np.nanmedian([r["identification_error"] for r in rows if r["n_demonstrations"] == n])
            for n in sizes
        ]
    )
    ok = np.isfinite(med)
    if ok.sum() < 2:
        return float("nan"), float(med[0])
    return float(np.polyfit(np.log(np.asarray(sizes)[ok]), np.log(med[ok]), 1)[0]), float(
        med[ok][0]
    )


# ----------------------------------------------------------------------------------------------


def _stats(values):
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    if v.size == 0:
        return dict(median=None, max=None, min=None)
    return dict(median=float(np.median(v)), max=float(v.max()), min=float(v.min()))


def summarise(cfg, paper_rows, random_rows, sc_rows, timings):
    def count(rows, key):
        return int(sum(bool(r[key]) for r in rows))

    slope, _ = sample_complexity_slope(sc_rows)
    return dict(
        paper_games=dict(
            n=len(paper_rows),
            ours_reproduces=count(paper_rows, "ours_reproduces"),
            paper_reproduces=count(paper_rows, "paper_reproduces"),
            identify_success=count(paper_rows, "identify_success"),
            constraint_sets={
                s: sum(r["constraint_set"] == s for r in paper_rows) for s in ("box", "psd")
            },
            **{
                k: _stats([r[k] for r in paper_rows])
                for k in (
                    "qp_residual_max",
                    "qp_relative_residual_max",
                    "ours_lcp_residual",
                    "paper_lcp_residual",
                    "ours_policy",
                    "ours_mean_states",
                    "ours_inputs",
                    "paper_policy",
                    "paper_mean_states",
                    "paper_inputs",
                    "gne_complementarity",
                    "gne_feasibility",
                    "time_solve_gne_s",
                    "time_identify_s",
                )
            },
        ),
        random_games=dict(
            n=len(random_rows),
            ours_reproduces=count(random_rows, "ours_reproduces"),
            paper_reproduces=count(random_rows, "paper_reproduces"),
            identify_success=count(random_rows, "identify_success"),
        ),
        sample_complexity=dict(
            fitted_slope=slope,
            input_noise=cfg.input_noise,
            median_identification_error={
                int(n): float(
                    np.nanmedian(
                        [r["identification_error"] for r in sc_rows if r["n_demonstrations"] == n]
                    )
                )
                for n in sorted({r["n_demonstrations"] for r in sc_rows})
            },
            identify_success=count(sc_rows, "identify_success"),
            runs=len(sc_rows),
        ),
        timings_s=timings,
    )


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`run` computed: the per-game rows of each study, Fig. 3's episodes and the summary."""

    config: Config
    paper_rows: list
    episodes: list  # (seed, game, true strategy, re-solved identified strategy or None)
    random_rows: list
    sample_rows: list
    summary: dict
    seeds: dict


def run(cfg: Config) -> Result:
    """The three studies (computation only; the paper games' resume file goes to ``cfg.out``)."""
    t0 = time.perf_counter()
    paper_rows, episodes = run_paper_games(cfg)
    t1 = time.perf_counter()
    random_rows = run_random_games(cfg)
    t2 = time.perf_counter()
    sc_rows = run_sample_complexity(cfg)
    t3 = time.perf_counter()
    timings = dict(
        paper_games=t1 - t0, random_games=t2 - t1, sample_complexity=t3 - t2, total=t3 - t0
    )
    seeds = dict(
        paper_games=[cfg.seed, cfg.seed + cfg.n_games - 1],
        random_games_from=10_001 + cfg.seed,
        sample_complexity_game=cfg.seed,
    )
    return Result(
        cfg,
        paper_rows,
        episodes,
        random_rows,
        sc_rows,
        summarise(cfg, paper_rows, random_rows, sc_rows, timings),
        seeds,
    )


def make_figures(result: Result, out) -> dict:
    """Fig. 2, Fig. 3 and the sample-complexity plot, written to ``out``; {name: path}."""
    out = Path(out)
    return {
        "fig2": fig2(result.paper_rows, out / "fig2_residuals_deviations.png"),
        "fig3": fig3(result.episodes, out / "fig3_episodes.png"),
        "sample_complexity": fig_sample_complexity(
            result.sample_rows, out / "sample_complexity.png"
        ),
    }


def write_files(result: Result, out) -> dict:
    """The CSVs (one row per game / run) and ``constrained.json``, with the run's metadata; {name: path}."""
    out = Path(out)
    meta = run_metadata(result.config, seeds=result.seeds)
    return {
        "paper_games_csv": write_csv(out / "paper_games.csv", result.paper_rows, meta),
        "random_games_csv": write_csv(out / "random_games.csv", result.random_rows, meta),
        "sample_complexity_csv": write_csv(out / "sample_complexity.csv", result.sample_rows, meta),
        "json": write_json(
            out / "constrained.json",
            dict(
                summary=result.summary,
                paper_games=result.paper_rows,
                random_games=result.random_rows,
                sample_complexity=result.sample_rows,
            ),
            meta,
        ),
    }


def headline(summary: dict) -> str:
    """The headline numbers as printed lines."""
    pg, rg = summary["paper_games"], summary["random_games"]
    return "\n".join(
        [
            f"paper's example, {pg['n']} games: our dual step reproduces {pg['ours_reproduces']}, "
            f"the paper's {pg['paper_reproduces']} (max QP residual {pg['qp_residual_max']['max']:.1e}, "
            f"max policy deviation ours {pg['ours_policy']['max']:.1e})",
            f"random constrained games (l != 0, some rows inactive), {rg['n']} games: ours {rg['ours_reproduces']}, "
            f"the paper's {rg['paper_reproduces']}",
            f"sample complexity: fitted slope {summary['sample_complexity']['fitted_slope']:.2f} (n^-1/2 is -0.5)",
            f"total {summary['timings_s']['total']:.1f} s",
        ]
    )


def main(argv=None) -> dict:
    """Parse ``argv``, run, write the figures and files, print the headline; returns the summary."""
    cfg = parse_args(argv)
    result = run(cfg)
    make_figures(result, cfg.out)
    write_files(result, cfg.out)
    print(headline(result.summary))
    print(f"results in {cfg.out}/")
    return result.summary


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
