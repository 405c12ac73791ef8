"""The tables of ``docs/benchmarks.md`` and of the README, generated from the committed results.

    python -m baselines.tables            # rewrite docs/benchmarks.md and the README's generated region
    python -m baselines.tables --check    # exit 1 when either differs from what the results give

Every number comes from a JSON file under ``docs/results/`` written by an experiment or benchmark
module (with its metadata: version, commit, command, configuration); every table names the command
that wrote its file.  A file that is not there gives a line saying how to produce it instead of a
table.  The README region lies between ``<!-- BEGIN GENERATED: benchmarks -->`` and
``<!-- END GENERATED: benchmarks -->``, that of ``docs/rl-benchmark.md`` between
``<!-- BEGIN GENERATED: rl -->`` and ``<!-- END GENERATED: rl -->``; ``tests/test_tables.py``
checks that they equal what this module generates from the committed files, so text and results
cannot drift.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ilqg_envs.core.io import atomic_write_bytes
from ilqg_envs.errors import ConfigError, FileFormatError

__all__ = [
    "SOURCES",
    "render_sections",
    "benchmarks_markdown",
    "readme_region",
    "rl_region",
    "replace_region",
    "main",
]

BEGIN = "<!-- BEGIN GENERATED: benchmarks -->"
END = "<!-- END GENERATED: benchmarks -->"

#: name -> (file under the results folder, the command that writes it)
SOURCES = {
    "constrained": (
        "constrained/constrained.json",
        "python -m baselines.experiments.reproduce_constrained --out docs/results/constrained",
    ),
    "intersection": (
        "intersection/intersection.json",
        "python -m baselines.experiments.reproduce_intersection --out docs/results/intersection",
    ),
    "intersection_perturbed": (
        "intersection_perturbed/intersection.json",
        "python -m baselines.experiments.reproduce_intersection --perturb-world "
        "--out docs/results/intersection_perturbed",
    ),
    "robots": (
        "robots/robots.json",
        "python -m baselines.experiments.reproduce_robots --out docs/results/robots",
    ),
    "bench_core": (
        "bench/bench_core.json",
        "python -m baselines.experiments.bench_core --json docs/results/bench/bench_core.json",
    ),
    "bench_inverse": (
        "bench/bench_inverse.json",
        "python -m baselines.experiments.bench_inverse --json docs/results/bench/bench_inverse.json",
    ),
    "bench_envs": (
        "bench/bench_envs.json",
        "python -m baselines.experiments.bench_envs --json docs/results/bench/bench_envs.json",
    ),
    "bench_clients": (
        "bench/bench_clients.json",
        "python -m baselines.experiments.bench_clients --json docs/results/bench/bench_clients.json",
    ),
    "bench_transfer": (
        "bench/bench_transfer.json",
        "python -m baselines.experiments.bench_transfer --json docs/results/bench/bench_transfer.json",
    ),
    "example1": (
        "example1/example1.json",
        "python -m baselines.experiments.reproduce_example1 --out docs/results/example1",
    ),
    "authors_fig5": (
        "authors_fig5/authors_fig5.json",
        "python -m baselines.experiments.authors_fig5 --out docs/results/authors_fig5",
    ),
    "reward_recovery": (
        "baselines/reward_recovery.json",
        "python -m baselines.experiments.benchmark_reward_recovery --out docs/results/baselines",
    ),
    "transfer": (
        "baselines/transfer.json",
        "python -m baselines.experiments.benchmark_transfer --out docs/results/baselines",
    ),
    # the RL benchmark keeps its resumable sweep (and models) in docs/rl-benchmark/
    "rl_search": (
        "../rl-benchmark/search/search.json",
        "python -m baselines.experiments.rl_search --out docs/rl-benchmark/search",
    ),
    "rl_search_stage2": (
        "../rl-benchmark/search-stage2/search.json",
        "python -m baselines.experiments.rl_search --stage 2 --algos PPO --seeds 3 "
        "--ppo-budget 250000 --out docs/rl-benchmark/search-stage2",
    ),
    "rl_benchmark": (
        "../rl-benchmark/full/aggregate.json",
        "python -m baselines.experiments.rl_benchmark --full --out docs/rl-benchmark/full",
    ),
    "rl_stage2_linear": (
        "../rl-benchmark/stage2-linear/aggregate.json",
        "python -m baselines.experiments.rl_benchmark --envs LinearGaussian,RandomLQGame,IntersectionLinear --algos PPO "
        "--sharing shared,independent --seeds 5 --hyperparameters "
        "PPO.learning_rate=linear:1e-3,PPO.n_steps=1024,PPO.batch_size=512,PPO.n_epochs=5 "
        "--br-budget 0 --out docs/rl-benchmark/stage2-linear",
    ),
    "rl_transfer": (
        "../rl-benchmark/transfer/transfer.json",
        "python -m baselines.experiments.rl_transfer --source docs/rl-benchmark/full "
        "--out docs/rl-benchmark/transfer",
    ),
}

TITLES = {
    "constrained": "Section IV.A: identification in the constrained game (Fig. 2)",
    "intersection": "Section IV.B: the intersection, Fig. 5 (linear game, exact)",
    "intersection_perturbed": "Section IV.B: the nonlinear worlds perturbed like the linear model (--perturb-world)",
    "robots": "Section IV.C: the robots, Table I",
    "bench_core": "Speed: the math core",
    "bench_inverse": "Speed: the constrained solver and the identifier",
    "bench_envs": "Speed: the environments (env-steps/s)",
    "bench_clients": "Speed: the envs through TorchRL's PettingZooWrapper",
    "bench_transfer": "Speed: the transferability math",
    "example1": "Example 1: the chance-constrained intersection, identified",
    "authors_fig5": "Fig. 5 on the authors' published intersection game and on ours",
    "reward_recovery": "Baselines: PPO on the true vs the identified reward",
    "transfer": "Baselines: expert vs PPO on perturbed worlds",
    "rl_search": "RL benchmark: the hyperparameter search (training seeds 100-101)",
    "rl_search_stage2": "RL benchmark: the search's second stage, at 250k env steps (training seeds 100-102)",
    "rl_benchmark": "RL benchmark: learned baselines against the exact equilibrium",
    "rl_stage2_linear": "RL benchmark: the linear envs with the search's stage-2 setting (PPO, 5 epochs per rollout)",
    "rl_transfer": "RL benchmark: transfer to perturbed worlds (normalised score, world's Nash = 1)",
}


def _g(v, digits: int = 3) -> str:
    """A number for a table: ``digits`` significant digits, thousands separators for large ones."""
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    v = float(v)
    if v != v:
        return "nan"
    if abs(v) >= 10**digits:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c if isinstance(c, str) else _g(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _provenance(data: dict) -> str:
    m = data.get("metadata") or {}
    commit = (m.get("git_commit") or "unknown")[:12]
    return (
        f"Written by `{m.get('command') or '?'}` (ilqg-envs {m.get('version', '?')}, commit {commit}, "
        f"Python {m.get('python', '?')}, numpy {m.get('numpy', '?')})."
    )


# ----------------------------------------------------------------------------------------------
# one renderer per results file: (data) -> markdown body


def _constrained(d: dict) -> str:
    s = d["summary"]
    pg, rg, sc = s["paper_games"], s["random_games"], s["sample_complexity"]
    rows = [
        [
            "paper's example (randomised costs)",
            pg["n"],
            pg["ours_reproduces"],
            pg["paper_reproduces"],
            _g(pg["ours_policy"]["max"], 2),
        ],
        [
            "random constrained games (l != 0, some constraints inactive)",
            rg["n"],
            rg["ours_reproduces"],
            rg["paper_reproduces"],
            "-",
        ],
    ]
    out = [
        _table(
            [
                "games",
                "n",
                "reproduced, our dual step",
                "reproduced, the paper's dual step",
                "largest relative policy deviation (ours)",
            ],
            rows,
        ),
        "",
    ]
    med = sc["median_identification_error"]
    out += [
        f"Sample complexity (demonstrations with input noise {sc['input_noise']:g}; median relative policy "
        f"error of the re-solved identified game; fitted log-log slope {sc['fitted_slope']:.2f}, "
        f"n^-1/2 is -0.5):",
        "",
        _table(
            ["demonstrations n"] + list(med), [["median error"] + [_g(v) for v in med.values()]]
        ),
        "",
        f"Wall time {s['timings_s']['total']:.1f} s (paper games {s['timings_s']['paper_games']:.1f} s, random "
        f"games {s['timings_s']['random_games']:.1f} s, sample complexity "
        f"{s['timings_s']['sample_complexity']:.1f} s).",
    ]
    return "\n".join(out)


def _intersection(d: dict) -> str:
    h, summ = d["headline"], d["fig5_linear"]["summary"]
    cfg = d["metadata"]["config"]
    out = [
        f"Median over {cfg['realisations']} draws of |summed cost value perturbation| (eq. (16)), noise of size "
        "epsilon on every entry of the identified costs and of (A, B); beside it the same with noise on the "
        "costs only and on the dynamics only:",
        "",
        _table(
            ["epsilon"] + [_g(s["epsilon"]) for s in summ],
            [
                ["both (the paper's)"] + [s["median_abs"] for s in summ],
                ["costs only"] + [s["median_abs_costs_only"] for s in summ],
                ["dynamics only"] + [s["median_abs_dynamics_only"] for s in summ],
            ],
        ),
        "",
    ]
    costs = h["by_part"].get("costs only", {})
    gap = [s["log10_bound_over_measured"] for s in summ]
    out += [
        f"Slope on epsilon <= {cfg['fit_max_epsilon']:g}: c = {_g(h['slope'], 4)} (log-log slope "
        f"{h['loglog_slope']:.2f}); growth is linear up to epsilon = {_g(h['linear_until'])} and faster from "
        f"{_g(h['nonlinear_from'])} (the first grid point whose median exceeds {cfg['linear_tolerance']:g} c "
        f"epsilon). Costs only: linear up to {_g(costs.get('linear_until'))} (log-log slope "
        f"{_g(costs.get('loglog_slope'))}). At epsilon = 0: {_g(h['epsilon_zero_total'], 2)} against an expert "
        f"cost of {_g(h['expert_total_cost'], 4)}. Theorem 1's bound (constants one, xi = {_g(h['xi'], 4)}) "
        f"exceeds the measured medians by 10^{min(gap):.0f} to 10^{max(gap):.0f}.",
        "",
    ]
    out += _worlds(d)
    out.append(f"Wall time {h['wall_time_s']:.1f} s.")
    return "\n".join(out)


def _worlds(d: dict) -> list[str]:
    """The nonlinear worlds' table of an intersection results file (lines)."""
    cfg = d["metadata"]["config"]
    worlds = d.get("worlds") or {}
    out = []
    if worlds:
        eps = sorted({s["epsilon"] for w in worlds.values() for s in w if s["epsilon"] > 0})
        names = {"nonlinear": "RK4 world", "highway": "highway-env"}
        rows = []
        for e in eps:
            row, lin = [_g(e)], []
            for w in worlds:
                s = next((s for s in worlds[w] if s["epsilon"] == e), None)
                row.append(
                    "-" if s is None else f"{_g(s['median_abs_mc'])} +- {_g(s['median_mc_se'], 2)}"
                )
                lin.append("-" if s is None else _g(s["median_abs_linear"]))
            rows.append(row + [" / ".join(lin)])
        collisions = ", ".join(
            f"{names.get(w, w)}: expert's costs {sum(s['expert_collisions'] for s in v)}, identified costs "
            f"{sum(s['identified_collisions'] for s in v)}"
            for w, v in worlds.items()
        )
        out += [
            f"Other worlds (Monte Carlo, paired seeds; median over draws of |sum| +- median standard error; "
            f"world perturbed by the draw's dynamics: {cfg['perturb_world']}):",
            "",
            _table(
                ["epsilon"]
                + [names.get(w, w) for w in worlds]
                + [
                    "linear game, exact, same draws ("
                    + " / ".join(names.get(w, w) for w in worlds)
                    + ")"
                ],
                rows,
            ),
            "",
            f"Rollouts with a collision over the whole grid ({collisions}).",
            "",
        ]
    return out


def _intersection_perturbed(d: dict) -> str:
    return "\n".join(_worlds(d) + [f"Wall time {d['headline']['wall_time_s']:.1f} s."])


LABELS = {"lab_floor": "lab floor", "paper": "paper", "fabric": "fabric", "wet_floor": "wet floor"}


def _robots(d: dict) -> str:
    h = d["headline"]
    rows = [
        [
            LABELS.get(s, s),
            f"{v['epsilon']:.3f}",
            _g(v["paper_epsilon"]),
            v["avg_abs_perturbation"],
            f"{_g(v['precision_avg_abs'])} +- {_g(v['precision_avg_abs_se'], 2)}",
            _g(v["paper_perturbation"], 4),
            _g(v["def2_exact"], 2),
        ]
        for s, v in h["table"].items()
    ]
    return "\n".join(
        [
            "A run is one seeded noisy episode of the nonlinear robots on a surface under the Nash policy of the costs "
            "identified on the lab floor; Delta is the expert costs' expected cost on that surface minus the run's "
            "realised cost, summed over robots:",
            "",
            _table(
                [
                    "surface",
                    "epsilon (ours)",
                    "epsilon (paper)",
                    f"avg \\|Delta\\|, {h['runs']} runs",
                    f"{h.get('precision_runs', '')}-run estimate",
                    "paper",
                    "Definition 2, exact",
                ],
                rows,
            ),
            "",
            f"Wall time {h['wall_time_s']:.1f} s.",
        ]
    )


def _bench(d: dict) -> str:
    rows = [[k, v if isinstance(v, str) else _g(v, 3)] for k, v in d["results"].items()]
    head = [d["header"], ""] if d.get("header") else []
    return "\n".join(head + [_table(["measurement", "median"], rows)])


def _example1(d: dict) -> str:
    s = d["summary"]
    cars = range(len(s["true_lambda"]))
    rows = [
        [f"row {o}", s["true_lambda"][k], s["structured_lambda"][k], s["identify_lambda"][k]]
        for k, o in enumerate(s["active_rows"])
    ]
    turned = [
        [
            f"car {i}",
            _g(s["displacement_true"][i]),
            str(s["turned_by_constraint_true"][i]),
            _g(s["displacement_structured"][i]),
            _g(s["displacement_identify"][i]),
        ]
        for i in cars
    ]
    return "\n".join(
        [
            f"Active constraint rows: {s['active_rows']} (recovered by the structured identification: "
            f"{s['structured_active_rows']}; by `identify`: {s['identify_active_rows']}). Lambda of the active rows, "
            f"true against recovered (relative error of the structured fit {_g(s['lambda_rel_error'], 2)}):",
            "",
            _table(
                ["row", "true lambda", "structured (known features)", "identify (general costs)"],
                rows,
            ),
            "",
            "How far each car's mean path moves because of the constraints (m; the constraint's share of the "
            "turn), under the true, the structured and the `identify` costs:",
            "",
            _table(["car", "true", "turned by a constraint", "structured", "identify"], turned),
        ]
    )


def _authors_fig5(d: dict) -> str:
    games = d["games"]
    eps = games["ours"]["epsilons"]
    rows = [
        [f"{name} (expert cost {_g(g['expert_total_cost'], 4)})"] + list(g["median_abs_total"])
        for name, g in games.items()
    ]
    slopes = ", ".join(f"{name} {g['regime']['loglog_slope']:.2f}" for name, g in games.items())
    return "\n".join(
        [
            "Median over the draws of |summed cost value perturbation| (eq. (16)):",
            "",
            _table(["epsilon"] + [_g(e) for e in eps], rows),
            "",
            f"Log-log slopes on the smallest epsilons: {slopes}.",
        ]
    )


def _reward_recovery(d: dict) -> str:
    rows = [
        [
            r["agent"],
            r["method"],
            f"{r['return_mean']:.3f} +- {r['return_se']:.3f}",
            f"{r['optimum']:.3f}",
            f"{r['gap_to_optimum']:.3f}",
        ]
        for r in d["rows"]
    ]
    return _table(["agent", "method", "true-reward return", "optimum (exact)", "gap"], rows)


def _transfer(d: dict) -> str:
    by: dict = {}
    for r in d["rows"]:
        by.setdefault((r["part"], r["world"], r["epsilon"], r["method"]), []).append(r)
    rows = []
    for (part, world, eps, method), rs in by.items():
        deg = [r["degradation"] for r in rs if "degradation" in r]
        rows.append(
            [
                part,
                world,
                "-" if eps is None else _g(eps),
                method,
                sum(r["return_mean"] for r in rs) / len(rs),
                sum(deg) / len(deg) if deg else None,
            ]
        )
    return _table(["part", "world", "epsilon", "method", "summed return", "degradation"], rows)


def _ci(v, lo, hi, digits: int = 4) -> str:
    return f"{v:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"


def _rl_search(d: dict) -> str:
    from baselines.experiments.rl_search import summary_table

    caption, header, rows = summary_table(d)
    return caption + "\n\n" + _table(header, rows)


def _rl_benchmark(d: dict) -> str:
    from baselines.experiments.rl_benchmark import LINEAR_ENVS, REGRET_TARGET

    cells = d.get("cells", {})
    lines = []
    if cells and cells["runs_finished"] < cells["runs_planned"]:
        lines.append(
            f"**Partial run: {cells['runs_finished']} of {cells['runs_planned']} training runs finished**; "
            "the table shows the finished cells; the command that wrote the file resumes the sweep."
        )
    rows = []
    for r in d["headline"]["table"]:
        if "normalised" not in r:
            rows.append([r["env"], r["method"], "0", "not available", r.get("error", "")])
            continue
        budget = "-" if r.get("budget") is None else f"{r['budget']:,}"
        speed = "-" if r.get("env_steps_per_s") is None else f"{r['env_steps_per_s']:,.0f}"
        worst = (
            _ci(r["worst_agent_regret"], r["worst_agent_regret_lo"], r["worst_agent_regret_hi"], 3)
            if "worst_agent_regret" in r
            else "-"
        )
        gap = _ci(r["nash_gap"], r["nash_gap_lo"], r["nash_gap_hi"], 3) if "nash_gap" in r else "-"
        rows.append(
            [
                r["env"],
                r["method"],
                str(r["runs"]),
                _ci(r["normalised"], r["normalised_lo"], r["normalised_hi"]),
                _ci(r["regret"], r["regret_lo"], r["regret_hi"], 3),
                worst,
                gap,
                budget,
                speed,
            ]
        )
    lines.append(
        _table(
            [
                "env",
                "method",
                "runs",
                "normalised score",
                "summed relative regret",
                "worst agent's regret",
                "Nash gap of the fit / \\|J_Nash\\|",
                "env steps per run",
                "training env-steps/s (median)",
            ],
            rows,
        )
    )
    lines.append(
        "Learned methods: IQM over training seeds [95% stratified-bootstrap interval] "
        f"({d['backend']}); Nash and expert: one evaluation, +- 1.96 SE over the "
        f"{d['headline']['eval_episodes']} episodes. Regrets are (J - J_Nash) / |J_Nash| (negative: cheaper "
        "than at the equilibrium, possible in a general-sum game for some players); the Nash gap of the "
        "affine fit (each player's cost minus its exact best-response cost, the others at the fit, summed, "
        "relative to |sum J_Nash|; linear envs) is 0 only at an equilibrium."
    )
    best = {}
    for r in d["headline"]["table"]:
        if r["env"] in LINEAR_ENVS and r["method"] not in ("Nash", "expert") and "regret" in r:
            if r["env"] not in best or r["regret"] < best[r["env"]]["regret"]:
                best[r["env"]] = r
    if best:

        def verdict(b):
            text = "met" if b["regret"] <= REGRET_TARGET else "not met"
            if "nash_gap" in b:
                text += f"; worst agent's regret {b['worst_agent_regret']:.3g}, Nash gap of the fit {b['nash_gap']:.3g}"
            return text

        goal = "; ".join(
            f"{e}: {b['method']} {b['regret']:.3g} ({verdict(b)})" for e, b in best.items()
        )
        lines.append(
            f"Goal: best IQM summed regret <= {REGRET_TARGET:g} on the linear envs. {goal}."
        )
    poi = d.get("probability_of_improvement")
    if poi:
        lines.append(
            f"Probability of improvement of {poi['x']} over {poi['y']} (normalised score, linear envs): "
            f"{poi['p']:.3f} [{poi['ci95'][0]:.3f}, {poi['ci95'][1]:.3f}]."
        )
    return "\n\n".join(lines)


def _rl_transfer(d: dict) -> str:
    agg = d["aggregate"]
    out = []
    for kind in ("dynamics", "surface"):
        mine = [a for a in agg if a["world"] == kind]
        if not mine:
            continue
        wheres = sorted({a["where"] for a in mine}, key=lambda w: (str(type(w)), w))
        if kind == "surface":
            from ilqg_envs.scenarios.unicycle import SURFACES

            wheres = [w for w in SURFACES if w in wheres]
        by = {(a["env"], a["method"], a["where"]): a for a in mine}
        rows = []
        for env, method in dict.fromkeys((a["env"], a["method"]) for a in mine):
            cells = []
            for w in wheres:
                a = by.get((env, method, w))
                cells.append(
                    "-"
                    if a is None
                    else f"{a['iqm_normalised']:.4g} [{a['normalised_ci95'][0]:.4g}, "
                    f"{a['normalised_ci95'][1]:.4g}] (n={a['samples']})"
                )
            rows.append([env, method] + cells)
        head = [f"epsilon {w:g}" for w in wheres] if kind == "dynamics" else list(wheres)
        out.append(_table(["env", "method"] + head, rows))
    out.append(
        "IQM over the (perturbation draw x training seed) samples n, 95% bootstrap interval; "
        "1 is the perturbed world's own equilibrium, 0 its weak reference (du = 0)."
    )
    return "\n\n".join(out)


RENDER = {
    "constrained": _constrained,
    "intersection": _intersection,
    "intersection_perturbed": _intersection_perturbed,
    "robots": _robots,
    "bench_core": _bench,
    "bench_inverse": _bench,
    "bench_envs": _bench,
    "bench_clients": _bench,
    "bench_transfer": _bench,
    "example1": _example1,
    "authors_fig5": _authors_fig5,
    "reward_recovery": _reward_recovery,
    "transfer": _transfer,
    "rl_search": _rl_search,
    "rl_search_stage2": _rl_search,
    "rl_stage2_linear": _rl_benchmark,
    "rl_benchmark": _rl_benchmark,
    "rl_transfer": _rl_transfer,
}


def _load(path: Path):
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise FileFormatError(
            f"{path}: expected a results JSON file, found invalid JSON ({exc})"
        ) from None


def render_sections(results_dir) -> dict[str, str]:
    """{name: markdown section (heading, provenance, tables)} for every entry of :data:`SOURCES`."""
    root = Path(results_dir)
    sections = {}
    for name, (rel, command) in SOURCES.items():
        data = _load(root / rel)
        head = f"### {TITLES[name]}"
        if data is None:
            where = os.path.normpath(f"docs/results/{rel}")
            sections[name] = (
                f"{head}\n\nNot in the committed results yet: `{command}` writes `{where}`."
            )
        else:
            sections[name] = f"{head}\n\n{_provenance(data)}\n\n{RENDER[name](data)}"
    return sections


#: what the README shows (the rest is in docs/benchmarks.md)
README_SECTIONS = (
    "constrained",
    "intersection",
    "intersection_perturbed",
    "robots",
    "example1",
    "authors_fig5",
    "rl_benchmark",
    "rl_stage2_linear",
    "rl_transfer",
    "bench_core",
    "bench_inverse",
    "bench_envs",
    "bench_clients",
)


def benchmarks_markdown(results_dir) -> str:
    sections = render_sections(results_dir)
    return (
        "\n\n".join(
            [
                "# Benchmarks and reproduced results",
                "Generated by `python -m baselines.tables` from the JSON files in `docs/results/`; do not "
                "edit by hand. Each table names the command that wrote its file. Timings are medians of "
                "repeated runs on the machine named in the file's header line (a shared 2-core machine "
                "for the committed ones: expect spread).",
            ]
            + list(sections.values())
        )
        + "\n"
    )


def readme_region(results_dir) -> str:
    sections = render_sections(results_dir)
    body = [
        "Generated by `python -m baselines.tables` from `docs/results/` (every table with the command "
        "that wrote its file; all tables, including the transferability timings and the RL baselines, in "
        "[docs/benchmarks.md](docs/benchmarks.md))."
    ]
    body += [sections[n] for n in README_SECTIONS]
    return "\n\n".join(body)


def replace_region(
    text: str, region: str, begin: str = BEGIN, end: str = END, what: str = "README"
) -> str:
    """``text`` with the part between the ``begin``/``end`` markers replaced by ``region``."""
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise FileFormatError(f"{what}: expected the markers {begin!r} ... {end!r}, found none")
    return text[: i + len(begin)] + "\n" + region + "\n" + text[j:]


RL_BEGIN = "<!-- BEGIN GENERATED: rl -->"
RL_END = "<!-- END GENERATED: rl -->"
#: the sections of the generated region of docs/rl-benchmark.md
RL_SECTIONS = ("rl_search", "rl_search_stage2", "rl_benchmark", "rl_stage2_linear", "rl_transfer")


def rl_region(results_dir) -> str:
    sections = render_sections(results_dir)
    return "\n\n".join(
        [
            "Generated by `python -m baselines.tables` from the committed files in "
            "`docs/rl-benchmark/`; do not edit by hand."
        ]
        + [sections[n] for n in RL_SECTIONS]
    )


def main(argv=None) -> int:
    """Write (or with ``--check`` compare) docs/benchmarks.md and the README region; returns 0 when
    up to date or written, 1 when ``--check`` finds a difference."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--results",
        default="docs/results",
        help="folder of the results JSON files (default docs/results)",
    )
    ap.add_argument(
        "--benchmarks",
        default="docs/benchmarks.md",
        help="file to write (default docs/benchmarks.md)",
    )
    ap.add_argument(
        "--readme",
        default="README.md",
        help="README whose generated region is replaced (default README.md)",
    )
    ap.add_argument(
        "--rl-doc",
        default="docs/rl-benchmark.md",
        help="RL benchmark page whose generated region is replaced (default docs/rl-benchmark.md)",
    )
    ap.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 when a file is not up to date"
    )
    args = ap.parse_args(argv)
    if not Path(args.results).is_dir():
        raise ConfigError(f"--results: expected a folder of results, found {args.results!r}")
    bench_path, readme_path, rl_path = Path(args.benchmarks), Path(args.readme), Path(args.rl_doc)
    new_bench = benchmarks_markdown(args.results)
    old_readme = readme_path.read_text()
    new_readme = replace_region(old_readme, readme_region(args.results))
    old_bench = bench_path.read_text() if bench_path.is_file() else None
    files = [(bench_path, old_bench, new_bench), (readme_path, old_readme, new_readme)]
    if rl_path.is_file():
        old_rl = rl_path.read_text()
        files.append(
            (
                rl_path,
                old_rl,
                replace_region(old_rl, rl_region(args.results), RL_BEGIN, RL_END, str(rl_path)),
            )
        )
    if args.check:
        stale = [str(p) for p, old, new in files if old != new]
        print(
            "up to date"
            if not stale
            else f"not up to date: {', '.join(stale)} (run python -m baselines.tables)"
        )
        return 1 if stale else 0
    for path, _, new in files:
        atomic_write_bytes(path, new.encode())
    print(
        f"wrote {bench_path} and the generated regions of {', '.join(str(p) for p, _, _ in files[1:])}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
