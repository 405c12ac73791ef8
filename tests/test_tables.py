"""The README's generated region and docs/benchmarks.md equal what baselines.tables makes of the
committed results (so the text and the results cannot drift), and the generator itself."""

import json
import shutil
from pathlib import Path

import pytest

from baselines import tables

ROOT = Path(__file__).resolve().parents[1]


def test_readme_region_and_benchmarks_md_are_generated_from_the_committed_results():
    readme = (ROOT / "README.md").read_text()
    assert readme.count(tables.BEGIN) == 1 and readme.count(tables.END) == 1
    region = readme[readme.index(tables.BEGIN) + len(tables.BEGIN) : readme.index(tables.END)]
    assert region.strip() == tables.readme_region(ROOT / "docs" / "results").strip()
    assert (ROOT / "docs" / "benchmarks.md").read_text() == tables.benchmarks_markdown(
        ROOT / "docs" / "results"
    )
    rl = (ROOT / "docs" / "rl-benchmark.md").read_text()
    assert rl.count(tables.RL_BEGIN) == 1 and rl.count(tables.RL_END) == 1
    region = rl[rl.index(tables.RL_BEGIN) + len(tables.RL_BEGIN) : rl.index(tables.RL_END)]
    assert region.strip() == tables.rl_region(ROOT / "docs" / "results").strip()


def test_every_committed_reproduction_is_in_the_readme_with_its_command():
    readme = (ROOT / "README.md").read_text()
    for name in ("constrained", "intersection", "robots"):
        rel, _ = tables.SOURCES[name]
        data = json.loads((ROOT / "docs" / "results" / rel).read_text())
        assert (
            data["metadata"]["config"]["quick"] is False
        )  # the committed files are full-size runs
        assert f"Written by `{data['metadata']['command']}`" in readme


def test_check_finds_a_stale_region_and_main_rewrites_it(tmp_path, capsys):
    results = tmp_path / "results"
    (results / "robots").mkdir(parents=True)
    shutil.copy(
        ROOT / "docs" / "results" / "robots" / "robots.json", results / "robots" / "robots.json"
    )
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{tables.BEGIN}\n| typed | table |\n{tables.END}\nrest\n")
    bench = tmp_path / "benchmarks.md"
    rl = tmp_path / "rl.md"
    rl.write_text(f"top\n{tables.RL_BEGIN}\nold\n{tables.RL_END}\n")
    argv = [
        "--results",
        str(results),
        "--readme",
        str(readme),
        "--benchmarks",
        str(bench),
        "--rl-doc",
        str(rl),
    ]
    assert tables.main(argv + ["--check"]) == 1
    assert tables.main(argv) == 0 and tables.main(argv + ["--check"]) == 0
    assert "old" not in rl.read_text() and "Not in the committed results yet" in rl.read_text()
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("rest\n") and "| typed |" not in text
    assert "| wet floor |" in text  # from the robots file
    # a missing file gives the command that writes it instead of a table
    assert (
        "Not in the committed results yet: `python -m baselines.experiments.reproduce_constrained"
        in text
    )


def test_replace_region_needs_the_markers():
    from ilqg_envs.errors import FileFormatError

    with pytest.raises(FileFormatError, match="README: expected the markers"):
        tables.replace_region("no markers here", "x")


def _rl_aggregate(runs_finished, regrets):
    table = [
        {
            "env": e,
            "method": "PPO-shared",
            "runs": 5,
            "normalised": 0.99,
            "normalised_lo": 0.98,
            "normalised_hi": 0.995,
            "regret": g,
            "regret_lo": g / 2,
            "regret_hi": 2 * g,
        }
        for e, g in regrets.items()
    ]
    table.append(
        {
            "env": "LinearGaussian",
            "method": "Nash",
            "runs": 1,
            "normalised": 1.0,
            "normalised_lo": 0.99,
            "normalised_hi": 1.01,
            "regret": -0.5,
            "regret_lo": -1,
            "regret_hi": 0,
        }
    )
    return {
        "backend": "rliable",
        "headline": {"table": table, "eval_episodes": 100},
        "cells": {"runs_finished": runs_finished, "runs_planned": 80},
        "probability_of_improvement": None,
    }


def test_rl_benchmark_table_says_when_the_run_is_partial_and_which_goals_are_met():
    from baselines.tables import RENDER

    text = RENDER["rl_benchmark"](_rl_aggregate(30, {"LinearGaussian": 0.08, "RandomLQGame": 0.3}))
    assert "Partial run: 30 of 80 training runs finished" in text and "resumes the sweep" in text
    # the reference row (regret -0.5) is not a learned baseline: it must not count for the goal
    assert (
        "LinearGaussian: PPO-shared 0.08 (met)" in text
        and "RandomLQGame: PPO-shared 0.3 (not met)" in text
    )
    assert "summed regret <= 0.1" in text
    full = RENDER["rl_benchmark"](_rl_aggregate(80, {"LinearGaussian": 0.08}))
    assert "Partial" not in full
