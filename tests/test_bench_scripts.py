"""Smoke tests of the benchmark modules (speed itself is measured by running them, not in tests),
and the per-player loop solver they compare with against solve_nash."""

import json

import numpy as np

import ilqg_envs as il
from baselines.experiments import bench_core, bench_envs


def test_bench_core_runs_and_reports_every_measurement(capsys, tmp_path):
    res = bench_core.main(["--repeats", "1", "--json", str(tmp_path / "core.json")])
    assert len(res) == 14 and all(v > 0 for v in res.values() if not isinstance(v, str))
    assert res["solve_nash / compiled floor [x]"] > 0  # numba is in the dev lock
    assert "BLAS threads: 1" in capsys.readouterr().out
    data = json.loads((tmp_path / "core.json").read_text())
    assert data["results"] == res and data["metadata"]["config"]["repeats"] == 1
    assert data["metadata"]["command"] and data["metadata"]["version"]


def test_per_player_loop_solver_is_an_independent_nash_solver():
    """The comparison of bench_core solves the same game: its policy is a Nash equilibrium (no player
    gains by a unilateral change: nash_gap ~ 0) and equals solve_nash's."""
    import ilqg_envs as il
    from ilqg_envs.core.game import AffineStrategy
    from ilqg_envs.scenarios import random_game

    game = random_game(3, 4, [1, 2, 1], 6, seed=3)
    K, a = bench_core.solve_nash_loop(game)
    strategy = AffineStrategy(
        [np.stack([K[t][i] for t in range(game.T)]) for i in range(3)],
        [np.stack([a[t][i] for t in range(game.T)]) for i in range(3)],
    )
    assert (
        np.abs(il.nash_gap(game, strategy)).max()
        < 1e-9 * np.abs(il.expected_costs(game, strategy)).max()
    )
    assert bench_core.loop_agrees(game, il.solve_nash(game).strategy) < 1e-9


def test_bench_envs_dict_loop_is_measured_beside_the_envs(tmp_path):
    res = bench_envs.main(
        [
            "--quick",
            "--only",
            "ilqg/LinearGaussian-v0",
            "dict-loop",
            "--json",
            str(tmp_path / "e.json"),
        ]
    )
    assert set(res) == {"ilqg/LinearGaussian-v0", "dict-loop (bare Python loop, paper's game)"}
    assert json.loads((tmp_path / "e.json").read_text())["results"] == res


def test_frozen_reference_solvers_give_the_current_solvers_answers():
    """The benchmarks' fixed denominators solve the same problems as the library's solvers."""
    from baselines.experiments import reference_solvers
    from ilqg_envs.scenarios import paper_linear_game, random_game

    game = random_game(3, 4, [1, 2, 1], 7, seed=2)
    a, b = reference_solvers.solve_nash(game), il.solve_nash(game)
    np.testing.assert_allclose(a.strategy.K_all, b.strategy.K_all, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.expected_costs, b.expected_costs, rtol=1e-12)
    game = paper_linear_game(seed=1)
    a, b = reference_solvers.solve_gne(game), il.solve_gne(game)
    np.testing.assert_allclose(a.lam, b.lam, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.strategy.alpha_all, b.strategy.alpha_all, rtol=1e-12, atol=1e-14)


def test_compiled_floor_is_the_same_riccati_recursion():
    """bench_core's numba floor gives solve_nash's gains and offsets (so it times the same work)."""
    from ilqg_envs.scenarios import random_game

    floor = bench_core.riccati_floor()
    game = random_game(3, 4, [1, 2, 1], 7, seed=4)
    X = floor(*bench_core.floor_inputs(game))
    s = il.solve_nash(game).strategy
    np.testing.assert_allclose(X[..., :-1], s.K_all, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(X[..., -1], s.alpha_all, rtol=1e-10, atol=1e-12)


def test_rotated_medians_run_every_function_once_a_round_in_rotated_order():
    calls = []
    fns = {k: (lambda k=k: calls.append(k)) for k in "abc"}
    med = bench_core.rotated_medians(fns, 3)
    assert set(med) == set("abc") and all(v >= 0 for v in med.values())
    assert calls == list("abc") + list("bca") + list("cab")
