"""Smoke test of baselines.experiments.reproduce_constrained --quick: files, per-game numbers, honest
counts; the configuration's validation; and that the scripts/ shim runs the module."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "reproduce_constrained.py"


def load_script():
    from baselines.experiments import reproduce_constrained

    return reproduce_constrained


def test_quick_run_writes_every_output(tmp_path, capsys):
    summary = load_script().main(["--quick", "--no-progress", "--out", str(tmp_path)])
    assert "our dual step reproduces 5" in capsys.readouterr().out
    for name in (
        "fig2_residuals_deviations.png",
        "fig3_episodes.png",
        "sample_complexity.png",
        "paper_games.csv",
        "random_games.csv",
        "sample_complexity.csv",
        "constrained.json",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    data = json.loads((tmp_path / "constrained.json").read_text())
    assert data["metadata"]["config"]["quick"] is True
    assert data["summary"] == json.loads(json.dumps(summary))  # main returns what the file holds
    summary = data["summary"]
    rows = [
        r
        for r in csv.DictReader(
            line for line in open(tmp_path / "paper_games.csv") if not line.startswith("#")
        )
    ]
    assert len(rows) == len(data["paper_games"]) == 5
    pg = summary["paper_games"]
    assert pg["ours_reproduces"] == pg["n"] == 5  # ours reproduces every game
    assert pg["qp_relative_residual_max"]["max"] <= 1e-8 and pg["ours_policy"]["max"] <= 1e-6
    rg = summary["random_games"]
    assert rg["ours_reproduces"] == rg["n"] == 6 and 0 <= rg["paper_reproduces"] <= rg["n"]
    sc = summary["sample_complexity"]
    assert sc["runs"] == 6 and -0.8 <= sc["fitted_slope"] <= -0.3


def test_config_is_validated():
    mod = load_script()
    from ilqg_envs.errors import ConfigError

    with pytest.raises(ConfigError, match="n_games: expected an int >= 1, found 0"):
        mod.parse_args(["--n-games", "0"])
    with pytest.raises(ConfigError, match="episodes: expected at most n_games = 2, found 5"):
        mod.parse_args(["--n-games", "2"])
    with pytest.raises(ConfigError, match=r"sample_sizes: expected an int >= 4, found \(2, 8\)"):
        mod.parse_args(["--sample-sizes", "2,8"])
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['n_game'\]"):
        mod.Config.from_kwargs(n_game=3)
    with pytest.raises(ConfigError, match=r"n_games: expected an int, found 2.5"):
        mod.Config.from_kwargs(n_games=2.5)
    # a user's 0 is not replaced by a default: it reaches the check (and is refused there)
    with pytest.raises(ConfigError, match=r"sample_repeats: expected an int >= 1, found 0"):
        mod.parse_args(["--sample-repeats", "0"])
    assert mod.parse_args(["--seed", "0", "--input-noise", "0"]).input_noise == 0.0
    with pytest.raises(SystemExit):
        mod.parse_args(["--quick", "--full"])


def test_script_shim_runs_the_module():
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "--quick" in proc.stdout and "(default 100; --quick: 5)" in proc.stdout
