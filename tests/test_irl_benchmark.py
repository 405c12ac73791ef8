"""The IRL benchmark experiment on a tiny grid: cells, resumable sweep, leaderboard, goals, files."""

import hashlib
import json
from pathlib import Path

import pytest

from baselines.experiments import irl_benchmark as ib
from baselines.sweep import cell_key
from ilqg_envs.errors import ConfigError


def _tiny(out):
    return ib.Config(
        out=str(out),
        progress=False,
        scenarios=("paper_linear_game",),
        regimes=("full_state", "incomplete"),
        methods=("algorithm1", "behaviour_cloning", "kkt_residual", "max_likelihood"),
        seeds=2,
        n_episodes=12,
        sample_sizes=(8, 12),
        sample_regime="full_state",
        sample_scenarios=("paper_linear_game",),
        ml_maxiter=3,
        epic_episodes=10,
        bootstrap=200,
        executor="serial",
        workers=1,
    )


def _digest(cells):
    return hashlib.sha1(json.dumps(cells, sort_keys=True).encode()).hexdigest()


# (argv, number of cells, sha1 of the cell list): computed with the argparse version of the module
# (before the port onto baselines.config), so a cells.jsonl it wrote resumes without recomputing
CELLS_OF_THE_ARGPARSE_VERSION = [
    ([], 560, "fb32c8cac9f7aa85889f44130b9f98a59ad6f1be"),
    (["--full"], 560, "fb32c8cac9f7aa85889f44130b9f98a59ad6f1be"),
    (["--quick"], 84, "23df26cf25568911c4b83c201b4b0776c4bf73ec"),
    (
        ["--full", "--scenarios", "paper_linear_game,random_game", "--no-curves"],
        200,
        "dcbe3552db61ba2e6ab71f38c8064fcb9c40c7bf",
    ),
    (
        ["--quick", "--scenarios", "robots", "--regimes", "partial,incomplete"],
        16,
        "0e5a949f40f31676b7ee7d47fc79640611d93676",
    ),
]


@pytest.mark.parametrize("argv,n,digest", CELLS_OF_THE_ARGPARSE_VERSION)
def test_cells_are_those_of_the_argparse_version(argv, n, digest):
    cells = ib.cells_of(ib.parse_args(argv))
    assert len(cells) == n and _digest(cells) == digest


def test_cells_of_the_committed_run_resume():
    """Every cell of the committed linear-games run (written before the port) is found by key."""
    path = Path(__file__).resolve().parents[1] / "docs/results/irl/linear_games/cells.jsonl"
    if not path.is_file():
        pytest.skip(f"{path} is not in this checkout")
    done = {json.loads(line)["key"] for line in path.read_text().splitlines() if line.strip()}
    cells = ib.cells_of(
        ib.parse_args(["--full", "--scenarios", "paper_linear_game,random_game", "--no-curves"])
    )
    assert {cell_key(c) for c in cells} <= done
    assert cells[0] == {
        "scenario": "paper_linear_game",
        "regime": "policy",
        "method": "algorithm1",
        "n_episodes": 100,
        "seed": 0,
        "options": {"joint_fallback": False},
        "epic_episodes": 50,
    }


def test_config_is_checked_and_the_sizes_exclusive():
    with pytest.raises(SystemExit):
        ib.parse_args(["--quick", "--full"])
    with pytest.raises(ConfigError, match="scenarios: expected one of"):
        ib.Config(scenarios=("no_such_scenario",))
    with pytest.raises(ConfigError, match="seeds: expected an int >= 1, found 0"):
        ib.Config(seeds=0)
    cfg = ib.parse_args(
        ["--seed", "3", "--seeds", "2", "--workers", "1", "--executor", "serial", "--no-curves"]
    )
    assert cfg.dataset_seeds == (3, 4) and cfg.curve_scenarios == () and cfg.workers == 1
    assert {c["seed"] for c in ib.cells_of(cfg)} == {3, 4}


def test_tiny_benchmark_runs_resumes_and_writes(tmp_path):
    cfg = _tiny(tmp_path)
    cells = ib.cells_of(cfg)
    assert (
        len(cells) == 1 * 2 * 4 * 2 + 4 * 2
    )  # the n = 12 full_state cells are shared with the curves
    res = ib.run(cfg)
    assert len(res.rows) == len(cells)
    exact = [r for r in res.rows if r["cell"]["regime"] == "full_state"]
    assert all(r["error"] == "" for r in exact), [r["error"] for r in exact if r["error"]]
    for r in res.rows:  # a failed fit is recorded, not raised
        assert isinstance(r["error"], str)
        if r["error"]:
            assert (
                r["policy_deviation"] is None and r["transfer_regret"] != r["transfer_regret"]
            )  # NaN
    by = {(r["scenario"], r["regime"], r["method"]): r for r in res.leaderboard}
    a1 = by[("paper_linear_game", "full_state", "algorithm1")]
    assert a1["policy_deviation"] < 1e-8 and a1["nominal_regret"] < 1e-9
    assert a1["transfer_regret_lo"] <= a1["transfer_regret"] <= a1["transfer_regret_hi"]
    assert "epic" not in by[("paper_linear_game", "full_state", "behaviour_cloning")]  # reward-free
    assert set(res.goals) == {"algorithm1_exact", "max_likelihood_wins"}
    paths = ib.write_outputs(res, tmp_path, command="test")
    names = {p.name for p in paths}
    assert {
        "leaderboard.csv",
        "results.json",
        "leaderboard.md",
        "sample_complexity.png",
        "epic_vs_regret.png",
    } <= names
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["metadata"]["seeds"] == [0, 1] and data["timing"]["cells"] == len(cells)
    # resumable: a second run reads every cell back instead of recomputing it
    n_lines = len((tmp_path / "cells.jsonl").read_text().splitlines())
    again = ib.run(cfg)
    assert len((tmp_path / "cells.jsonl").read_text().splitlines()) == n_lines
    assert [r["seconds"] for r in again.rows] == [r["seconds"] for r in res.rows]


def test_main_runs_a_one_cell_grid_and_returns_the_result(tmp_path, capsys):
    res = ib.main(
        [
            "--out",
            str(tmp_path),
            "--executor",
            "serial",
            "--workers",
            "1",
            "--scenarios",
            "paper_linear_game",
            "--regimes",
            "full_state",
            "--methods",
            "algorithm1",
            "--seeds",
            "1",
            "--n-episodes",
            "8",
            "--no-curves",
            "--epic-episodes",
            "5",
            "--bootstrap",
            "50",
            "--no-progress",
        ]
    )
    assert (
        isinstance(res, ib.IRLBenchmarkResult) and len(res.rows) == 1 and res.rows[0]["error"] == ""
    )
    assert res.config.out == str(tmp_path) and (tmp_path / "leaderboard.md").is_file()
    meta = json.loads((tmp_path / "results.json").read_text())["metadata"]
    assert meta["config"]["workers"] == 1 and meta["command"].endswith("--no-progress")
    assert "| paper_linear_game | full_state | algorithm1 |" in capsys.readouterr().out
