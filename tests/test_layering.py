"""The math core imports no RL library (the layering of DESIGN.md), checked in a fresh interpreter."""

import subprocess
import sys


def test_core_imports_no_rl_library():
    code = ("import sys, ilqg_envs, ilqg_envs.core.nash, ilqg_envs.core.gne, ilqg_envs.core.inverse, "
            "ilqg_envs.core.transfer, ilqg_envs.core.estimate, ilqg_envs.scenarios; "
            "bad = [m for m in ('torch', 'stable_baselines3', 'gymnasium', 'pettingzoo', 'highway_env', 'ray') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_envs_register_on_first_use():
    code = ("import ilqg_envs, pettingzoo; env = ilqg_envs.make('ilqg/LinearGaussian-v0'); "
            "assert 'ilqg/UnicycleRobots-v0' in pettingzoo.parallel_registry")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
