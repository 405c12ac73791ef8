"""The bad-input suite: every public entry point, fed wrong shapes, non-finite values, indefinite
matrices, empty or huge horizons and bad files, raises a typed ilqg-envs error with a clear message
(or, for an unexplainable observation, returns a result whose status says so) and writes nothing
partial.  The README counts the cases of this file."""

import json
import subprocess
import sys

import numpy as np
import pytest

import ilqg_envs as il
from ilqg_envs import errors as E
from ilqg_envs.envs.batched import BatchedLQGameEnv
from ilqg_envs.envs.lq_env import LQGameParallelEnv
from ilqg_envs.scenarios import intersection_scenario, paper_linear_game, random_game, unicycle_game

G = paper_linear_game()
GU = paper_linear_game(constrained=False)
S = il.solve_nash(GU).strategy
NAN3 = np.array([np.nan, 0.0, 0.0])


def _unstable_game():
    d = il.LinearGaussianDynamics(10 * np.eye(2), [np.array([[1.0], [0.0]])], horizon=400)
    return il.LQGame(d, il.QuadraticCosts([np.eye(2)], None, [np.eye(1)]))


def _infeasible():
    C = np.concatenate([G.constraints.C, -G.constraints.C[:1]])
    return G.replace(constraints=il.SharedConstraints(C, np.concatenate([G.constraints.d, [0.0]])))


CASES = {
    # the game model
    "dynamics A not square": (
        lambda: il.LinearGaussianDynamics(np.ones((2, 3)), [np.ones((2, 1))], horizon=2),
        E.GameDimensionError,
        r"A: expected shape",
    ),
    "dynamics A inf": (
        lambda: il.LinearGaussianDynamics(np.full((2, 2), np.inf), [np.ones((2, 1))], horizon=2),
        E.InvalidGameError,
        r"A: expected finite values",
    ),
    "dynamics W indefinite": (
        lambda: il.LinearGaussianDynamics(
            np.eye(2), [np.ones((2, 1))], W=np.diag([1.0, -1.0]), horizon=2
        ),
        E.InvalidGameError,
        r"W: expected positive semidefinite",
    ),
    "dynamics Sigma0 non-symmetric": (
        lambda: il.LinearGaussianDynamics(
            np.eye(2), [np.ones((2, 1))], Sigma0=np.array([[1.0, 1.0], [0.0, 1.0]]), horizon=2
        ),
        E.InvalidGameError,
        r"Sigma0: expected a symmetric matrix",
    ),
    "dynamics empty horizon": (
        lambda: il.LinearGaussianDynamics(np.zeros((0, 2, 2)), [np.ones((2, 1))]),
        E.GameDimensionError,
        r"A: expected a horizon T >= 1",
    ),
    "dynamics huge horizon": (
        lambda: il.LinearGaussianDynamics(np.eye(2), [np.ones((2, 1))], horizon=10**9),
        E.GameDimensionError,
        r"horizon: expected T \* \(entries per step\) <= 2e\+08",
    ),
    "dynamics horizon not an int": (
        lambda: il.LinearGaussianDynamics(np.eye(2), [np.ones((2, 1))], horizon=2.5),
        E.GameDimensionError,
        r"expected horizon T >= 1, found 2.5",
    ),
    "costs R indefinite": (
        lambda: il.QuadraticCosts([np.eye(2)], None, [-np.eye(1)], horizon=2),
        E.InvalidGameError,
        r"R\[0\]: expected positive definite",
    ),
    "costs Q indefinite": (
        lambda: il.QuadraticCosts([np.diag([1.0, -3.0])], None, [np.eye(1)], horizon=2),
        E.InvalidGameError,
        r"Q\[0\]: expected positive semidefinite",
    ),
    "costs l nan": (
        lambda: il.QuadraticCosts([np.eye(2)], [np.array([np.nan, 0.0])], [np.eye(1)], horizon=2),
        E.InvalidGameError,
        r"l\[0\]: expected finite values",
    ),
    "costs strings": (
        lambda: il.QuadraticCosts([[["a", "b"], ["c", "d"]]], None, [np.eye(1)]),
        E.InvalidGameError,
        r"Q\[0\]: expected an array of real numbers",
    ),
    "game players mismatch": (
        lambda: il.LQGame(GU.dynamics, il.QuadraticCosts([np.eye(3)], None, [np.eye(1)])),
        E.GameDimensionError,
        r"costs: expected 3 players",
    ),
    "constraints wrong n": (
        lambda: GU.replace(constraints=il.SharedConstraints(np.zeros((1, 20, 2)), np.zeros(1))),
        E.GameDimensionError,
        r"constraints.C: expected n = 3 states",
    ),
    "strategy nan": (
        lambda: il.AffineStrategy([np.full((3, 1, 2), np.nan)]),
        E.InvalidGameError,
        r"K\[0\]: expected finite values",
    ),
    "strategy act bad x": (
        lambda: S.act(0, NAN3),
        E.InvalidGameError,
        r"x: expected finite values",
    ),
    # solvers and evaluation
    "solve_nash not a game": (
        lambda: il.solve_nash("game"),
        E.GameDimensionError,
        r"game: expected an LQGame, found str",
    ),
    "solve_nash constrained": (lambda: il.solve_nash(G), E.ConstrainedGameError, r"use solve_gne"),
    "solve_nash overflow": (
        lambda: il.solve_nash(_unstable_game()),
        E.SolverError,
        r"the Riccati recursion overflowed",
    ),
    "solve_nash_batch empty": (
        lambda: il.solve_nash_batch([]),
        E.GameDimensionError,
        r"games: expected at least one game",
    ),
    "solve_gne infeasible": (
        lambda: il.solve_gne(_infeasible()),
        E.InfeasibleConstraintsError,
        r"rows \[0, 40\] cannot hold together",
    ),
    "expected_costs wrong strategy": (
        lambda: il.expected_costs(GU, il.solve_nash(random_game(3, 3, 1, 5)).strategy),
        E.GameDimensionError,
        r"strategy: expected horizon T = 20, found 5",
    ),
    "simulate bad n": (
        lambda: il.simulate(GU, S, -3),
        E.GameDimensionError,
        r"n_rollouts: expected an integer >= 1",
    ),
    "nash_gap not a strategy": (
        lambda: il.nash_gap(GU, "s"),
        E.GameDimensionError,
        r"strategy: expected an AffineStrategy",
    ),
    # identification and estimation
    "identify not a strategy": (
        lambda: il.identify(GU.dynamics, "s"),
        E.GameDimensionError,
        r"strategy: expected an AffineStrategy",
    ),
    "identify wrong horizon": (
        lambda: il.identify(GU.dynamics, il.solve_nash(random_game(3, 3, 1, 5)).strategy),
        E.GameDimensionError,
        r"expected horizon T = 20, found 5",
    ),
    "estimate too few": (
        lambda: il.estimate_strategy(np.zeros((2, 21, 3)), [np.zeros((2, 20, 1))] * 3),
        E.InsufficientDataError,
        r"expected at least n \+ 1 = 4",
    ),
    "estimate nan": (
        lambda: il.estimate_strategy(np.full((9, 21, 3), np.nan), [np.zeros((9, 20, 1))] * 3),
        E.InvalidGameError,
        r"states: expected finite values",
    ),
    # transfer
    "perturb negative epsilon": (
        lambda: il.perturb_dynamics(GU.dynamics, -1.0),
        E.ConfigError,
        r"epsilon: expected a finite real number >= 0, found -1",
    ),
    "perturb nan epsilon": (
        lambda: il.perturb_costs(GU.costs, np.nan),
        E.ConfigError,
        r"epsilon: expected a finite real number >= 0, found nan",
    ),
    "perturb unknown kind": (
        lambda: il.perturb_dynamics(GU.dynamics, 0.1, kind="laplace"),
        E.ConfigError,
        r"kind: expected one of",
    ),
    "cost perturbation constrained": (
        lambda: il.cost_value_perturbation(G, G.costs, G.dynamics),
        E.ConstrainedGameError,
        r"for unconstrained games",
    ),
    # scenarios
    "random_game no players": (
        lambda: random_game(0, 3, 1, 5),
        E.GameDimensionError,
        r"n_players: expected an integer >= 1, found 0",
    ),
    "unicycle unknown surface": (
        lambda: unicycle_game("ice"),
        E.ConfigError,
        r"surface: expected one of \['lab_floor', 'paper', 'fabric', 'wet_floor'\]",
    ),
    "intersection bad horizon": (
        lambda: intersection_scenario(horizon=-1),
        E.ConfigError,
        r"horizon: expected an integer >= 1, found -1",
    ),
    # envs
    "make unknown id": (lambda: il.make("ilqg/Nope-v0"), E.ConfigError, r"env_id: expected one of"),
    "env bad observation": (
        lambda: LQGameParallelEnv(GU, observation="pixels"),
        E.ConfigError,
        r"observation",
    ),
    "batched zero copies": (
        lambda: BatchedLQGameEnv(GU, 0),
        E.ConfigError,
        r"num_envs: expected an integer >= 1, found 0",
    ),
    "batched missing agent": (
        lambda: BatchedLQGameEnv(GU, 4).step([np.zeros((4, 1))] * 2),
        E.InvalidActionError,
        r"actions: expected 3 arrays",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_raises_typed_error(name):
    fn, err, match = CASES[name]
    assert issubclass(err, E.IlqgError)
    with pytest.raises(err, match=match):
        fn()


ENV_IDS = ["ilqg/LinearGaussian-v0", "ilqg/UnicycleRobots-v0", "ilqg/IntersectionNonlinear-v0"]
BAD_ACTIONS = {
    "nan": lambda env, a: {**a, env.agents[0]: np.full_like(a[env.agents[0]], np.nan)},
    "wrong shape": lambda env, a: {**a, env.agents[0]: np.zeros(7, dtype=np.float32)},
    "missing agent": lambda env, a: {k: v for k, v in a.items() if k != env.agents[0]},
    "unknown agent": lambda env, a: {**a, "agent_99": a[env.agents[0]]},
}


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("kind", sorted(BAD_ACTIONS))
def test_env_rejects_bad_action_and_stays_usable(env_id, kind):
    env = il.make(env_id)
    env.reset(seed=0)
    good = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
    before = np.array(env.state(), copy=True)
    with pytest.raises(E.InvalidActionError):
        env.step(BAD_ACTIONS[kind](env, good))
    assert np.array_equal(env.state(), before)
    env.step(good)  # still usable


def _cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "baselines.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "path: expected an existing file"),
        ("{not json", "could not be read as an ilqg-envs file"),
        (
            json.dumps(
                {"format": "ilqg-envs/strategy", "version": 1, "n_players": 1, "arrays": {}}
            ),
            "expected format 'ilqg-envs/game'",
        ),
    ],
)
def test_cli_solve_rejects_bad_files_cleanly(tmp_path, content, match):
    path = tmp_path / "game.json"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "strategy.npz"
    r = _cli("solve", str(path), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()  # nothing written on failure


# the `ilqg` command: every user mistake ends in one line on stderr and exit code 2, before any
# work, and the command writes nothing.  Each case: argv (with {tmp} for a fresh folder holding
# `afile` (a file), `text.npz` (text), `folder/`, `game.npz` and a neighbouring `game.json`), the
# message expected, and the path that must not exist afterwards (or None).
CLI_CASES = {
    "demo negative seed": (
        ["demo", "--seed", "-1", "--out", "{tmp}/o"],
        "argument --seed: expected an integer from 0 to 2**31 - 1, found '-1'",
        "o",
    ),
    "train negative seed": (
        ["train", "--env", "ilqg/LinearGaussian-v0", "--seed", "-2", "--out", "{tmp}/o"],
        "argument --seed: expected an integer from 0 to 2**31 - 1, found '-2'",
        "o",
    ),
    "evaluate negative seed": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--seed", "-3"],
        "argument --seed: expected an integer from 0 to 2**31 - 1, found '-3'",
        None,
    ),
    "train seed too large for numpy": (
        ["train", "--env", "ilqg/LinearGaussian-v0", "--seed", "99999999999999999999999"],
        "argument --seed: expected an integer from 0 to 2**31 - 1, found '99999999999999999999999'",
        None,
    ),
    "evaluate seed too large": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--seed", str(2**31)],
        f"argument --seed: expected an integer from 0 to 2**31 - 1, found '{2**31}'",
        None,
    ),
    "demo seed too large": (
        ["demo", "--seed", str(2**32), "--out", "{tmp}/o"],
        "argument --seed: expected an integer from 0 to 2**31 - 1",
        "o",
    ),
    "make-game seed too large": (
        ["make-game", "paper_linear", "--seed", str(2**31), "--out", "{tmp}/g2.npz"],
        "argument --seed: expected an integer from 0 to 2**31 - 1",
        "g2.npz",
    ),
    "make-game unknown scenario": (
        ["make-game", "nope", "--out", "{tmp}/g2.npz"],
        "argument SCENARIO: invalid choice: 'nope'",
        "g2.npz",
    ),
    "make-game unknown option": (
        ["make-game", "paper_linear", "--option", "colour=red", "--out", "{tmp}/g2.npz"],
        "--option: the scenario 'paper_linear' has no option ['colour']; its options: seed, "
        "constrained, horizon, noise",
        "g2.npz",
    ),
    "make-game bool option misspelt": (
        ["make-game", "random", "--option", "constrained=maybe", "--out", "{tmp}/g2.npz"],
        "--option constrained: expected true/false, yes/no, on/off or 1/0 (any case), "
        "found 'maybe'",
        "g2.npz",
    ),
    "make-game seed of a scenario without one": (
        ["make-game", "lane_change", "--seed", "3", "--out", "{tmp}/g2.npz"],
        "--seed: the scenario 'lane_change' draws nothing at random (it has no seed)",
        "g2.npz",
    ),
    "make-game out is a folder": (
        ["make-game", "paper_linear", "--out", "{tmp}/folder"],
        "--out: expected a file name ending in .npz or .json, found a folder",
        None,
    ),
    "train bool option misspelt": (
        [
            "train",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--env-kwarg",
            "constrained=maybe",
            "--out",
            "{tmp}/o",
        ],
        "--env-kwarg constrained: expected true/false, yes/no, on/off or 1/0 (any case), "
        "found 'maybe'",
        "o",
    ),
    "evaluate nan noise names the option": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--env-kwarg", "noise=nan"],
        "--env-kwarg: ilqg/LinearGaussian-v0: noise: expected a finite number >= 0, found nan",
        None,
    ),
    "evaluate text noise names the option": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--env-kwarg", "noise=loud"],
        "noise: expected a finite number >= 0, found 'loud'",
        None,
    ),
    "demo out is a file": (
        ["demo", "--out", "{tmp}/afile"],
        "--out: expected a folder, found an existing file",
        None,
    ),
    "demo out under a file": (
        ["demo", "--out", "{tmp}/afile/sub"],
        "is a file, not a folder",
        None,
    ),
    "train out is a file": (
        ["train", "--env", "ilqg/LinearGaussian-v0", "--out", "{tmp}/afile"],
        "--out: expected a folder, found an existing file",
        None,
    ),
    "train out under a file": (
        ["train", "--env", "ilqg/LinearGaussian-v0", "--out", "{tmp}/afile/x/y"],
        "is a file, not a folder",
        None,
    ),
    "reproduce out is a file": (
        ["reproduce", "robots", "--quick", "--out", "{tmp}/afile"],
        "--out: expected a folder, found an existing file",
        None,
    ),
    "reproduce quick and full": (
        ["reproduce", "robots", "--quick", "--full", "--out", "{tmp}/o"],
        "argument --full: not allowed with argument --quick",
        "o",
    ),
    "solve out is a folder": (
        ["solve", "{tmp}/game.npz", "--out", "{tmp}/folder"],
        "--out: expected a file name ending in .npz or .json, found a folder",
        None,
    ),
    "solve out under a file": (
        ["solve", "{tmp}/game.npz", "--out", "{tmp}/afile/s.npz"],
        "is a file, not a folder",
        None,
    ),
    "identify out bad suffix": (
        ["identify", "{tmp}/game.npz", "--out", "{tmp}/id.txt"],
        "--out: expected a file name ending in .npz or .json, found 'id.txt'",
        "id.txt",
    ),
    "solve a folder": (
        ["solve", "{tmp}/folder"],
        "path: expected a .npz or .json file, found a folder",
        None,
    ),
    "solve a text file named .npz": (
        ["solve", "{tmp}/text.npz"],
        "not an .npz archive (another kind of file",
        None,
    ),
    "train unknown env": (
        ["train", "--env", "ilqg/Nope-v0", "--out", "{tmp}/o"],
        "env_id: expected one of",
        "o",
    ),
    "train zero timesteps": (
        ["train", "--env", "ilqg/LinearGaussian-v0", "--timesteps", "0", "--out", "{tmp}/o"],
        "argument --timesteps: expected an integer >= 1, found 0",
        "o",
    ),
    "train unknown env option": (
        [
            "train",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--env-kwarg",
            "colour=red",
            "--out",
            "{tmp}/o",
        ],
        "--env-kwarg: ilqg/LinearGaussian-v0 does not accept ['colour']",
        "o",
    ),
    "evaluate env option not KEY=VALUE": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--env-kwarg", "constrained"],
        "expected KEY=VALUE",
        None,
    ),
    "evaluate unknown policy": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--policy", "foo"],
        "--policy: expected nash, expert, or comma-separated MODEL.zip files",
        None,
    ),
    "evaluate policy is a game file": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--policy", "{tmp}/game.npz"],
        "(not a .zip model)",
        None,
    ),
    "evaluate missing model": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--policy", "{tmp}/m.zip"],
        "found no model file",
        None,
    ),
    "evaluate one episode": (
        ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "1"],
        "argument --episodes: expected an integer >= 2 (a standard error needs two episodes), found 1",
        None,
    ),
}


@pytest.mark.parametrize("name", sorted(CLI_CASES))
def test_cli_user_mistake_is_one_line_and_exit_2(name, tmp_path, capsys, monkeypatch):
    from baselines.cli import main

    argv, match, absent = CLI_CASES[name]
    (tmp_path / "afile").write_text("a file")
    (tmp_path / "text.npz").write_text("not a zip")
    (tmp_path / "folder").mkdir()
    il.save_game(tmp_path / "game.npz", GU)
    (tmp_path / "game.json").write_text(
        '{"algo": "PPO", "agents": [], "action_maps": []}'
    )  # must not be opened
    before = sorted(p.name for p in tmp_path.rglob("*"))
    try:
        code = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and match in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert (
        sorted(p.name for p in tmp_path.rglob("*")) == before
    )  # nothing written, nothing half-made
    if absent:
        assert not (tmp_path / absent).exists()
