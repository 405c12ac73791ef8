"""The reward-recovery benchmark for inverse games: every method x regime x scenario x dataset seed.

    python -m baselines.experiments.irl_benchmark --quick     # every scenario/regime/method, 1 seed, n = 30
    python -m baselines.experiments.irl_benchmark             # the benchmark: 5 seeds, n = 100, curves
    python -m baselines.experiments.irl_benchmark --full      # the same (the default is the full size)

Each cell (:func:`irl_cell`) builds a dataset with :func:`ilqg_envs.irl.make_dataset`, fits one
method of :data:`ilqg_envs.irl.METHODS`, scores it with :func:`ilqg_envs.irl.score` on the fixed
held-out dynamics, and computes the EPIC distance of reward outputs to the true costs on a
coverage set of 50 episodes of the true equilibrium.  Cells run through
:func:`baselines.sweep.run_sweep` into ``cells.jsonl`` (resumable: finished cells are not redone).

The configuration is :class:`Config` (:mod:`baselines.config`; ``--help`` lists every option
with its default and its ``--quick`` value).  ``--scenarios``, ``--regimes``, ``--methods`` and
``--no-curves`` run a part of the grid.  Algorithm 1 runs with ``joint_fallback=False`` (its
all-stages fallback problem takes minutes on the intersection's reconstructed partial-data
policies; without it a failed stage is reported in the identification and the costs are scored
as they are; ``--joint-fallback`` turns it on), max likelihood with ``maxiter=200``
(``--ml-maxiter``; ``--quick``: 50).

Outputs in ``--out`` (default ``results/irl``): ``cells.jsonl``, ``leaderboard.csv`` and
``leaderboard.md`` (median and 95% percentile-bootstrap CI over dataset seeds of every score, at
n = ``n_episodes``), ``results.json`` (the leaderboard, the goal checks, per-cell timings and the
extrapolated time of the full benchmark, with provenance), ``sample_complexity.png`` (transfer
regret against n per method) and ``epic_vs_regret.png``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
from baselines.results import run_metadata, write_csv, write_json
from baselines.stats import bootstrap_ci, median
from baselines.sweep import EXECUTORS, run_sweep
from ilqg_envs.irl import METHODS, REGIMES, SCENARIOS

METRICS = (
    "transfer_regret",
    "nominal_regret",
    "policy_deviation",
    "mean_state_deviation",
    "mean_input_deviation",
    "epic",
)
GOAL_SCENARIOS = ("intersection", "robots")
GOAL_REGIMES = ("partial", "incomplete")
_USAGE = __doc__


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """What to run (:mod:`baselines.config`: frozen, validated; ``--help`` shows every default and the
    ``--quick`` value).  The dataset seeds are ``seed .. seed + seeds - 1``; :attr:`method_options`
    go to each method's ``fit``; ``--no-curves`` drops the sample-complexity grid."""

    QUICK: ClassVar[dict] = dict(
        seeds=1,
        n_episodes=30,
        sample_sizes=(10, 30),
        sample_scenarios=("paper_linear_game",),
        ml_maxiter=50,
    )
    DESCRIPTION: ClassVar[str] = _USAGE

    out: str = param(
        "results/irl", "output folder (cells.jsonl, leaderboard, results.json, figures)"
    )
    seed: int = param(0, "first dataset seed (the cells use seed .. seed + seeds - 1)", min=0)
    scenarios: tuple[str, ...] = param(
        SCENARIOS, "scenarios of the leaderboard (comma-separated)", choices=SCENARIOS
    )
    regimes: tuple[str, ...] = param(
        REGIMES, "regimes of the leaderboard (comma-separated)", choices=REGIMES
    )
    methods: tuple[str, ...] = param(
        tuple(METHODS), "methods (comma-separated)", choices=tuple(METHODS)
    )
    seeds: int = param(5, "dataset seeds per (scenario, regime, method, n)", min=1)
    n_episodes: int = param(100, "episodes n of a leaderboard dataset", min=1)
    sample_sizes: tuple[int, ...] = param(
        (10, 30, 100, 300, 1000), "episodes n of the sample-complexity grid", min=1
    )
    sample_regime: str = param("noisy", "regime of the sample-complexity grid", choices=REGIMES)
    sample_scenarios: tuple[str, ...] = param(
        ("paper_linear_game", "robots"),
        "scenarios of the sample-complexity grid (comma-separated)",
        choices=SCENARIOS,
    )
    curves: bool = param(True, "sample-complexity grid", flag="--no-curves")
    ml_maxiter: int = param(200, "max likelihood: maxiter of its optimiser", min=1)
    joint_fallback: bool = param(
        False,
        "Algorithm 1's all-stages fallback problem for a failed stage (minutes on "
        "the intersection's partial-data policies)",
    )
    epic_episodes: int = param(
        50, "episodes of the true equilibrium in the EPIC coverage set", min=1
    )
    bootstrap: int = param(2000, "bootstrap resamples of the confidence intervals", min=1)
    executor: str = param("process", "sweep executor", choices=EXECUTORS)
    workers: int = param(2, "cells at once", min=1)

    @property
    def dataset_seeds(self) -> tuple[int, ...]:
        return tuple(range(self.seed, self.seed + self.seeds))

    @property
    def curve_scenarios(self) -> tuple[str, ...]:
        """The scenarios of the sample-complexity grid (none under ``--no-curves``)."""
        return self.sample_scenarios if self.curves else ()

    @property
    def method_options(self) -> dict:
        """{method: keyword options of its fit} (the methods not named take none)."""
        return {
            "max_likelihood": {"maxiter": self.ml_maxiter},
            "algorithm1": {"joint_fallback": self.joint_fallback},
        }


@dataclass(frozen=True, eq=False)
class IRLBenchmarkResult:
    config: Config
    rows: list
    leaderboard: list
    goals: dict
    timing: dict


def cells_of(cfg: Config) -> list[dict]:
    """The sweep's cells: the leaderboard grid at n_episodes plus the sample-complexity grid (deduplicated)."""
    cells, seen = [], set()

    def add(sc, reg, m, n, s):
        key = (sc, reg, m, n, s)
        if key not in seen:
            seen.add(key)
            cells.append(
                {
                    "scenario": sc,
                    "regime": reg,
                    "method": m,
                    "n_episodes": int(n),
                    "seed": int(s),
                    "options": cfg.method_options.get(m, {}),
                    "epic_episodes": cfg.epic_episodes,
                }
            )

    for sc in cfg.scenarios:
        for reg in cfg.regimes:
            for m in cfg.methods:
                for s in cfg.dataset_seeds:
                    add(sc, reg, m, cfg.n_episodes, s)
    for sc in cfg.curve_scenarios:
        for n in cfg.sample_sizes:
            for m in cfg.methods:
                for s in cfg.dataset_seeds:
                    add(sc, cfg.sample_regime, m, n, s)
    return cells


def irl_cell(cell: dict) -> dict:
    """One dataset, one method: fit, score, EPIC (a top-level function, so every executor can run it)."""
    import warnings

    import ilqg_envs.irl as irl
    from ilqg_envs.core.game import QuadraticCosts
    from ilqg_envs.irl.rewards import coverage_of

    out = {k: float("nan") for k in METRICS}
    t0 = time.perf_counter()
    ds = irl.make_dataset(cell["scenario"], cell["regime"], cell["n_episodes"], seed=cell["seed"])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = irl.METHODS[cell["method"]](ds, **cell.get("options", {}))
        out["fit_seconds"] = time.perf_counter() - t0
        s = irl.score(ds, rec)
        out.update(
            transfer_regret=s.transfer_regret,
            nominal_regret=s.nominal_regret,
            policy_deviation=s.policy_deviation,
            mean_state_deviation=s.mean_state_deviation,
            mean_input_deviation=s.mean_input_deviation,
        )
        if isinstance(rec, QuadraticCosts) or not hasattr(rec, "K"):
            cov = coverage_of(
                ds, n_episodes=cell.get("epic_episodes", 50), seed=10_000 + cell["seed"]
            )
            d = irl.epic_distance(ds.true_costs, rec, cov)
            out["epic"] = float(np.mean(d))
            out["epic_per_agent"] = d.tolist()
        out["error"] = ""
    except Exception as exc:  # noqa: BLE001 -- a failed fit is a result of the benchmark
        out["error"] = f"{type(exc).__name__}: {exc}"[:300]
        out.setdefault("fit_seconds", time.perf_counter() - t0)
    out["seconds"] = time.perf_counter() - t0
    return {
        k: (None if isinstance(v, float) and not np.isfinite(v) and k != "transfer_regret" else v)
        for k, v in out.items()
    }


def leaderboard(cells: list, rows: list, cfg: Config) -> list[dict]:
    groups: dict = {}
    for c, r in zip(cells, rows):
        if c["n_episodes"] != cfg.n_episodes:
            continue
        groups.setdefault((c["scenario"], c["regime"], c["method"]), []).append(r)
    out = []
    for (sc, reg, m), rs in groups.items():
        row = {
            "scenario": sc,
            "regime": reg,
            "method": m,
            "n_episodes": cfg.n_episodes,
            "seeds": len(rs),
            "failures": sum(1 for r in rs if r.get("error")),
        }
        for k in METRICS:
            vals = [r.get(k) for r in rs]
            if k == "epic" and all(v is None for v in vals):
                continue
            if k in ("nominal_regret",):
                vals = [None if v is None else abs(v) for v in vals]
            med, lo, hi = bootstrap_ci(vals, median, reps=cfg.bootstrap)
            row[k], row[f"{k}_lo"], row[f"{k}_hi"] = med, lo, hi
        row["fit_seconds"] = float(np.median([r.get("fit_seconds") or 0.0 for r in rs]))
        out.append(row)
    return out


def check_goals(board: list, cfg: Config) -> dict:
    """Issue 13's goals, measured: Algorithm 1 on exact data; max likelihood vs the rest on partial/incomplete."""
    by = {(r["scenario"], r["regime"], r["method"]): r for r in board}
    goals = {"algorithm1_exact": {}, "max_likelihood_wins": {}}
    for sc in ("paper_linear_game", "random_game"):
        for reg in ("policy", "full_state"):
            r = by.get((sc, reg, "algorithm1"))
            if r:
                goals["algorithm1_exact"][f"{sc}/{reg}"] = {
                    "nominal_regret": r["nominal_regret"],
                    "transfer_regret": r["transfer_regret"],
                    "policy_deviation": r["policy_deviation"],
                }
    for sc in GOAL_SCENARIOS:
        for reg in GOAL_REGIMES:
            ml = by.get((sc, reg, "max_likelihood"))
            if not ml:
                continue
            others = {
                m: by[(sc, reg, m)]
                for m in cfg.methods
                if m != "max_likelihood" and (sc, reg, m) in by
            }
            wins = {
                m: bool(ml["transfer_regret_hi"] < o["transfer_regret_lo"])
                for m, o in others.items()
            }
            goals["max_likelihood_wins"][f"{sc}/{reg}"] = {
                "max_likelihood": [
                    ml["transfer_regret"],
                    ml["transfer_regret_lo"],
                    ml["transfer_regret_hi"],
                ],
                "others": {
                    m: [o["transfer_regret"], o["transfer_regret_lo"], o["transfer_regret_hi"]]
                    for m, o in others.items()
                },
                "non_overlapping_win": wins,
                "all": bool(wins) and all(wins.values()),
            }
    return goals


def timing(cells: list, rows: list, cfg: Config, workers: int) -> dict:
    """Measured per-cell times and the full benchmark's time extrapolated from them.

    Per (scenario, regime, method) the median measured cell time at its measured n, scaled linearly
    in n to each cell of the full configuration (an upper bound for Algorithm 1, whose cost barely
    depends on n), summed and divided by ``workers``.
    """
    per: dict = {}
    for c, r in zip(cells, rows):
        per.setdefault((c["scenario"], c["regime"], c["method"]), []).append(
            (c["n_episodes"], r.get("seconds") or 0.0)
        )
    med = {
        k: (float(np.median([n for n, _ in v])), float(np.median([s for _, s in v])))
        for k, v in per.items()
    }
    full = Config()
    est, missing = 0.0, 0
    for c in cells_of(full):
        k = (c["scenario"], c["regime"], c["method"])
        if k not in med:
            missing += 1
            continue
        n0, s0 = med[k]
        est += s0 * c["n_episodes"] / n0
    total = float(sum(r.get("seconds") or 0.0 for r in rows))
    by_method = {
        m: float(
            np.median([r.get("seconds") or 0.0 for c, r in zip(cells, rows) if c["method"] == m])
        )
        for m in cfg.methods
    }
    return {
        "cells": len(rows),
        "cell_seconds_total": total,
        "median_cell_seconds_by_method": by_method,
        "full_benchmark_cells": len(cells_of(full)),
        "full_benchmark_estimate_seconds": est / workers,
        "full_benchmark_cells_without_measurement": missing,
        "workers": workers,
    }


def run(cfg: Config) -> IRLBenchmarkResult:
    """Every cell of :func:`cells_of` through the resumable sweep (``cfg.out/cells.jsonl``), then the
    leaderboard, the goal checks and the timings."""
    cells = cells_of(cfg)
    rows = run_sweep(
        irl_cell,
        cells,
        Path(cfg.out) / "cells.jsonl",
        executor=cfg.executor,
        max_workers=cfg.workers,
        progress=cfg.progress,
        desc="irl-benchmark",
    )
    board = leaderboard(cells, rows, cfg)
    goals = check_goals(board, cfg)
    tm = timing(cells, rows, cfg, cfg.workers if cfg.executor != "serial" else 1)
    return IRLBenchmarkResult(
        cfg, [dict(cell=c, **r) for c, r in zip(cells, rows)], board, goals, tm
    )


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "-"
    return f"{v:.3g}"


def leaderboard_markdown(board: list) -> str:
    lines = [
        "| scenario | regime | method | transfer regret [95% CI] | policy dev. | EPIC | fails |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(
        board, key=lambda r: (r["scenario"], r["regime"], r.get("transfer_regret", np.inf))
    ):
        ci = f"{_fmt(r['transfer_regret'])} [{_fmt(r['transfer_regret_lo'])}, {_fmt(r['transfer_regret_hi'])}]"
        lines.append(
            f"| {r['scenario']} | {r['regime']} | {r['method']} | {ci} | {_fmt(r['policy_deviation'])} | "
            f"{_fmt(r.get('epic'))} | {r['failures']}/{r['seeds']} |"
        )
    return "\n".join(lines) + "\n"


def headline(leaderboard: list[dict]) -> dict:
    """{scenario / regime: {best method, its median transfer regret and CI}}: the leaderboard's top rows."""
    best: dict = {}
    for r in leaderboard:
        key = f"{r['scenario']} / {r['regime']}"
        if key not in best or r["transfer_regret"] < best[key]["median transfer regret"]:
            best[key] = {
                "best method": r["method"],
                "median transfer regret": r["transfer_regret"],
                "CI low": r["transfer_regret_lo"],
                "CI high": r["transfer_regret_hi"],
            }
    return best


def write_outputs(res: IRLBenchmarkResult, out: Path, command: str | None = None) -> list[Path]:
    from ilqg_envs.core.io import atomic_write_bytes

    meta = run_metadata(res.config, seeds=list(res.config.dataset_seeds), command=command)
    paths = [
        write_csv(out / "leaderboard.csv", res.leaderboard, meta),
        write_json(
            out / "results.json",
            {
                "headline": headline(res.leaderboard),
                "leaderboard": res.leaderboard,
                "goals": res.goals,
                "timing": res.timing,
            },
            meta,
        ),
    ]
    md = out / "leaderboard.md"
    atomic_write_bytes(md, leaderboard_markdown(res.leaderboard).encode())
    paths.append(md)
    paths += plot(res, out)
    return paths


def plot(res: IRLBenchmarkResult, out: Path) -> list[Path]:
    from baselines.plotting import pyplot, save_figure

    plt = pyplot()
    cfg = res.config
    paths = []
    scs = list(cfg.curve_scenarios)
    if scs:
        fig, axes = plt.subplots(1, len(scs), figsize=(5 * len(scs), 3.6), squeeze=False)
        for ax, sc in zip(axes[0], scs):
            for m in cfg.methods:
                xs, med, lo, hi = [], [], [], []
                for n in cfg.sample_sizes:
                    vals = [
                        r["transfer_regret"]
                        for r in res.rows
                        if r["cell"]["scenario"] == sc
                        and r["cell"]["method"] == m
                        and r["cell"]["regime"] == cfg.sample_regime
                        and r["cell"]["n_episodes"] == n
                    ]
                    if vals:
                        a, b, c = bootstrap_ci(vals, median, reps=cfg.bootstrap)
                        if np.isfinite(a):
                            xs.append(n), med.append(a), lo.append(b), hi.append(c)
                if xs:
                    ax.plot(xs, med, "o-", label=m)
                    ax.fill_between(xs, np.minimum(lo, 1e6), np.minimum(hi, 1e6), alpha=0.2)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("episodes n")
            ax.set_ylabel("transfer regret (median, 95% CI)")
            ax.set_title(f"{sc}, {cfg.sample_regime}")
        axes[0][0].legend(fontsize=7)
        paths.append(save_figure(fig, out / "sample_complexity.png"))
    fig, ax = plt.subplots(figsize=(5, 4))
    for m in cfg.methods:
        pts = [
            (r["epic"], r["transfer_regret"])
            for r in res.rows
            if r["cell"]["method"] == m
            and r.get("epic") is not None
            and r.get("transfer_regret") is not None
            and np.isfinite(r["transfer_regret"])
        ]
        if pts:
            e, t = zip(*pts)
            ax.scatter(e, np.maximum(t, 1e-16), s=10, label=m, alpha=0.6)
    ax.set_yscale("log")
    ax.set_xlabel("EPIC distance to the true reward (mean over agents)")
    ax.set_ylabel("transfer regret")
    ax.legend(fontsize=7)
    paths.append(save_figure(fig, out / "epic_vs_regret.png"))
    return paths


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


def main(argv=None) -> IRLBenchmarkResult:
    """Parse ``argv``, run the sweep, write the files and figures in ``--out``, print the leaderboard."""
    cfg = parse_args(argv)
    t0 = time.perf_counter()
    res = run(cfg)
    import sys

    given = sys.argv[1:] if argv is None else list(argv)
    paths = write_outputs(
        res,
        Path(cfg.out),
        command="python -m baselines.experiments.irl_benchmark " + " ".join(given),
    )
    print(leaderboard_markdown(res.leaderboard))
    print(
        f"wall time {time.perf_counter() - t0:.1f} s; estimated full benchmark "
        f"{res.timing['full_benchmark_estimate_seconds'] / 60:.1f} min on {res.timing['workers']} workers"
    )
    for path in paths:
        print(path)
    return res


if __name__ == "__main__":
    main()
