"""Fig. 5 on the authors' published intersection game next to ours: cost value perturbation vs epsilon.

    python -m baselines.experiments.authors_fig5            # full run (11 epsilons x 30 draws per game)
    python -m baselines.experiments.authors_fig5 --quick    # smoke run (3 epsilons x 3 draws)

For each game (``authors``: ``ilqg_envs.scenarios.authors_game("intersection")``, the authors' own
LQ game in our convention with the range-of-Q fix; ``ours``: ``intersection_scenario()``), the same
pipeline as ``reproduce_intersection`` step 2-4 and 6, with the same draw machinery
(:class:`~baselines.experiments.reproduce_intersection.Draws`): identify theta_id from the expert's
feedback Nash policy (``identify``, constraint set ``auto``: the box QPs, then the PSD SDP if they
do not explain the policy; the set used is recorded), then per nominal epsilon and realisation add
uniform noise of that size (jittered by +-1e-4) to every entry of A_t, B_t^i and of theta_id and
evaluate eq. (16) exactly with ``cost_value_perturbation``.  Reported: the
median |sum over players| per epsilon, its quartiles, the same relative to the expert's total
expected cost on the unperturbed game, and the linear-regime slope (``linear_regime``).

Outputs in ``--out`` (default ``results/authors_fig5/``): ``authors_fig5.png`` and
``authors_fig5.json`` (every number, with version, commit, seeds and configuration).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.experiments.reproduce_intersection import Draws, linear_regime
from baselines.plotting import pyplot, save_figure
from baselines.results import run_metadata, write_json
from ilqg_envs.core.inverse import identify, reproduction_errors
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.core.transfer import cost_value_perturbation
from ilqg_envs.scenarios.authors import authors_game
from ilqg_envs.scenarios.intersection import intersection_scenario

GAMES = ("authors", "ours")


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in the result file)."""

    QUICK: ClassVar[dict] = dict(epsilons=(0.001, 0.01, 0.1), realisations=3)
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/authors_fig5", "output folder")
    seed: int = param(0, "base seed of every draw", min=0)
    epsilons: tuple[float, ...] = param(
        (0.001, 0.005, 0.01, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2),
        "perturbation sizes (comma-separated)",
        gt=0.0,
    )
    realisations: int = param(30, "noise realisations per epsilon", min=1)
    jitter: float = param(1e-4, "jitter of each epsilon (read by the draws)", min=0.0)
    fit_max_epsilon: float = param(0.01, "largest epsilon of the linear fit", gt=0.0)
    linear_tolerance: float = param(
        1.5, "the linear regime ends where the median exceeds this x c epsilon", gt=1.0
    )

    def check(self) -> None:
        object.__setattr__(self, "epsilons", tuple(sorted(self.epsilons)))


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


def expert_game(name: str):
    if name == "authors":
        return authors_game("intersection").game
    return intersection_scenario().game


def run_game(name: str, cfg: Config) -> dict:
    t0 = time.perf_counter()
    game = expert_game(name)
    expert = solve_nash(game)
    ident = identify(game.dynamics, expert.strategy)
    if not ident.success:
        raise RuntimeError(f"identify failed on the {name} intersection game: {ident.message}")
    rep = reproduction_errors(ident)
    draws = Draws(cfg, game, ident.costs)
    samples = {
        e: [draws.get(e, r).cvp.abs_total for r in range(cfg.realisations)] for e in cfg.epsilons
    }
    med = [float(np.median(samples[e])) for e in cfg.epsilons]
    q = [np.quantile(samples[e], [0.25, 0.75]).tolist() for e in cfg.epsilons]
    expert_total = float(expert.expected_costs.sum())
    return {
        "T": game.T,
        "n": game.n_states,
        "constraint_set": ident.constraint_set,
        "policy_reproduction_error": float(rep["policy"]),
        "expert_total_cost": expert_total,
        "zero_epsilon_total": float(cost_value_perturbation(game, ident.costs, None).total),
        "epsilons": list(cfg.epsilons),
        "median_abs_total": med,
        "quartiles": q,
        "median_relative": [m / abs(expert_total) for m in med],
        "samples": {f"{e:g}": v for e, v in samples.items()},
        "regime": linear_regime(cfg.epsilons, med, cfg.fit_max_epsilon, cfg.linear_tolerance),
        "seconds": time.perf_counter() - t0,
    }


def figure(results: dict, path: Path, realisations: int) -> Path:
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    colors = {"authors": "tab:red", "ours": "tab:blue"}
    labels = {"authors": "authors' intersection game", "ours": "our intersection game"}
    for name, r in results.items():
        e = np.asarray(r["epsilons"])
        q = np.asarray(r["quartiles"])
        ax.plot(
            e,
            r["median_abs_total"],
            "o-",
            color=colors[name],
            ms=3,
            label=f"{labels[name]} (log-log slope {r['regime']['loglog_slope']:.2f} on $\\epsilon \\leq$ "
            f"{r['regime']['fit_max_epsilon']:g})",
        )
        ax.fill_between(e, q[:, 0], q[:, 1], color=colors[name], alpha=0.15)
        bx.plot(
            e,
            r["median_relative"],
            "o-",
            color=colors[name],
            ms=3,
            label=f"{labels[name]} (expert cost {r['expert_total_cost']:.4g})",
        )
    for a, yl, title in (
        (ax, "median |eq. (16)|", "(a) absolute, quartile bands"),
        (bx, "median |sum| / expert's total cost", "(b) relative to the expert's cost"),
    ):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("$\\epsilon$ (cost parameters and dynamics)")
        a.set_ylabel(yl)
        a.set_title(title, fontsize=10)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(
        f"Fig. 5 on the authors' intersection game and ours ({realisations} draws per $\\epsilon$)"
    )
    return save_figure(fig, path)


def main(argv=None) -> dict:
    """Run both games; write the figure and the JSON; return the headline numbers."""
    cfg = parse_args(argv)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {name: run_game(name, cfg) for name in GAMES}
    files = {"figure": str(figure(results, out / "authors_fig5.png", cfg.realisations))}
    headline = {
        name: {
            "expert cost": r["expert_total_cost"],
            "log-log slope (epsilon <= 0.01)": r["regime"]["loglog_slope"],
            **{
                f"median |sum| at epsilon = {e:g}": m
                for e, m in zip(r["epsilons"], r["median_abs_total"])
                if e in (0.001, 0.01, 0.1)
            },
        }
        for name, r in results.items()
    }
    files["json"] = str(
        write_json(
            out / "authors_fig5.json",
            {"headline": headline, "games": results, "files": files},
            run_metadata(cfg, seeds={"base": cfg.seed}),
        )
    )
    for name, r in results.items():
        cells = ", ".join(f"{e:g}: {m:.3g}" for e, m in zip(r["epsilons"], r["median_abs_total"]))
        print(
            f"{name}: identify -> {r['constraint_set']} (policy error {r['policy_reproduction_error']:.1e}); "
            f"expert cost {r['expert_total_cost']:.4g}; slope {r['regime']['slope']:.4g} (log-log slope "
            f"{r['regime']['loglog_slope']:.3f}); median |sum| {cells}"
        )
    print(f"wrote {files['figure']} and {files['json']}")
    return {
        "games": {
            k: {
                kk: v[kk]
                for kk in ("median_abs_total", "constraint_set", "expert_total_cost", "regime")
            }
            for k, v in results.items()
        },
        "files": files,
    }


if __name__ == "__main__":
    main()
