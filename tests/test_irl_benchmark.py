"""The IRL benchmark experiment on a tiny grid: cells, resumable sweep, leaderboard, goals, files."""

import json

import numpy as np

from baselines.experiments import irl_benchmark as ib


def _tiny():
    return ib.IRLBenchmarkConfig(scenarios=("paper_linear_game",), regimes=("full_state", "incomplete"),
                                 methods=("algorithm1", "behaviour_cloning", "kkt_residual", "max_likelihood"),
                                 seeds=(0, 1), n_episodes=12, sample_sizes=(8, 12), sample_regime="full_state",
                                 sample_scenarios=("paper_linear_game",),
                                 method_options={"max_likelihood": {"maxiter": 3}, "algorithm1": {"joint_fallback": False}},
                                 epic_episodes=10, bootstrap=200, executor="serial", max_workers=1)


def test_tiny_benchmark_runs_resumes_and_writes(tmp_path):
    cfg = _tiny()
    cells = ib.cells_of(cfg)
    assert len(cells) == 1 * 2 * 4 * 2 + 4 * 2  # the n = 12 full_state cells are shared with the curves
    res = ib.run(cfg, tmp_path, progress=False)
    assert len(res.rows) == len(cells)
    exact = [r for r in res.rows if r["cell"]["regime"] == "full_state"]
    assert all(r["error"] == "" for r in exact), [r["error"] for r in exact if r["error"]]
    for r in res.rows:  # a failed fit is recorded, not raised
        assert isinstance(r["error"], str)
        if r["error"]:
            assert r["policy_deviation"] is None and r["transfer_regret"] != r["transfer_regret"]  # NaN
    by = {(r["scenario"], r["regime"], r["method"]): r for r in res.leaderboard}
    a1 = by[("paper_linear_game", "full_state", "algorithm1")]
    assert a1["policy_deviation"] < 1e-8 and a1["nominal_regret"] < 1e-9
    assert a1["transfer_regret_lo"] <= a1["transfer_regret"] <= a1["transfer_regret_hi"]
    assert "epic" not in by[("paper_linear_game", "full_state", "behaviour_cloning")]  # reward-free
    assert set(res.goals) == {"algorithm1_exact", "max_likelihood_wins"}
    paths = ib.write_outputs(res, tmp_path, command="test")
    names = {p.name for p in paths}
    assert {"leaderboard.csv", "results.json", "leaderboard.md", "sample_complexity.png", "epic_vs_regret.png"} <= names
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["metadata"]["seeds"] == [0, 1] and data["timing"]["cells"] == len(cells)
    # resumable: a second run reads every cell back instead of recomputing it
    n_lines = len((tmp_path / "cells.jsonl").read_text().splitlines())
    again = ib.run(cfg, tmp_path, progress=False)
    assert len((tmp_path / "cells.jsonl").read_text().splitlines()) == n_lines
    assert [r["seconds"] for r in again.rows] == [r["seconds"] for r in res.rows]


def test_bootstrap_median_ci():
    med, lo, hi = ib.bootstrap_median([1.0, 2.0, 3.0, 4.0, 100.0], 500)
    assert med == 3.0 and 1.0 <= lo <= med <= hi <= 100.0
    assert ib.bootstrap_median([None, None], 10)[0] == np.inf
