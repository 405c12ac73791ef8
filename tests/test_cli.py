"""The ilqg command line: every subcommand runs, user mistakes end in one line with exit code 2
(the cases are in tests/test_bad_inputs.py), `train` leaves nothing behind when it fails,
`evaluate` says what its reference is and why a figure is missing, and `reproduce all --quick`
writes a report that links every figure and table it produced."""

import argparse
import re
import sys
import types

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
    code, out, _ = _run(["evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "3"], capsys)
    assert code == 0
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
    assert "step" in err  # the tqdm bar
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
