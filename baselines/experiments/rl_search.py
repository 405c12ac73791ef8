"""The RL benchmark's hyperparameter search: a few candidate settings per algorithm, trained on
training seeds that the benchmark never uses, scored like the benchmark (issue 12, section 2).

    python -m baselines.experiments.rl_search --out docs/rl-benchmark/search   # the committed search
    python -m baselines.experiments.rl_search --quick                          # smoke run

Every (candidate, seed) is one :func:`~baselines.experiments.rl_benchmark.train_cell` run (the
same training, curves and final evaluation on the benchmark's evaluation seeds), a cell of
:func:`baselines.sweep.run_sweep` in ``runs.jsonl`` (resumable).  The search runs on
``--env`` only (default ``LinearGaussian``, the cheapest of the linear games), parameter-shared.
Per candidate: the IQM over seeds of the summed relative regret and normalised score; the
winner per algorithm is the lowest IQM regret.  ``search.json`` (rows, per-candidate summary,
winners, provenance) and ``search.md`` (the table) go to ``--out``; the winners are
:data:`baselines.experiments.rl_benchmark.TUNED` (a test checks they agree with the committed
``search.json``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.experiments.rl_benchmark import TUNED, summed_nash_gap
from baselines.stats import iqm
from baselines.sweep import EXECUTORS

__all__ = [
    "CANDIDATES",
    "REFINEMENTS",
    "STAGES",
    "CRITERIA",
    "STAGE_CRITERIA",
    "Config",
    "summary_table",
    "cells_of",
    "summarise",
    "run",
    "main",
]

#: {algo: {candidate name: hyperparameter overrides of DEFAULT_HYPERPARAMETERS}}.
CANDIDATES = {
    "PPO": {
        "default": {},
        "lr3e-4": {"learning_rate": 3e-4},
        "linear1e-3": {"learning_rate": "linear:1e-3"},
        "linear1e-3-n1024": {"learning_rate": "linear:1e-3", "n_steps": 1024, "batch_size": 512},
        "linear3e-4-n1024": {"learning_rate": "linear:3e-4", "n_steps": 1024, "batch_size": 512},
        "linear1e-3-n2048": {"learning_rate": "linear:1e-3", "n_steps": 2048, "batch_size": 1024},
    },
    "SAC": {
        "default": {},
        "lr3e-4": {"learning_rate": 3e-4},
    },
}

_STAGE1_PPO = TUNED[
    "PPO"
]  # stage 1's PPO winner (a test keeps TUNED equal to the committed search's)

#: Stage 2 (``--stage 2``): variations of stage 1's PPO winner at the benchmark's budget.  At
#: 250k steps the stage-1 winner's learning curves peak near 100-150k steps and then drift back
#: while its exploration noise collapses (log std about -4.3 at the end), so the candidates keep the
#: exploration up (an entropy bonus), remove the critic's bias from the advantages (GAE lambda 1)
#: or take smaller policy steps (fewer epochs, a KL stop).
REFINEMENTS = {
    "PPO": {
        "stage1": dict(_STAGE1_PPO),
        "ent1e-3": {**_STAGE1_PPO, "ent_coef": 1e-3},
        "ent1e-2": {**_STAGE1_PPO, "ent_coef": 1e-2},
        "gae1": {**_STAGE1_PPO, "gae_lambda": 1.0},
        "epochs5": {**_STAGE1_PPO, "n_epochs": 5},
        "kl0.02": {**_STAGE1_PPO, "target_kl": 0.02},
    },
    "SAC": {},
}

#: {stage: its candidates}
STAGES = {1: CANDIDATES, 2: REFINEMENTS}


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """The search's settings (recorded in ``search.json``)."""

    QUICK: ClassVar[dict] = dict(
        seeds=2,
        ppo_budget=256,
        sac_budget=128,
        n_copies=1,
        curve_points=1,
        curve_episodes=5,
        executor="serial",
        algos=("PPO",),
    )
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param(
        "results/rl_search", "output folder (runs.jsonl, search.json, search.md, models/)"
    )
    env: str = param(
        "LinearGaussian",
        "env of the search",
        choices=("LinearGaussian", "RandomLQGame", "IntersectionLinear"),
    )
    algos: tuple[str, ...] = param(
        ("PPO", "SAC"), "algorithms (comma-separated)", choices=("PPO", "SAC")
    )
    seed: int = param(100, "first training seed of the search (the benchmark's are 0..4)", min=0)
    seeds: int = param(2, "training seeds per candidate", min=1)
    ppo_budget: int = param(100_000, "PPO: env steps per run", min=1)
    sac_budget: int = param(20_000, "SAC: env steps per run", min=1)
    n_copies: int = param(4, "env copies per learner", min=1)
    eval_episodes: int = param(100, "final evaluation episodes per run", min=100)
    curve_points: int = param(5, "evaluations during training", min=1)
    curve_episodes: int = param(20, "episodes per evaluation during training", min=1)
    executor: str = param("process", "sweep executor", choices=EXECUTORS)
    workers: int = param(2, "cells at once", min=1)
    stage: int = param(
        1,
        "1: the candidate settings (CANDIDATES); 2: variations of stage 1's PPO winner "
        "(REFINEMENTS), meant for the benchmark's budget",
        choices=(1, 2),
    )

    @property
    def candidates(self) -> dict:
        return STAGES[self.stage]


def _benchmark_config(cfg: Config, algo: str, overrides: dict):
    from baselines.experiments import rl_benchmark as rb

    hyper = rb.override_entries({algo: overrides})
    return rb.Config(
        envs=(cfg.env,),
        algos=(algo,),
        sharing=("shared",),
        seed=cfg.seed,
        seeds=max(2, cfg.seeds),
        ppo_budget=cfg.ppo_budget,
        sac_budget=cfg.sac_budget,
        sac_envs=(cfg.env,),
        n_copies=cfg.n_copies,
        hyperparameters=hyper,
        eval_episodes=cfg.eval_episodes,
        curve_points=cfg.curve_points,
        curve_episodes=cfg.curve_episodes,
        br_budget=0,
        references=False,
        out=str(Path(cfg.out)),
        executor=cfg.executor,
        workers=cfg.workers,
    )


def cells_of(cfg: Config) -> list[dict]:
    """One train_cell cell per (algorithm, candidate, seed), tagged with ``candidate``."""
    from baselines.experiments import rl_benchmark as rb

    cells = []
    for algo in cfg.algos:
        for name, overrides in cfg.candidates[algo].items():
            for c in rb.cells_of(_benchmark_config(cfg, algo, overrides))[: cfg.seeds]:
                c["candidate"] = name
                c["model_dir"] = str(Path(cfg.out) / "models" / f"{algo}-{name}-s{c['seed']}")
                cells.append(c)
    return cells


def search_cell(cell: dict) -> dict:
    """A benchmark run with its candidate's name in the row."""
    from baselines.experiments.rl_benchmark import train_cell

    return {**train_cell(cell), "candidate": cell["candidate"]}


#: what picks a stage's winner: the lowest IQM over seeds of ...
CRITERIA = {
    # the summed relative regret of the final 100-episode evaluation (Monte Carlo, SE ~0.07 per run
    # on LinearGaussian)
    "regret": "iqm_regret",
    # the exact Nash gap of the affine fit, summed over the players, relative to |J_Nash| (no
    # Monte Carlo error in the gap itself; linear envs only)
    "nash_gap": "iqm_nash_gap",
}
#: {stage: criterion}.  Stage 2 selects by the Nash gap: at 250k steps its candidates' regrets
#: differ by less than one run's standard error (docs/rl-benchmark.md says how this was decided).
STAGE_CRITERIA = {1: "regret", 2: "nash_gap"}


def summarise(rows: list, candidates: dict | None = None, criterion: str = "regret") -> dict:
    """{"criterion": criterion, "candidates": [per (algo, candidate): IQM regret, Nash gap and
    normalised score, per-seed values], "winners": {algo: {"candidate": name, "hyperparameters":
    overrides}}}; ``candidates`` is the stage's {algo: {name: overrides}} (default
    :data:`CANDIDATES`), ``criterion`` a key of :data:`CRITERIA`."""
    from ilqg_envs.errors import ConfigError

    if criterion not in CRITERIA:
        raise ConfigError(f"criterion: expected one of {list(CRITERIA)}, found {criterion!r}")
    candidates = CANDIDATES if candidates is None else candidates
    key = CRITERIA[criterion]
    table, winners = [], {}
    for algo in dict.fromkeys(r["algo"] for r in rows):
        best = None
        for name in candidates[algo]:
            mine = [r for r in rows if r["algo"] == algo and r["candidate"] == name]
            if not mine:
                continue
            reg = [r["score"]["regret_total"] for r in mine]
            nor = [r["score"]["normalised_total"] for r in mine]
            gap = [
                float("nan") if g is None else g
                for g in (summed_nash_gap(r["score"]) for r in mine)
            ]
            row = {
                "algo": algo,
                "candidate": name,
                "hyperparameters": candidates[algo][name],
                "seeds": [r["seed"] for r in mine],
                "budget": mine[0]["budget"],
                "regret": reg,
                "nash_gap": gap,
                "normalised": nor,
                "iqm_regret": iqm(reg),
                "iqm_nash_gap": iqm(gap),
                "iqm_normalised": iqm(nor),
                "env_steps_per_s": float(np.median([r["env_steps_per_s"] for r in mine])),
            }
            table.append(row)
            if best is None or row[key] < best[key]:
                best = row
        if best is not None:
            winners[algo] = {
                "candidate": best["candidate"],
                "hyperparameters": best["hyperparameters"],
            }
    return {"criterion": criterion, "candidates": table, "winners": winners}


CRITERION_TEXT = {
    "regret": "the summed relative regret",
    "nash_gap": "the exact Nash gap of the affine fit (summed, relative to |J_Nash|)",
}


def summary_table(summary: dict) -> tuple[str, list[str], list[list[str]]]:
    """(caption, header, rows) of a summary's table; the winners in bold."""
    criterion = summary.get("criterion", "regret")
    header = [
        "algo",
        "candidate",
        "overrides",
        "env steps",
        "IQM regret",
        "per seed",
        "IQM Nash gap",
        "per seed",
        "IQM normalised",
        "env-steps/s",
    ]
    rows = []
    for r in summary["candidates"]:
        win = summary["winners"][r["algo"]]["candidate"] == r["candidate"]
        over = ", ".join(f"{k}={v}" for k, v in r["hyperparameters"].items()) or "(our defaults)"
        gap = r.get("nash_gap")
        rows.append(
            [
                r["algo"],
                f"**{r['candidate']}**" if win else r["candidate"],
                over,
                f"{r['budget']:,}",
                f"{r['iqm_regret']:.3f}",
                ", ".join(f"{v:.3f}" for v in r["regret"]),
                "-" if gap is None else f"{r['iqm_nash_gap']:.3f}",
                "-" if gap is None else ", ".join(f"{v:.3f}" for v in gap),
                f"{r['iqm_normalised']:.4f}",
                f"{r['env_steps_per_s']:.0f}",
            ]
        )
    caption = f"Winner per algorithm (bold): the lowest IQM of {CRITERION_TEXT[criterion]}."
    return caption, header, rows


def markdown(summary: dict, env: str) -> str:
    caption, header, rows = summary_table(summary)
    lines = [
        f"Hyperparameter search on {env} (parameter-shared; training seeds disjoint from the benchmark's). "
        + caption,
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def run(cfg: Config) -> dict:
    """Run (or resume) the search and write ``search.json`` and ``search.md``; returns the summary."""
    from baselines.results import run_metadata, write_json
    from baselines.sweep import run_sweep
    from ilqg_envs.core.io import atomic_write_bytes

    out = Path(cfg.out)
    rows = run_sweep(
        search_cell,
        cells_of(cfg),
        out / "runs.jsonl",
        executor=cfg.executor,
        max_workers=cfg.workers,
        progress=cfg.progress,
        desc="search runs",
    )
    summary = summarise(rows, cfg.candidates, STAGE_CRITERIA[cfg.stage])
    meta = run_metadata(cfg, seeds={"training": list(range(cfg.seed, cfg.seed + cfg.seeds))})
    headline = [
        {
            "algo": c["algo"],
            "candidate": c["candidate"],
            "iqm_regret": c["iqm_regret"],
            "iqm_normalised": c["iqm_normalised"],
            "chosen": summary["winners"][c["algo"]]["candidate"] == c["candidate"],
        }
        for c in summary["candidates"]
    ]
    write_json(out / "search.json", {"headline": headline, **summary, "rows": rows}, meta)
    atomic_write_bytes(out / "search.md", markdown(summary, cfg.env).encode())
    return summary


def main(argv=None) -> dict:
    cfg = Config.from_argv(argv)
    summary = run(cfg)
    print(markdown(summary, cfg.env))
    return summary


if __name__ == "__main__":
    main()
