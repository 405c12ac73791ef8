"""The one configuration mechanism of the experiments (baselines.config): every experiment module's
Config parses its command line the same way, and users' values are kept or refused, never replaced."""

import importlib
from dataclasses import fields

import pytest

from baselines.config import BenchConfig, ConfigBase, ExperimentConfig, build_parser
from ilqg_envs.errors import ConfigError

MODULES = [
    "reproduce_constrained",
    "reproduce_intersection",
    "reproduce_robots",
    "benchmark_reward_recovery",
    "benchmark_transfer",
    "bench_core",
    "bench_inverse",
    "bench_envs",
    "bench_transfer",
    "render_envs",
    "rl_benchmark",
    "irl_benchmark",
    "bench_clients",
    "reproduce_example1",
    "authors_fig5",
]


@pytest.mark.parametrize("name", MODULES)
def test_every_experiment_parses_defaults_quick_and_full_alike(name):
    Config = importlib.import_module(f"baselines.experiments.{name}").Config
    assert issubclass(Config, (ExperimentConfig, BenchConfig))
    assert Config.from_argv([]) == Config() == Config.from_argv(["--full"])
    assert Config.from_argv(["--quick"]) == Config(**Config.QUICK, quick=True)
    help_text = " ".join(build_parser(Config).format_help().split())
    for f in fields(Config):
        if f.metadata.get("cli", True) and f.type not in ("bool",):
            assert (
                f"--{f.name.replace('_', '-')}" in help_text or f.metadata.get("flag") in help_text
            )
    with pytest.raises(SystemExit):
        Config.from_argv(["--quick", "--full"])
    with pytest.raises(ConfigError, match="unknown key"):
        Config.from_kwargs(no_such_option=1)


def test_values_are_checked_and_kept():
    from baselines.experiments.reproduce_intersection import Config

    cfg = Config.from_argv(["--epsilons", "0.1,0.01", "0.05", "--worlds", "", "--seed", "0"])
    assert cfg.epsilons == (0.01, 0.05, 0.1) and cfg.worlds == () and cfg.seed == 0
    assert Config.from_kwargs(jitter=0).jitter == 0.0  # a user's 0 stays 0
    with pytest.raises(ConfigError, match=r"jitter: expected a number >= 0.0, found -1.0"):
        Config.from_kwargs(jitter=-1)
    with pytest.raises(ConfigError, match=r"realisations: expected an int, found '3'"):
        Config.from_kwargs(realisations="3")
    with pytest.raises(ConfigError, match=r"linear_tolerance: expected a number > 1.0, found 1.0"):
        Config.from_kwargs(linear_tolerance=1)
    with pytest.raises(
        ConfigError, match=r"fig4_epsilons: expected a sequence of numbers, found 0.1"
    ):
        Config.from_kwargs(fig4_epsilons=0.1)
    with pytest.raises(ConfigError, match=r"identify_tau: expected a finite number, found nan"):
        Config.from_kwargs(identify_tau=float("nan"))
    assert issubclass(Config, ConfigBase)


def test_bench_clients_writes_a_bench_results_file_the_tables_render(tmp_path):
    pytest.importorskip("torchrl")
    from baselines import tables
    from baselines.experiments import bench_clients

    path = tmp_path / "bench_clients.json"
    env_id = "ilqg/LinearGaussian-v0"
    res = bench_clients.main(
        ["--env", env_id, "--repeats", "1", "--steps", "5", "--num-envs", "8", "--json", str(path)]
    )
    assert set(res) == {
        f"{env_id} bare",
        f"{env_id} TorchRL",
        f"{env_id} TorchRL / bare",
        f"{env_id} TorchRL-native B=8",
        f"{env_id} TorchRL-native / TorchRL",
    }
    assert res[f"{env_id} TorchRL / bare"] == pytest.approx(
        res[f"{env_id} TorchRL"] / res[f"{env_id} bare"]
    )
    import json

    data = json.loads(path.read_text())
    assert {"metadata", "title", "header", "results"} <= set(data) and data["results"] == res
    assert data["metadata"]["config"]["steps"] == 5 and data["metadata"]["config"]["env"] == [
        env_id
    ]
    assert f"| {env_id} TorchRL |" in tables.RENDER["bench_clients"](data)
    assert f"| {env_id} TorchRL-native / TorchRL |" in tables.RENDER["bench_clients"](data)
    with pytest.raises(ConfigError, match="env: expected one of"):
        bench_clients.main(["--env", "ilqg/NoSuchEnv-v0"])


@pytest.mark.parametrize("name", MODULES)
def test_every_experiment_checks_its_outputs_when_parsing(name, tmp_path):
    Config = importlib.import_module(f"baselines.experiments.{name}").Config
    (tmp_path / "afile").write_text("a file")
    if issubclass(Config, ExperimentConfig):
        argv, match = ["--out", str(tmp_path / "afile" / "out")], "--out: cannot create"
    else:
        argv, match = ["--json", str(tmp_path / "folder.json")], "--json: expected a file name"
        (tmp_path / "folder.json").mkdir()
    with pytest.raises(ConfigError, match=match):
        Config.from_argv(["--quick"] + argv)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] + (
        [] if issubclass(Config, ExperimentConfig) else ["folder.json"]
    )
    if issubclass(Config, ExperimentConfig):  # from Python the run writes later: not checked yet
        Config.from_kwargs(out=str(tmp_path / "afile" / "out"))
