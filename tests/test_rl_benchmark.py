"""The RL benchmark's --quick smoke run, its resumption, and its statistics against known values."""

import json

import numpy as np
import pytest

from baselines.experiments import rl_benchmark as rb
from baselines.sweep import load_rows
from ilqg_envs.errors import ConfigError


@pytest.mark.slow
def test_quick_run_writes_scores_curves_and_resumes(tmp_path, capsys):
    assert rb.main(["--quick", "--out", str(tmp_path), "--no-progress"]) == 0
    rows = list(load_rows(tmp_path / "runs.jsonl").values())
    assert len(rows) == 2 * 2 * 2  # PPO, SAC x shared, independent x 2 seeds
    for r in rows:
        res = r["result"]
        s = res["score"]
        assert s["n_episodes"] == 100 and s["exact_references"]
        assert np.isfinite(s["normalised_total"]) and np.isfinite(s["regret_total"])
        assert len(res["curve"]) >= 2 and all(np.isfinite(p[1]) for p in res["curve"])
        for f in res["models"]:  # saved with the normalisation statistics, loadable without unpickling
            side = json.loads(open(f.replace(".zip", ".json")).read())
            assert side["obs_norm"] is not None
    agg = json.loads((tmp_path / "aggregate.json").read_text())
    assert {r["method"] for r in agg["per_env"]} == {"PPO-shared", "PPO-independent", "SAC-shared", "SAC-independent"}
    assert agg["probability_of_improvement"] is not None
    for name in ("curves.png", "profiles.png", "iqm.png", "runs.csv"):
        assert (tmp_path / name).stat().st_size > 0
    out = capsys.readouterr().out
    assert "IQM normalised" in out and "IQM regret" in out
    # resumption: a second run computes nothing (the sweep file has every cell)
    before = (tmp_path / "runs.jsonl").read_bytes()
    from baselines.experiments.rl_benchmark import QUICK, BenchmarkConfig, cells_of
    from baselines.sweep import run_sweep

    cfg = BenchmarkConfig(**dict(QUICK, out=str(tmp_path), progress=False))
    again = run_sweep(lambda c: pytest.fail("recomputed a finished run"), cells_of(cfg), tmp_path / "runs.jsonl",
                      executor="serial", progress=False)
    assert len(again) == 8 and (tmp_path / "runs.jsonl").read_bytes() == before


def test_iqm_and_stratified_bootstrap_against_known_values():
    x = np.arange(1.0, 9.0)  # middle 50%: 3, 4, 5, 6
    assert rb.iqm(x) == 4.5
    assert rb.iqm([0, 0, 1, 1, 1, 1, 100, -100]) == 0.75  # middle four: 0, 1, 1, 1; the tails do not move it
    const = np.full((6, 3), 0.7)
    assert rb.stratified_bootstrap_ci(const, reps=50) == pytest.approx((0.7, 0.7))
    rng = np.random.default_rng(0)
    big = rng.normal(0.0, 1.0, (400, 1))
    lo, hi = rb.stratified_bootstrap_ci(big, reps=400)
    # the IQM of N(0, 1) is 0 and its SE for n = 400 is about 0.055 (width ~ 0.21)
    assert lo < 0 < hi and 0.1 < hi - lo < 0.35
    assert rb._prob_improvement(np.ones((4, 1)), np.zeros((4, 1))) == 1.0
    assert rb._prob_improvement(np.zeros((4, 1)), np.zeros((4, 1))) == 0.5


def test_own_estimators_agree_with_rliable():
    pytest.importorskip("rliable")
    rng = np.random.default_rng(1)
    rows = [dict(env=e, algo=a, sharing="shared", seed=s,
                 score=dict(normalised_total=float(rng.normal(m, 0.2)), regret_total=float(rng.normal(0.1, 0.05))))
            for e in rb.LINEAR_ENVS for a, m in (("PPO", 0.8), ("SAC", 0.5)) for s in range(6)]
    own, lib = rb.aggregate(rows, reps=300, use_rliable=False), rb.aggregate(rows, reps=300, use_rliable=True)
    assert lib["backend"] == "rliable" and own["backend"].startswith("own")
    for a, b in zip(own["per_env"], lib["per_env"]):
        assert a["iqm"] == pytest.approx(b["iqm"], abs=1e-12)  # the same point estimate
        assert a["ci95"][0] == pytest.approx(b["ci95"][0], abs=0.15) and a["ci95"][1] == pytest.approx(b["ci95"][1], abs=0.15)
    assert own["probability_of_improvement"]["x"] == "PPO-shared"
    assert own["probability_of_improvement"]["p"] == pytest.approx(lib["probability_of_improvement"]["p"], abs=1e-12)


def test_bad_config():
    with pytest.raises(ConfigError, match=r"envs: expected names from .*found \['Nowhere'\]"):
        rb.check_config(rb.BenchmarkConfig(envs=("Nowhere",)))
    with pytest.raises(ConfigError, match=r"seeds: expected at least 2 distinct training seeds, found \[0\]"):
        rb.check_config(rb.BenchmarkConfig(seeds=(0,)))
    with pytest.raises(ConfigError, match=r"eval_episodes: expected >= 100, found 20"):
        rb.check_config(rb.BenchmarkConfig(eval_episodes=20))
