"""The ilqg command line: every subcommand runs, user mistakes end in one line with exit code 2
(the cases are in tests/test_bad_inputs.py), `train` leaves nothing behind when it fails,
`evaluate` says what its reference is and why a figure is missing, and `reproduce all --quick`
writes a report that links every figure and table it produced."""

import argparse
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import ilqg_envs as il
from baselines import cli
from baselines.cli import main
from baselines.metrics import episode_seeds, run_episodes
from ilqg_envs.scenarios import paper_linear_game
from ilqg_envs.wrappers.policies import StrategyPolicy, game_view


def _run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_envs_solve_identify(tmp_path, capsys):
    assert main(["envs"]) == 0
    assert "ilqg/UnicycleRobots-v0" in capsys.readouterr().out
    il.save_game(tmp_path / "g.json", paper_linear_game(seed=3))
    assert main(["solve", str(tmp_path / "g.json"), "--out", str(tmp_path / "s.npz")]) == 0
    out = capsys.readouterr().out
    assert "generalized Nash equilibrium" in out and "Nash gap" in out
    s = il.load_strategy(tmp_path / "s.npz")
    assert (
        main(
            [
                "identify",
                str(tmp_path / "g.json"),
                "--strategy",
                str(tmp_path / "s.npz"),
                "--out",
                str(tmp_path / "id.npz"),
            ]
        )
        == 0
    )
    ident_game = il.load_game(tmp_path / "id.npz")
    again = il.solve_gne(ident_game).strategy
    np.testing.assert_allclose(again.K_all, s.K_all, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(again.alpha_all, s.alpha_all, rtol=1e-6, atol=1e-9)


def test_demo_says_what_it_runs_then_runs_every_step_and_writes_its_figures(tmp_path, capsys):
    from baselines.demo import STEPS

    assert main(["demo", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    plan, _, rest = out.partition("\n== 1.")
    assert all(s.title in plan for s in STEPS)  # the plan comes before any work
    for k, s in enumerate(STEPS, 1):
        assert f"== {k}. {s.title}" in out
    for name in ("equilibrium_mean_states", "intersection_episode", "transfer_curve"):
        assert (tmp_path / f"demo_{name}.png").stat().st_size > 1000
    assert "regret vs Nash" in rest and "transfer regret" in rest


def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def test_every_option_has_help_that_shows_its_default():
    parser = cli.build_parser()
    subs = _subparsers(parser)
    assert {
        "demo",
        "solve",
        "identify",
        "reproduce",
        "train",
        "evaluate",
        "bench",
        "tables",
        "envs",
    } <= set(subs)
    for name, sub in subs.items():
        text = sub.format_help()
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"ilqg {name} {action.dest}: no help text"
            if action.option_strings:
                want = (
                    "(required)"
                    if action.required
                    else "(default: none)"
                    if action.default is None
                    else f"(default: {action.default})"
                )
                assert f"{' '.join(action.help.split())} {want}" in " ".join(text.split()), (
                    f"ilqg {name} {action.dest}"
                )


def test_tables_runs_baselines_tables_with_the_remaining_arguments(monkeypatch, capsys):
    calls = []
    monkeypatch.setitem(
        sys.modules,
        "baselines.tables",
        types.SimpleNamespace(main=lambda argv: calls.append(argv) or 0),
    )
    assert main(["tables", "--out", "x.md", "--quick"]) == 0
    assert calls == [["--out", "x.md", "--quick"]]
    monkeypatch.setitem(sys.modules, "baselines.tables", None)  # an installation without the module
    code, _, err = _run(["tables"], capsys)
    assert code == 2 and "no baselines.tables" in err and len(err.strip().splitlines()) == 1


def test_evaluation_episodes_draw_independent_seeds():
    a, b = episode_seeds(0, 100), episode_seeds(5, 100)
    assert len(set(a.tolist())) == 100 and not set(a.tolist()) & set(b.tolist())
    np.testing.assert_array_equal(
        episode_seeds(0, 10), a[:10]
    )  # a prefix does not depend on the count
    env = il.make("ilqg/LinearGaussian-v0", constrained=False)
    pol = StrategyPolicy(game_view(env))
    e0, e5 = run_episodes(env, pol, 20, seed=0), run_episodes(env, pol, 20, seed=5)
    np.testing.assert_array_equal(e0.seeds, a[:20])
    # with seed + e, seeds 0 and 5 shared 15 of 20 episodes; now no initial state repeats
    x0, x5 = e0.states[:, 0], e5.states[:, 0]
    assert np.min(np.linalg.norm(x0[:, None] - x5[None], axis=-1)) > 1e-6
    again = run_episodes(env, pol, 20, seed=0)  # common random numbers for a fixed seed
    np.testing.assert_array_equal(again.returns, e0.returns)


def _numbers(out: str, agent: str) -> list[float]:
    line = next(ln for ln in out.splitlines() if ln.startswith(agent + " "))
    return [float(v) for v in line.split()[1:] if re.fullmatch(r"[-+0-9.e]+", v)]


def test_evaluate_names_its_reference_and_the_reason_for_a_missing_figure(capsys):
    code, out, _ = _run(
        [
            "evaluate",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--env-kwarg",
            "constrained=yes",
            "--episodes",
            "3",
        ],
        capsys,
    )
    assert code == 0
    assert "env options: constrained=True (--env-kwarg)" in out
    assert "generalized Nash equilibrium of the env's constrained game" in out
    assert "ignores the shared constraints" in out and "--env-kwarg constrained=false" in out
    assert (
        "Nash gap (affine fit) n/a: the affine fit needs at least n + 2 = 5 episodes, found 3"
        in out
    )
    # the unconstrained game through repeated --env-kwarg: the reference is the exact Nash return
    code, out, _ = _run(
        [
            "evaluate",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--env-kwarg",
            "constrained=false",
            "--env-kwarg",
            "horizon=10",
            "--episodes",
            "20",
            "--seed",
            "5",
        ],
        capsys,
    )
    assert (
        code == 0
        and "feedback Nash equilibrium of the env's game, exact" in out
        and "n/a" not in out
    )
    game = paper_linear_game(constrained=False, horizon=10)
    J = il.expected_costs(game, il.solve_nash(game).strategy)
    for i in range(3):
        ret, se, nash_ret, gap, nash_gap = _numbers(out, f"agent_{i}")
        assert nash_ret == pytest.approx(-J[i], rel=1e-5)
        assert abs(nash_gap) < 1e-8  # the Nash policy's behaviour fits the Nash strategy exactly
        assert abs(ret - nash_ret) < 4 * se


def test_train_uses_a_progress_bar_without_rich_and_its_model_evaluates(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(
        sys.modules, "rich", None
    )  # SB3's own progress bar needs rich: must not be used
    out = tmp_path / "runs" / "train"
    code, stdout, err = _run(
        [
            "train",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--env-kwarg",
            "constrained=false",
            "--mode",
            "shared",
            "--timesteps",
            "600",
            "--out",
            str(out),
        ],
        capsys,
    )
    assert code == 0, err
    assert "PPO agent_0, agent_1, agent_2: 100%" in err  # the tqdm bar of the shared model
    assert (out / "ppo_shared.zip").is_file() and (out / "ppo_shared.json").is_file()
    assert (out / "logs" / "progress.csv").is_file()
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["train"]  # no temporary folder left
    code, stdout, err = _run(
        [
            "evaluate",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--env-kwarg",
            "constrained=false",
            "--policy",
            str(out / "ppo_shared.zip"),
            "--episodes",
            "5",
        ],
        capsys,
    )
    assert code == 0, err
    assert all(f"agent_{i}" in stdout for i in range(3))


@pytest.mark.parametrize("previous", [False, True])
def test_train_failing_half_way_leaves_nothing_behind(tmp_path, monkeypatch, capsys, previous):
    import baselines.sb3_agents as agents

    def half_then_fail(env_fn, log_dir=None, save_path=None, **kw):
        log_dir.mkdir(parents=True)
        (log_dir / "progress.csv").write_text("time/total_timesteps\n256\n")
        save_path.with_suffix(".zip").write_bytes(b"half")
        raise RuntimeError("killed half-way")

    monkeypatch.setattr(agents, "train_shared", half_then_fail)
    out = (
        tmp_path / "train" if previous else tmp_path / "runs" / "train"
    )  # runs/ made by the command
    if previous:  # an earlier run's files stay as they were
        out.mkdir()
        (out / "ppo_shared.zip").write_bytes(b"earlier run")
    with pytest.raises(RuntimeError, match="killed half-way"):
        main(
            [
                "train",
                "--env",
                "ilqg/LinearGaussian-v0",
                "--mode",
                "shared",
                "--timesteps",
                "10",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
    left = sorted(p.name for p in tmp_path.iterdir())
    if previous:
        assert left == ["train"] and sorted(p.name for p in out.iterdir()) == ["ppo_shared.zip"]
        assert (out / "ppo_shared.zip").read_bytes() == b"earlier run"
    else:
        assert left == []


def test_os_errors_during_work_end_in_one_line(tmp_path, monkeypatch, capsys):
    def no_space(*a, **k):
        raise OSError(28, "No space left on device", str(tmp_path / "s.npz"))

    monkeypatch.setattr(il, "save_strategy", no_space)
    il.save_game(tmp_path / "g.npz", paper_linear_game(seed=1, constrained=False))
    code, _, err = _run(
        ["solve", str(tmp_path / "g.npz"), "--out", str(tmp_path / "s.npz")], capsys
    )
    assert (
        code == 2
        and err.strip() == f"ilqg solve: error: No space left on device: {tmp_path / 's.npz'}"
    )


def test_report_links_everything_inlines_only_summaries_and_has_headlines(tmp_path):
    import json

    from baselines.report import write_report

    a = tmp_path / "a"
    (a / "logs" / "agent_0").mkdir(parents=True)
    (a / "fig.png").write_bytes(b"png")
    (a / "summary.csv").write_text("# meta\nk,v\nx,1.5\n")
    (a / "wide.csv").write_text(
        ",".join(f"c{i}" for i in range(12)) + "\n" + ",".join("1" * 12) + "\n"
    )
    (a / "long.csv").write_text("k\n" + "\n".join(str(i) for i in range(40)) + "\n")
    (a / "logs" / "agent_0" / "progress.csv").write_text(
        "time/total_timesteps,rollout/ep_rew_mean\n256,-3.25\n"
    )
    (a / "a.json").write_text(
        json.dumps({"headline": {"slope": 2.5, "table": {"s1": {"eps": 0.1}}}})
    )
    b = tmp_path / "b"
    b.mkdir()
    (b / "b.json").write_text(json.dumps({"rows": [{"agent": "agent_0", "return_mean": -2.0}]}))
    report = write_report(
        tmp_path, [("a", "part a"), ("b", "part b"), ("c", "not run")]
    ).read_text()
    links = set(re.findall(r"\]\(([^)]+)\)", report))
    assert {
        "a/fig.png",
        "a/summary.csv",
        "a/wide.csv",
        "a/long.csv",
        "a/logs/agent_0/progress.csv",
        "a/a.json",
        "b/b.json",
    } <= links
    assert "| x | 1.5 |" in report  # the small summary inlined
    assert (
        "| c0 |" not in report and "| 39 |" not in report and "-3.25" not in report
    )  # not wide/long/logs
    assert "- slope: 2.5" in report and "| s1 | 0.1 |" in report and "| agent_0 | -2 |" in report
    assert "## c: not run" in report and "(no results written)" in report


def test_errors_end_with_exit_code_2(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "missing.npz")]) == 2
    assert "path: expected an existing file" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# first steps: the defaults of train/evaluate, make-game, the progress bars, --policy lists


def test_train_and_evaluate_default_to_the_rl_benchmarks_env_options(tmp_path, capsys, monkeypatch):
    from baselines.experiments.rl_benchmark import ENV_KWARGS

    assert ENV_KWARGS["LinearGaussian"] == {"constrained": False}
    code, out, _ = _run(["evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "2"], capsys)
    assert code == 0
    assert (
        "env options: constrained=False (the RL benchmark's defaults; override with --env-kwarg)"
        in out
    )
    assert "feedback Nash equilibrium of the env's game, exact" in out  # the unconstrained game
    # train makes the same env (seen by the trainer), and says so before and after training
    import baselines.sb3_agents as agents

    seen = []

    def record(env_fn, **kw):
        seen.append(env_fn().game.is_constrained)
        raise RuntimeError("stop here")

    monkeypatch.setattr(agents, "train_per_agent", record)
    with pytest.raises(RuntimeError, match="stop here"):
        main(["train", "--env", "ilqg/LinearGaussian-v0", "--no-progress", "--out", str(tmp_path)])
    assert seen == [False]
    assert "env options: constrained=False (the RL benchmark's defaults" in capsys.readouterr().out
    # what -v0 means through the Python API is unchanged
    assert il.make("ilqg/LinearGaussian-v0").game.is_constrained


def test_make_game_then_solve_then_identify(tmp_path, capsys):
    game_file = tmp_path / "game.npz"
    code, out, err = _run(
        [
            "make-game",
            "paper_linear",
            "--seed",
            "3",
            "--option",
            "horizon=8",
            "--option",
            "constrained=on",
            "--out",
            str(game_file),
        ],
        capsys,
    )
    assert code == 0, err
    assert f"next: ilqg solve {game_file}" in out
    game = il.load_game(game_file)
    want = paper_linear_game(seed=3, horizon=8, constrained=True)
    assert game.T == 8 and game.is_constrained
    np.testing.assert_array_equal(np.stack(game.costs.Q), np.stack(want.costs.Q))
    code, out, err = _run(["solve", str(game_file), "--out", str(tmp_path / "s.npz")], capsys)
    assert code == 0 and "generalized Nash equilibrium" in out, err
    code, out, err = _run(
        [
            "identify",
            str(game_file),
            "--strategy",
            str(tmp_path / "s.npz"),
            "--out",
            str(tmp_path / "id.npz"),
        ],
        capsys,
    )
    assert code == 0, err
    again = il.solve_gne(il.load_game(tmp_path / "id.npz")).strategy
    s = il.load_strategy(tmp_path / "s.npz")
    np.testing.assert_allclose(again.K_all, s.K_all, rtol=1e-6, atol=1e-9)


def test_make_game_lists_every_scenario_with_its_description_and_options(capsys):
    from ilqg_envs.scenarios import SCENARIOS

    for argv in (["make-game", "--list"], ["make-game"]):
        code, out, _ = _run(argv, capsys)
        assert code == 0
        for name in SCENARIOS:
            line = next(ln for ln in out.splitlines() if ln.strip().startswith(f"{name}:"))
            assert len(line.split(":", 1)[1].strip()) > 20, line  # a description
        assert "options: seed, constrained, horizon, noise" in out


def test_train_shows_one_bar_per_model_and_reports_the_steps_it_trained(tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, err = _run(
        ["train", "--env", "ilqg/LinearGaussian-v0", "--timesteps", "300", "--out", str(out)],
        capsys,
    )
    assert code == 0, err
    # PPO collects rollouts of 256 steps x 4 env copies: 300 steps asked train 1024
    for agent in ("agent_0", "agent_1", "agent_2"):
        assert re.search(rf"PPO {agent}: 100%\|.*\| 1024/1024 .*steps/s", err), err[-2000:]
    assert "20480step" not in err and "step/s" not in err
    assert (
        "1024 steps per model (300 asked, rounded up to whole rollouts of 1024 steps, "
        "as stable-baselines3 trains)" in stdout
    )
    assert "steps trained" in stdout and stdout.count(" 1024\n") == 3  # the table's column


def _sigint_default():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background parent may have set SIG_IGN


def test_ctrl_c_during_train_is_one_line_exit_130_and_leaves_nothing(tmp_path):
    import signal
    import subprocess
    import time

    out = tmp_path / "runs" / "train"
    with open(tmp_path / "stderr.txt", "w") as err_file:  # a file: a full pipe would block
        proc = subprocess.Popen(
            [sys.executable, "-m", "baselines.cli", "train", "--env", "ilqg/LinearGaussian-v0"]
            + ["--timesteps", "10000000", "--no-progress", "--out", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=err_file,
            preexec_fn=_sigint_default,
        )
        try:
            deadline = time.monotonic() + 240
            while not list((tmp_path / "runs").glob(".train.partial-*/logs")):  # training started
                assert proc.poll() is None and time.monotonic() < deadline, "training never started"
                time.sleep(0.1)
            proc.send_signal(signal.SIGINT)
            code = proc.wait(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
    err = (tmp_path / "stderr.txt").read_text()
    assert code == 130
    assert err.splitlines() == ["ilqg train: interrupted (Ctrl-C)"], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stderr.txt"]  # runs/ made and removed


def test_keyboard_interrupt_ends_every_subcommand_in_one_line(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_envs", interrupted)  # the parser is built inside main
    code, _, err = _run(["envs"], capsys)
    assert code == 130 and err == "ilqg envs: interrupted (Ctrl-C)\n"


@pytest.fixture
def unwritable(tmp_path):
    """A folder no file can be created in, whoever runs the tests (root ignores permissions)."""
    import os

    if os.geteuid() == 0:
        if not Path("/proc/self").is_dir():
            pytest.skip("needs /proc when run as root")
        yield Path("/proc")
        return
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o500)
    yield folder
    folder.chmod(0o700)


def test_solve_checks_its_out_before_any_work(unwritable, tmp_path, monkeypatch, capsys):
    il.save_game(tmp_path / "g.npz", paper_linear_game(seed=1))
    monkeypatch.setattr(cli, "_equilibrium", lambda game: pytest.fail("solved before the check"))
    code, _, err = _run(
        ["solve", str(tmp_path / "g.npz"), "--out", str(unwritable / "s.npz")], capsys
    )
    assert code == 2 and f"--out: cannot write '{unwritable / 's.npz'}'" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "part, module", [("robots", "reproduce_robots"), ("intersection", "reproduce_intersection")]
)
def test_experiments_check_their_out_before_any_work(part, module, unwritable, monkeypatch, capsys):
    from ilqg_envs.errors import ConfigError

    mod = cli._script(module)
    monkeypatch.setattr(mod, "run", lambda cfg: pytest.fail("ran before the check"))
    with pytest.raises(ConfigError, match="--out: cannot write"):
        mod.main(["--quick", "--out", str(unwritable / part)])  # the experiment itself checks
    code, _, err = _run(["reproduce", part, "--quick", "--out", str(unwritable / "r")], capsys)
    assert code == 2 and "--out: cannot write" in err and len(err.strip().splitlines()) == 1


def test_train_errors_name_out_never_the_temporary_folder(tmp_path, monkeypatch, capsys):
    import errno
    import tempfile

    import baselines.sb3_agents as agents

    out = tmp_path / "runs" / "x"

    def full_disk(prefix, dir):
        raise OSError(errno.ENOSPC, "No space left on device", str(Path(dir) / f"{prefix}2waewb7e"))

    monkeypatch.setattr(tempfile, "mkdtemp", full_disk)
    argv = ["train", "--env", "ilqg/LinearGaussian-v0", "--no-progress", "--out", str(out)]
    code, _, err = _run(argv, capsys)
    assert code == 2 and err == f"ilqg train: error: No space left on device: {out}\n"
    monkeypatch.undo()

    def full_disk_while_logging(env_fn, log_dir=None, **kw):
        raise OSError(errno.ENOSPC, "No space left on device", str(log_dir / "agent_0" / "p.csv"))

    monkeypatch.setattr(agents, "train_per_agent", full_disk_while_logging)
    code, _, err = _run(argv, capsys)
    assert code == 2 and err == (
        f"ilqg train: error: No space left on device: {out / 'logs' / 'agent_0' / 'p.csv'}\n"
    )
    assert ".partial-" not in err and not (tmp_path / "runs").exists()


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Tiny per-agent and shared models of ilqg/LinearGaussian-v0 (untrained quality)."""
    root = tmp_path_factory.mktemp("models")
    for mode in ("per-agent", "shared"):
        argv = ["train", "--env", "ilqg/LinearGaussian-v0", "--mode", mode, "--timesteps", "64"]
        assert main(argv + ["--no-progress", "--out", str(root)]) == 0
    return root


def test_evaluate_rejects_policy_lists_that_do_not_fit(models, tmp_path, capsys):
    import json
    import shutil

    per = [str(models / f"ppo_agent_{i}.zip") for i in range(3)]
    shared = str(models / "ppo_shared.zip")
    stranger = tmp_path / "ppo_agent_7.zip"  # a model of an env with more agents
    shutil.copy(models / "ppo_agent_0.zip", stranger)
    side = json.loads((models / "ppo_agent_0.json").read_text())
    stranger.with_suffix(".json").write_text(json.dumps({**side, "agents": ["agent_7"]}))
    cases = {
        "four models for three agents": (
            ["--policy", ",".join(per + [shared])],
            "agent_0 is controlled by both",
        ),
        "one model twice": (["--policy", f"{per[1]},{per[1]}"], "agent_1 is controlled by both"),
        "an unknown agent": (
            ["--policy", str(stranger)],
            "controls ['agent_7'], which the env does not have",
        ),
        "a model of another env": (
            ["--env", "ilqg/RandomLQGame-v0", "--policy", per[0]],
            "was trained for agent_0 with 4 observations and 1 actions, the env's agent_0 has 5 "
            "and 2 (a model of another env?)",
        ),
    }
    for name, (extra, match) in cases.items():
        argv = ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "2"] + extra
        code, out, err = _run(argv, capsys)
        assert code == 2 and match in err and len(err.strip().splitlines()) == 1, (name, err)


def test_evaluate_says_which_agents_played_the_nash_strategy(models, capsys):
    argv = ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "2"]
    code, out, err = _run(argv + ["--policy", str(models / "ppo_agent_1.zip")], capsys)
    assert code == 0, err
    assert re.search(r"^agent_1 .* ppo_agent_1\.zip$", out, re.M)
    assert re.search(r"^agent_0 .* Nash strategy \(no model\)$", out, re.M)
    assert "no model given for agent_0, agent_2: played the Nash strategy of the game" in out
    code, out, err = _run(
        argv + ["--policy", ",".join(str(models / f"ppo_agent_{i}.zip") for i in range(3))], capsys
    )
    assert code == 0 and "no model given" not in out, err
