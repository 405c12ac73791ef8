"""The ilqg command line: every subcommand runs, and `reproduce all --quick` writes a report that
links every figure and table it produced."""

import re

import numpy as np
import pytest

import ilqg_envs as il
from baselines.cli import main
from ilqg_envs.scenarios import paper_linear_game


def test_envs_solve_identify(tmp_path, capsys):
    assert main(["envs"]) == 0
    assert "ilqg/UnicycleRobots-v0" in capsys.readouterr().out
    il.save_game(tmp_path / "g.json", paper_linear_game(seed=3))
    assert main(["solve", str(tmp_path / "g.json"), "--out", str(tmp_path / "s.npz")]) == 0
    out = capsys.readouterr().out
    assert "generalized Nash equilibrium" in out and "Nash gap" in out
    s = il.load_strategy(tmp_path / "s.npz")
    assert main(["identify", str(tmp_path / "g.json"), "--strategy", str(tmp_path / "s.npz"),
                 "--out", str(tmp_path / "id.npz")]) == 0
    ident_game = il.load_game(tmp_path / "id.npz")
    again = il.solve_gne(ident_game).strategy
    np.testing.assert_allclose(again.K_all, s.K_all, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(again.alpha_all, s.alpha_all, rtol=1e-6, atol=1e-9)


def test_demo_writes_its_figure(tmp_path):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "demo_core_mean_trajectories.png").stat().st_size > 1000


@pytest.mark.slow
def test_reproduce_all_quick_writes_a_report_linking_every_figure(tmp_path, capsys):
    assert main(["reproduce", "all", "--quick", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    pngs = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.png"))
    csvs = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.csv"))
    assert len(pngs) >= 10 and len(csvs) >= 6
    linked = set(re.findall(r"\]\(([^)]+)\)", report))
    assert set(pngs) <= linked and set(csvs) <= linked
    for part in ("constrained", "intersection", "robots", "baselines", "transfer-baselines"):
        assert f"## {part}" in report


def test_errors_end_with_exit_code_2(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "missing.npz")]) == 2
    assert "path: expected an existing file" in capsys.readouterr().err
