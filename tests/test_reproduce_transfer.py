"""Smoke tests of the transfer reproductions (baselines.experiments.reproduce_intersection and reproduce_robots).

Each script runs once with ``--quick`` into a temporary folder (module-scoped fixtures); the checks
compare its headline numbers with expectations that do not come from the scripts: identical
policies at epsilon = 0, the paper's Table I epsilons, monotone growth, the Theorem-1 bound lying
above the measurement, and the Monte-Carlo pipeline against the exact expected-cost formula.
"""

from __future__ import annotations

import csv
import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from ilqg_envs.errors import ConfigError

PAPER_TABLE_I_EPSILON = {"lab_floor": 0.0, "paper": 0.195, "fabric": 0.618, "wet_floor": 2.81}


def _run(tmp_path_factory, name: str, result: str):
    """Run ``baselines.experiments.<name>.main`` with --quick into a fresh folder: (module dict, folder,
    headline, JSON)."""
    mod = vars(importlib.import_module(f"baselines.experiments.{name}"))
    out = tmp_path_factory.mktemp(name)
    headline = mod["main"](["--quick", "--out", str(out), "--no-progress"])
    return mod, out, headline, json.loads((out / result).read_text())


@pytest.fixture(scope="module")
def intersection(tmp_path_factory):
    return _run(tmp_path_factory, "reproduce_intersection", "intersection.json")


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    return _run(tmp_path_factory, "reproduce_robots", "robots.json")


def _csv_rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


# ----------------------------------------------------------------------------------------------
# intersection


def test_intersection_writes_every_file_with_metadata(intersection):
    _, out, headline, data = intersection
    for name in (
        "fig4_trajectories.png",
        "fig5_cost_perturbation.png",
        "fig5_bound.png",
        "transfer_worlds.png",
    ):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    meta = data["metadata"]
    assert meta["config"]["quick"] is True and meta["seeds"]["base"] == 0
    assert meta["version"] and "git_commit" in meta
    rows = _csv_rows(out / "fig5_linear.csv")
    assert len(rows) == len(meta["config"]["epsilons"]) * meta["config"]["realisations"]
    worlds = {r["world"] for r in _csv_rows(out / "transfer_worlds.csv")}
    assert worlds == {"nonlinear", "highway"}
    assert set(headline["files"]) >= {
        "fig4",
        "fig5",
        "fig5_bound",
        "csv_linear",
        "csv_worlds",
        "json",
    }


def test_intersection_identified_costs_transfer_exactly_at_epsilon_zero(intersection):
    _, _, headline, data = intersection
    # at epsilon = 0 the identified costs reproduce the expert policy (to the identifier's tolerance),
    # so the perturbation vanishes: orders of magnitude below its value at epsilon = 1e-3
    J = abs(
        headline["expert_total_cost"]
    )  # the re-centred game's costs drop constants: can be negative
    assert abs(headline["epsilon_zero_total"]) <= 1e-7 * J
    nonlinear_zero = [s for s in data["worlds"]["nonlinear"] if s["epsilon"] == 0.0][0]
    assert nonlinear_zero["median_abs_mc"] <= min(1e-6 * J, 1e-3 * headline["medians"]["0.001"])


def test_intersection_perturbation_grows_and_is_linear_for_small_epsilon(intersection):
    _, _, headline, data = intersection
    eps = [float(e) for e in headline["medians"]]
    med = list(headline["medians"].values())
    assert eps == sorted(eps) and all(a < b for a, b in zip(med, med[1:]))  # increasing in median
    # small epsilon: perturbation / epsilon roughly constant (within a factor 3, not 10 as for e^2)
    r1, r2 = med[0] / eps[0], med[1] / eps[1]
    assert 1 / 3 < r2 / r1 < 3
    rg = data["fig5_linear"]["regime"]
    assert 0.5 < rg["loglog_slope"] < 1.5
    # the documented rule: beyond the fit, no point up to linear_until exceeds the line by the
    # tolerance, and the point where growth stops being linear does
    for e, q in zip(eps, rg["ratio_to_line"]):
        if rg["fit_max_epsilon"] < e <= rg["linear_until"]:
            assert q <= rg["tolerance"]
        if e == rg["nonlinear_from"]:
            assert q > rg["tolerance"]


def test_intersection_theorem_bound_lies_above_measurement(intersection):
    _, _, _, data = intersection
    for s in data["fig5_linear"]["summary"]:
        assert s["log10_bound_total"] > np.log10(s["max_abs"])
        assert (
            s["measured_size"] >= s["epsilon"] * 0.9
        )  # spectral sizes of elementwise noise exceed epsilon


def test_intersection_noise_on_costs_alone_is_linear_in_epsilon(intersection):
    # Lemma 1: a cost-parameter error of size epsilon moves the policy, hence the cost, by O(epsilon)
    _, _, _, data = intersection
    s = data["fig5_linear"]["summary"]
    ratios = [x["median_abs_costs_only"] / x["epsilon"] for x in s]
    assert max(ratios) / min(ratios) < 3


def test_intersection_monte_carlo_pipeline_matches_exact_formula_in_linear_env(intersection):
    """world_costs + paired MC through an env stepping (A', B') must agree with the exact value."""
    from ilqg_envs.core.inverse import identify
    from ilqg_envs.envs.lq_env import LQGameParallelEnv
    from ilqg_envs.scenarios.intersection import intersection_scenario

    mod, _, _, _ = intersection
    cfg = mod["parse_args"](["--quick", "--no-progress"])
    sc = intersection_scenario()
    ident = identify(sc.game.dynamics, sc.nash_strategy())
    d = mod["Draws"](cfg, sc.game, ident.costs).get(0.01, 0)
    env = LQGameParallelEnv(sc.game.replace(dynamics=d.dynamics), dtype=np.float64)
    env.scenario = sc
    seeds = list(range(300))
    E = mod["world_costs"](env, d.cvp.expert_strategy, seeds)
    I = mod["world_costs"](env, d.cvp.identified_strategy, seeds)
    from ilqg_envs.core.transfer import cost_value_perturbation_mc

    mc = cost_value_perturbation_mc(E["lq"], I["lq"], paired=True)
    assert abs(mc.total - d.cvp.total) < 4 * mc.total_se
    assert np.allclose(
        E["lq"].mean(axis=0), d.cvp.expert_costs, atol=4 * E["lq"].std(axis=0).max() / np.sqrt(300)
    )


def test_intersection_perturbed_world_matches_the_linear_formula_at_small_epsilon(
    intersection, tmp_path
):
    """--perturb-world: the RK4 world perturbed by the draw's (A' - A, B' - B) should agree with the
    exact linear value at small epsilon up to Monte-Carlo error and the (second-order) model mismatch."""
    mod = intersection[0]
    mod["main"](
        [
            "--quick",
            "--perturb-world",
            "--worlds",
            "nonlinear",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    rows = [
        r
        for r in _csv_rows(tmp_path / "transfer_worlds.csv")
        if float(r["epsilon_nominal"]) == 0.01
    ]
    assert rows and all(r["world_perturbed"] == "True" for r in rows)
    for r in rows:
        mc, se, exact = float(r["mc_total"]), float(r["mc_se"]), float(r["linear_exact_total"])
        assert abs(mc - exact) < 4 * se + 0.25 * abs(exact), (mc, se, exact)


def test_intersection_rejects_bad_arguments(intersection):
    mod = intersection[0]
    with pytest.raises(
        ConfigError, match=r"worlds: expected one of \['nonlinear', 'highway'\], found 'moon'"
    ):
        mod["parse_args"](["--worlds", "nonlinear,moon"])
    with pytest.raises(ConfigError, match=r"epsilons: expected a non-empty grid of epsilons > 0"):
        mod["parse_args"](["--epsilons", "0,0.1"])
    with pytest.raises(ConfigError, match=r"nonlinear_rollouts: expected an int >= 2"):
        mod["parse_args"](["--nonlinear-rollouts", "1"])


# ----------------------------------------------------------------------------------------------
# robots


def test_robots_writes_every_file_with_metadata(robots):
    _, out, headline, data = robots
    assert (out / "fig7_trajectories.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = _csv_rows(out / "table1.csv")
    assert [r["surface"] for r in table] == list(PAPER_TABLE_I_EPSILON)
    assert len(_csv_rows(out / "runs.csv")) == 4 * headline["runs"] == 40
    assert data["metadata"]["config"]["quick"] is True and data["metadata"]["seeds"]["base"] == 0


def test_robots_epsilons_match_table_one(robots):
    table = robots[2]["table"]
    for surface, eps in PAPER_TABLE_I_EPSILON.items():
        assert table[surface]["epsilon"] == pytest.approx(eps, abs=1e-4)


def test_robots_lab_floor_transfers_exactly_and_model_is_unbiased(robots):
    lab = robots[2]["table"]["lab_floor"]
    # on the expert's own surface the identified policy is the expert's: Definition 2 is round-off
    assert abs(lab["def2_exact"]) < 1e-6 and abs(lab["def2_mc"]) < 1e-6
    # and the linear model predicts the nonlinear robots' mean cost (signed perturbation ~ 0)
    assert abs(lab["precision_mean"]) < 4 * lab["precision_mean_se"]


def test_robots_perturbation_grows_with_epsilon_and_wet_floor_is_not_transferable(robots):
    t = robots[2]["table"]
    key = "precision_avg_abs"
    assert t["lab_floor"][key] < t["paper"][key] and t["lab_floor"][key] < t["fabric"][key]
    assert t["wet_floor"]["avg_abs_perturbation"] > 10 * max(
        t[s]["avg_abs_perturbation"] for s in ("lab_floor", "paper", "fabric")
    )


def test_robots_rejects_bad_arguments(robots):
    mod = robots[0]
    with pytest.raises(ConfigError, match=r"runs: expected an int >= 2, found 1"):
        mod["parse_args"](["--runs", "1"])
    with pytest.raises(ConfigError, match=r"seed: expected an int >= 0, found -1"):
        mod["parse_args"](["--seed", "-1"])
    with pytest.raises(ConfigError, match=r"surfaces: expected one of .*found 'ice'"):
        mod["parse_args"](["--surfaces", "paper,ice"])
    with pytest.raises(SystemExit):  # --quick and --full exclude each other
        mod["parse_args"](["--quick", "--full"])


def test_robots_main_prints_table_one(robots, capsys):
    mod, _, headline, _ = robots
    text = mod["headline"](headline)
    assert text.startswith("Table I (10 runs per surface")
    for label in ("Lab floor (expert)", "Paper", "Fabric", "Wet floor"):
        assert f"\n{label} " in text
    # main prints exactly this (robots is fast enough to run once more here, at 2 precision runs)
    mod["main"](
        [
            "--quick",
            "--precision-runs",
            "2",
            "--surfaces",
            "lab_floor",
            "--out",
            str(robots[1] / "again"),
            "--no-progress",
        ]
    )
    out = capsys.readouterr().out
    assert "Table I (10 runs per surface" in out and "Lab floor (expert)" in out
