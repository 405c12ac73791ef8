"""The RL benchmark's hyperparameter search and its transfer evaluation: the learning-rate
schedule, the search's choice, and the transfer cells against the benchmark's own scores."""

import json
from pathlib import Path

import pytest

from baselines.experiments import rl_benchmark as rb
from baselines.experiments import rl_search, rl_transfer
from baselines.sb3_agents import LinearSchedule, parse_schedule
from baselines.sweep import load_rows
from ilqg_envs.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_linear_schedule_decays_to_zero_and_never_goes_negative():
    s = LinearSchedule(1e-3)
    assert s(1.0) == 1e-3 and s(0.5) == 5e-4 and s(0.0) == 0.0
    # SB3's last rollout can overshoot the requested steps: progress_remaining < 0 must not give a
    # negative learning rate (gradient ascent)
    assert s(-0.03) == 0.0
    assert repr(s) == "linear:0.001" and isinstance(
        parse_schedule("x", "linear:1e-3"), LinearSchedule
    )
    assert parse_schedule("x", 3e-4) == 3e-4


@pytest.mark.parametrize("bad", ["cosine:1e-3", "linear:", "linear:-1", "linear:nan", "fast"])
def test_bad_schedules_name_the_hyperparameter(bad):
    with pytest.raises(ConfigError, match="PPO.learning_rate"):
        rb.Config(hyperparameters=(f"PPO.learning_rate={bad}",))


def test_search_summary_picks_the_lowest_iqm_regret():
    def row(cand, seed, regret):
        return {
            "algo": "PPO",
            "candidate": cand,
            "seed": seed,
            "budget": 10,
            "env_steps_per_s": 1.0,
            "score": {"regret_total": regret, "normalised_total": 1 - regret},
        }

    rows = [
        row("default", 0, 0.5),
        row("default", 1, 0.7),
        row("lr3e-4", 0, 0.2),
        row("lr3e-4", 1, 0.9),
        row("linear1e-3", 0, 0.3),
        row("linear1e-3", 1, 0.35),
    ]
    s = rl_search.summarise(rows)
    by = {c["candidate"]: c["iqm_regret"] for c in s["candidates"]}
    assert by == pytest.approx({"default": 0.6, "lr3e-4": 0.55, "linear1e-3": 0.325})
    assert s["winners"]["PPO"] == {
        "candidate": "linear1e-3",
        "hyperparameters": rl_search.CANDIDATES["PPO"]["linear1e-3"],
    }


def test_benchmark_uses_the_committed_search_winners():
    """rl_benchmark.TUNED is what the committed search chose (docs/rl-benchmark/search/search.json)."""
    committed = json.loads((ROOT / "docs/rl-benchmark/search/search.json").read_text())
    for algo, win in committed["winners"].items():
        assert rb.TUNED[algo] == win["hyperparameters"], algo
    cfg = rb.Config()
    assert rb.hyperparameters_of(cfg) == {a: kw for a, kw in rb.TUNED.items() if kw}


def test_search_summary_by_nash_gap_uses_the_fit_gap_relative_to_the_equilibrium_cost():
    def row(cand, seed, regret, gaps):
        return {
            "algo": "PPO",
            "candidate": cand,
            "seed": seed,
            "budget": 10,
            "env_steps_per_s": 1.0,
            "score": {
                "regret_total": regret,
                "normalised_total": 1 - regret,
                "nash_gap": gaps,
                "nash_return_total": -4.0,
            },
        }

    cands = {"PPO": {"a": {}, "b": {"n_epochs": 5}}}
    rows = [
        row("a", 0, 0.1, [0.2, 0.2]),
        row("a", 1, 0.1, [0.4, 0.4]),
        row("b", 0, 0.3, [0.1, 0.0]),
        row("b", 1, 0.3, [0.1, 0.2]),
    ]
    by_regret = rl_search.summarise(rows, cands, "regret")
    by_gap = rl_search.summarise(rows, cands, "nash_gap")
    assert by_regret["winners"]["PPO"]["candidate"] == "a"
    assert by_gap["winners"]["PPO"] == {"candidate": "b", "hyperparameters": {"n_epochs": 5}}
    assert {c["candidate"]: c["iqm_nash_gap"] for c in by_gap["candidates"]} == pytest.approx(
        {"a": 0.15, "b": 0.05}
    )
    with pytest.raises(ConfigError, match="criterion"):
        rl_search.summarise(rows, cands, "return")


def test_stage_two_varies_the_committed_stage_one_winner_one_setting_at_a_time():
    committed = json.loads((ROOT / "docs/rl-benchmark/search/search.json").read_text())
    base = committed["winners"]["PPO"]["hyperparameters"]
    cfg = rl_search.Config(stage=2, algos=("PPO",), seeds=3, out="unused")
    cells = rl_search.cells_of(cfg)
    assert {c["candidate"] for c in cells} == set(rl_search.REFINEMENTS["PPO"])
    assert {c["seed"] for c in cells} == {100, 101, 102}
    for c in cells:
        extra = {k: v for k, v in c["hyperparameters"].items() if base.get(k) != v}
        assert {k: c["hyperparameters"][k] for k in base} == base
        assert len(extra) == (0 if c["candidate"] == "stage1" else 1), c["candidate"]
    with pytest.raises(ConfigError, match="stage"):
        rl_search.Config(stage=3)


@pytest.mark.slow
def test_quick_search_runs_every_candidate_on_its_own_seeds(tmp_path):
    summary = rl_search.main(["--quick", "--out", str(tmp_path), "--no-progress"])
    rows = [r["result"] for r in load_rows(tmp_path / "runs.jsonl").values()]
    assert {r["candidate"] for r in rows} == set(rl_search.CANDIDATES["PPO"])
    assert {r["seed"] for r in rows} == {100, 101}  # never the benchmark's 0..4
    assert set(summary["winners"]) == {"PPO"}
    assert (tmp_path / "search.md").read_text().count("| PPO |") == len(rl_search.CANDIDATES["PPO"])


@pytest.mark.slow
def test_transfer_at_epsilon_zero_reproduces_the_benchmark_scores(tmp_path):
    """At epsilon 0 the world is the nominal env: the saved models, loaded from disk, score exactly
    what the benchmark scored at the end of training (same evaluation seeds); the expert's
    transfer equals its nominal policy; the samples of a perturbed cell are draws x seeds."""
    src = tmp_path / "bench"
    rb.main(["--quick", "--out", str(src), "--no-progress", "--no-references"])
    res = rl_transfer.main(
        ["--quick", "--source", str(src), "--out", str(tmp_path / "tr"), "--no-progress"]
    )
    bench = {
        (r["result"]["algo"] + "-" + r["result"]["sharing"], r["result"]["seed"]): r["result"][
            "score"
        ]
        for r in load_rows(src / "runs.jsonl").values()
    }
    zero = [r for r in res["rows"] if r["epsilon"] == 0.0]
    learned = [r for r in zero if r["seed"] is not None]
    assert len(learned) == len(bench) == 8
    for r in learned:
        assert r["normalised"] == pytest.approx(
            bench[(r["method"], r["seed"])]["normalised_total"], rel=1e-9
        )
        assert r["return"] == pytest.approx(
            bench[(r["method"], r["seed"])]["return_total"], rel=1e-9
        )
    by = {r["method"]: r for r in zero if r["seed"] is None}
    assert by["equilibrium"]["normalised"] == pytest.approx(1.0, abs=1e-12)
    assert by["expert_transfer"]["return"] == pytest.approx(by["expert_fixed"]["return"], rel=1e-9)
    cells = {(a["method"], a["where"]): a for a in res["aggregate"]}
    assert cells[("PPO-shared", 0.1)]["samples"] == 2 * 2  # 2 draws x 2 seeds
    assert cells[("expert_transfer", 0.1)]["samples"] == 2
    lo, hi = cells[("PPO-shared", 0.1)]["normalised_ci95"]
    assert lo <= cells[("PPO-shared", 0.1)]["iqm_normalised"] <= hi
    for name in ("transfer.csv", "transfer.json", "transfer_scores.png"):
        assert (tmp_path / "tr" / name).stat().st_size > 0


def test_transfer_needs_a_benchmark_folder(tmp_path):
    with pytest.raises(ConfigError, match="source"):
        rl_transfer.learned_runs(tmp_path)
