"""The RL benchmark's --quick smoke run, its resumption, and its statistics against known values."""

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.experiments import rl_benchmark as rb
from baselines.sweep import load_rows, run_sweep
from ilqg_envs.errors import ConfigError


@pytest.mark.slow
def test_quick_run_writes_scores_curves_references_and_resumes(tmp_path, capsys):
    out = rb.main(["--quick", "--out", str(tmp_path), "--no-progress"])
    rows = list(load_rows(tmp_path / "runs.jsonl").values())
    assert len(rows) == 2 * 2 * 2  # PPO, SAC x shared, independent x 2 seeds
    for r in rows:
        res = r["result"]
        s = res["score"]
        assert (
            s["n_episodes"] == 100
            and s["exact_references"]
            and s["entropy"] == rb.Config().eval_entropy
        )
        assert np.isfinite(s["normalised_total"]) and np.isfinite(s["regret_total"])
        assert len(res["curve"]) >= 2 and all(np.isfinite(p[1]) for p in res["curve"])
        for f in res[
            "models"
        ]:  # saved with the normalisation statistics, loadable without unpickling
            side = json.loads(open(f.replace(".zip", ".json")).read())
            assert side["obs_norm"] is not None
    refs = [r["result"] for r in load_rows(tmp_path / "references.jsonl").values()]
    assert sorted(r["algo"] for r in refs) == ["Nash", "expert"]
    for r in refs:  # the same evaluation as the learned runs
        assert (
            r["score"]["n_episodes"] == 100
            and r["score"]["entropy"] == rows[0]["result"]["score"]["entropy"]
        )
    agg = json.loads((tmp_path / "aggregate.json").read_text())
    assert {r["method"] for r in agg["per_env"]} == {
        "PPO-shared",
        "PPO-independent",
        "SAC-shared",
        "SAC-independent",
    }
    assert agg["probability_of_improvement"] is not None
    assert {r["method"] for r in agg["headline"]["table"]} == {
        "PPO-shared",
        "PPO-independent",
        "SAC-shared",
        "SAC-independent",
        "Nash",
        "expert",
    }
    assert out["table"] == agg["headline"]["table"]
    for name in ("curves.png", "profiles.png", "iqm.png", "runs.csv"):
        assert (tmp_path / name).stat().st_size > 0
    csv = (tmp_path / "runs.csv").read_text()
    assert ",Nash,reference," in csv and ",expert,reference," in csv
    printed = capsys.readouterr().out
    assert (
        "IQM normalised" in printed
        and "IQM regret" in printed
        and "Nash" in printed
        and "expert" in printed
    )
    # resumption: a second run computes nothing (the sweep files have every cell)
    before = {f: (tmp_path / f).read_bytes() for f in ("runs.jsonl", "references.jsonl")}
    cfg = rb.Config.from_kwargs(
        **dict(rb.Config.QUICK, quick=True, out=str(tmp_path), progress=False)
    )
    fail = lambda c: pytest.fail("recomputed a finished cell")  # noqa: E731
    again = run_sweep(
        fail, rb.cells_of(cfg), tmp_path / "runs.jsonl", executor="serial", progress=False
    )
    again_refs = run_sweep(
        fail,
        rb.reference_cells(cfg),
        tmp_path / "references.jsonl",
        executor="serial",
        progress=False,
    )
    assert len(again) == 8 and len(again_refs) == 2
    assert {f: (tmp_path / f).read_bytes() for f in before} == before


@pytest.mark.parametrize("env", rb.LINEAR_ENVS)
def test_equilibrium_reference_row_scores_one_within_monte_carlo_error(env):
    """The Nash row, rolled out in the env on the learned runs' evaluation seeds, against the exact
    expected costs of the equilibrium (expected_costs): normalised 1 and regret 0 within 4 SE."""
    cfg = rb.Config()
    cell = next(c for c in rb.reference_cells(cfg) if c["env"] == env and c["reference"] == "Nash")
    s = rb.reference_cell(cell)["score"]
    assert (
        s["exact_references"]
        and s["n_episodes"] == cfg.eval_episodes
        and s["entropy"] == cfg.eval_entropy
    )
    assert (
        0 < s["normalised_total_se"] < 0.05 and s["regret_total_se"] > 0
    )  # a Monte Carlo estimate, not a copy
    assert abs(s["normalised_total"] - 1.0) < 4 * s["normalised_total_se"]
    assert abs(s["regret_total"]) < 4 * s["regret_total_se"]
    assert (
        max(s["nash_gap_relative"]) < 1e-6
    )  # the fit of the rolled-out equilibrium is the equilibrium


def test_expert_reference_row_identifies_from_demonstrations_and_is_scored_alike():
    cfg = rb.Config.from_kwargs(envs=("RandomLQGame",))
    ref = {c["reference"]: rb.reference_cell(c) for c in rb.reference_cells(cfg)}
    e, n = ref["expert"], ref["Nash"]
    assert e["error"] == "" and e["expert"]["identified"] and e["expert"]["demonstrations"] == 200
    assert (
        e["score"]["entropy"] == n["score"]["entropy"]
        and e["score"]["n_episodes"] == n["score"]["n_episodes"]
    )
    # the references of both rows are the same exact numbers; the expert's regret is within MC error of 0
    assert e["score"]["nash_return_total"] == n["score"]["nash_return_total"]
    assert abs(e["score"]["regret_total"]) < 4 * e["score"]["regret_total_se"]
    summary = rb.reference_summary([n, e])
    assert [r["method"] for r in summary] == ["Nash", "expert"]
    lo, hi = summary[0]["normalised_ci95"]
    assert lo < 1.0 < hi and hi - lo == pytest.approx(2 * 1.96 * summary[0]["normalised_se"])


def test_options_of_the_command_line():
    cfg = rb.Config.from_argv(
        [
            "--envs",
            "LinearGaussian,RandomLQGame",
            "--algos",
            "PPO",
            "--sharing",
            "shared",
            "--seeds",
            "3",
            "--budget",
            "1000",
            "--executor",
            "ray",
            "--workers",
            "4",
            "--address",
            "auto",
            "--no-progress",
            "--out",
            "somewhere",
            "--measure",
        ]
    )
    assert (
        cfg.envs == ("LinearGaussian", "RandomLQGame")
        and cfg.algos == ("PPO",)
        and cfg.sharing == ("shared",)
    )
    assert (cfg.executor, cfg.workers, cfg.address, cfg.progress, cfg.out, cfg.measure) == (
        "ray",
        4,
        "auto",
        False,
        "somewhere",
        True,
    )
    assert rb.budgets_of(cfg) == {"PPO": {"LinearGaussian": 1000, "RandomLQGame": 1000}}
    cells = rb.cells_of(cfg)
    assert [c["seed"] for c in cells] == [0, 1, 2] * 2
    # a cell is what the sweep files of earlier versions hold, so their finished runs are kept
    assert cells[0] == dict(
        env="LinearGaussian",
        algo="PPO",
        sharing="shared",
        seed=0,
        budget=1000,
        n_copies=4,
        rounds=4,
        normalize=True,
        hyperparameters=rb.TUNED["PPO"],
        eval_episodes=100,
        eval_entropy=20_261_215,
        curve_points=5,
        curve_episodes=20,
        br_budget=20_000,
        model_dir=str(Path("somewhere") / "models" / "LinearGaussian-PPO-shared-s0-b1000"),
    )
    full = rb.Config.from_argv(["--full"])  # PPO on every env, SAC on the linear ones only
    assert rb.budgets_of(full) == {
        "PPO": dict.fromkeys(rb.ENVS, 250_000),
        "SAC": dict.fromkeys(rb.LINEAR_ENVS, 20_000),
    }
    assert len(rb.cells_of(full)) == 5 * 2 * 5 + 3 * 2 * 5 and len(rb.reference_cells(full)) == 10
    assert rb.reference_cells(rb.Config(references=False)) == []
    quick = rb.Config.from_argv(["--quick", "--seed", "3"])
    assert [
        c["seed"] for c in rb.cells_of(quick) if c["algo"] == "PPO" and c["sharing"] == "shared"
    ] == [3, 4]
    assert rb.hyperparameters_of(quick)["PPO"] == {
        "learning_rate": "linear:1e-3",
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
    }  # the tuned schedule, quick sizes
    with pytest.raises(SystemExit):
        rb.main(["--quick", "--full"])


def test_aggregate_reports_iqm_intervals_and_the_probability_of_improvement():
    rng = np.random.default_rng(1)
    rows = [
        dict(
            env=e,
            algo=a,
            sharing="shared",
            seed=s,
            score=dict(
                normalised_total=float(rng.normal(m, 0.2)),
                regret_total=float(rng.normal(0.1, 0.05)),
            ),
        )
        for e in rb.LINEAR_ENVS
        for a, m in (("PPO", 0.8), ("SAC", 0.5))
        for s in range(6)
    ]
    agg = rb.aggregate(rows, reps=300)
    assert agg["backend"] == "baselines.stats"
    for r in agg["per_env"]:
        x = [
            row["score"][r["metric"]]
            for row in rows
            if row["env"] == r["env"] and f"{row['algo']}-{row['sharing']}" == r["method"]
        ]
        assert r["iqm"] == pytest.approx(np.mean(np.sort(x)[1:5]))  # the middle half of 6
        assert r["ci95"][0] <= r["iqm"] <= r["ci95"][1]
    poi = agg["probability_of_improvement"]
    assert poi["x"] == "PPO-shared" and 0.5 < poi["p"] <= 1.0


def test_bad_config():
    with pytest.raises(ConfigError, match=r"envs: expected one of \[.*\], found 'Nowhere'"):
        rb.Config.from_kwargs(envs=("Nowhere",))
    with pytest.raises(ConfigError, match=r"seeds: expected an int >= 2, found 1"):
        rb.Config.from_kwargs(seeds=1)
    with pytest.raises(ConfigError, match=r"eval_episodes: expected an int >= 100, found 20"):
        rb.Config.from_kwargs(eval_episodes=20)
    with pytest.raises(ConfigError, match=r"budget: expected an int >= 1, found 0"):
        rb.Config.from_kwargs(
            budget=0
        )  # a user's 0 is refused, never replaced by the default budgets
    with pytest.raises(
        ConfigError, match=r"executor: expected one of \['serial', 'process', 'ray'\], found 'mpi'"
    ):
        rb.Config.from_kwargs(executor="mpi")
    with pytest.raises(
        ConfigError, match=r"hyperparameters: expected entries ALGO.name=value .*found 'DQN.lr=1'"
    ):
        rb.Config.from_kwargs(hyperparameters=("DQN.lr=1",))
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['budgets'\]"):
        rb.Config.from_kwargs(budgets={})


def test_certificates_of_the_headline_are_the_summed_fit_gap_and_the_worst_agents_regret():
    runs = [
        {"score": {"nash_gap": [0.1, 0.2], "nash_return_total": -3.0, "regret": [-0.5, 0.4]}}
        for _ in range(4)
    ]
    c = rb._certificates(runs, reps=50)
    assert c["nash_gap"] == pytest.approx(0.1) and c["nash_gap_lo"] == pytest.approx(0.1)
    assert c["worst_agent_regret"] == pytest.approx(0.4)  # the summed regret, -0.1, would hide it
    nonlinear = [{"score": {"nash_gap": None, "nash_return_total": -3.0, "regret": [0.2, 0.1]}}]
    assert "nash_gap" not in rb._certificates(nonlinear, reps=50)
