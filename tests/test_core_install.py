"""``pip install ilqg-envs`` without extras: the math, the envs and the IRL benchmark work, no torch.

The wheel built from this checkout is installed without dependencies into a venv holding only the
core lock (``requirements/core.txt``: numpy, scipy, cvxpy and its solvers, threadpoolctl,
gymnasium, pettingzoo) and run from an empty folder, so neither the checkout nor the main env's
packages can help it.  Features that need an extra end in one error that names the extra.
"""

from __future__ import annotations

import json
import subprocess
import textwrap

import pytest
from side_venvs import build_wheel, run_in, side_venv

pytestmark = [pytest.mark.clients, pytest.mark.xdist_group("core_install")]


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    base = tmp_path_factory.mktemp("core_install")
    wheel = build_wheel(base)
    py = side_venv("core")
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    work = base / "work"
    work.mkdir()
    return py, work


def _run(core, code: str):
    py, work = core
    res = run_in(py, textwrap.dedent(code), cwd=work, checkout=False)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    return res.stdout


def test_no_optional_package_is_installed(core):
    out = _run(
        core,
        """
        import importlib.util, json
        names = ["torch", "stable_baselines3", "highway_env", "matplotlib", "tqdm", "ray"]
        print(json.dumps({n: importlib.util.find_spec(n) is not None for n in names}))
        """,
    )
    assert not any(json.loads(out).values()), out


def test_solvers_envs_batched_policies_and_irl_run_on_the_core(core):
    out = _run(
        core,
        """
        import sys
        import numpy as np
        import ilqg_envs as il
        from ilqg_envs.envs.registry import ENV_SPECS
        from ilqg_envs.irl import make_dataset, METHODS, score
        from ilqg_envs.scenarios import paper_linear_game
        from ilqg_envs.wrappers import SingleAgentEnv, StrategyPolicy
        assert "site-packages" in il.__file__, il.__file__  # the wheel, not a checkout

        game = paper_linear_game(seed=0, constrained=False)
        nash = il.solve_nash(game)
        assert max(abs(il.nash_gap(game, nash.strategy))) < 1e-9
        ident = il.identify(game.dynamics, nash.strategy)
        assert ident.success and il.reproduction_errors(ident, nash.strategy)["policy"] < 1e-9
        cgame = paper_linear_game(seed=0, constrained=True)
        gne = il.solve_gne(cgame)
        assert gne.feasibility_residual < 1e-9

        for env_id in ENV_SPECS:
            if "Highway" in env_id:
                continue
            env = il.make(env_id)
            obs, info = env.reset(seed=0)
            policy = StrategyPolicy(env)
            while env.agents:
                obs, rew, term, trunc, info = env.step(policy.act(obs))
            env.close()
        single = SingleAgentEnv(il.make("ilqg/LinearGaussian-v0"), "agent_0")
        single.reset(seed=0)
        single.step(single.action_space.sample())

        batched = il.make_batched("ilqg/IntersectionNonlinear-v0", 4, seed=0)
        batched.reset()
        batched.step([np.zeros((4, m)) for m in batched.game.input_dims])

        ds = make_dataset("paper_linear_game", "full_state", 20, seed=0)
        sc = score(ds, METHODS["algorithm1"](ds))
        assert sc.policy_deviation < 1e-6, sc.policy_deviation
        heavy = {"torch", "stable_baselines3", "highway_env", "matplotlib"} & set(sys.modules)
        assert not heavy, heavy
        print("ok")
        """,
    )
    assert "ok" in out


def test_features_of_an_extra_name_the_extra(core):
    out = _run(
        core,
        """
        import ilqg_envs as il
        from ilqg_envs.errors import MissingExtraError
        found = {}
        try:
            il.make("ilqg/IntersectionHighway-v0")
        except MissingExtraError as exc:
            found["highway"] = (exc.extra, str(exc))
        try:
            from ilqg_envs.wrappers import MultiAgentVecEnv
        except MissingExtraError as exc:
            found["sb3"] = (exc.extra, str(exc))
        env = il.make("ilqg/LinearGaussian-v0", render_mode="rgb_array")
        env.reset(seed=0)
        assert env.render().ndim == 3  # frames are drawn with numpy: no extra needed
        for key, (extra, message) in found.items():
            assert extra == key and f"ilqg-envs[{key}]" in message, (key, extra, message)
        print(sorted(found))
        """,
    )
    assert "['highway', 'sb3']" in out


def test_the_command_says_which_extra_a_subcommand_needs(core):
    py, work = core
    ilqg = py.parent / "ilqg"
    res = subprocess.run(
        [str(ilqg), "train", "--env", "ilqg/LinearGaussian-v0", "--timesteps", "8"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "ilqg-envs[sb3]" in lines[0], res.stderr
    res = subprocess.run([str(ilqg), "envs"], cwd=work, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and "ilqg/LinearGaussian-v0" in res.stdout, res.stderr
