"""The installed product: a wheel built from the source tree, installed into a fresh virtualenv,
runs the `ilqg` subcommands from a folder outside any checkout.

To stay fast, the fresh venv gets its dependencies from the test's own environment through a
``.pth`` file naming that environment's site-packages (Python appends the path but does not process
the ``.pth`` files inside it, so the editable install's finder is *not* active), and the wheel is
installed with ``--no-deps``.  The test asserts that ``ilqg_envs`` and ``baselines`` are imported
from the fresh venv, so a module that only exists in the checkout fails here.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.xdist_group(
    "installed"
)  # one wheel and venv per run (make test: --dist loadgroup)

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "ilqg_envs", "baselines")


def _run(cmd, cwd, env, timeout=300):
    r = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("installed")
    src = base / "src"
    src.mkdir()
    for name in SOURCES:  # a copy, so the build leaves no build/ or *.egg-info in the checkout
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(p, src / name)
    env = {
        k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")
    }
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "-w",
            base / "dist",
            src,
        ],
        cwd=base,
        env=env,
    )
    wheel = next((base / "dist").glob("ilqg_envs-*.whl"))
    venv = base / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=base, env=env)
    py = venv / "bin" / "python"
    site = Path(
        _run(
            [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], base, env
        ).strip()
    )
    (site / "_test_environment.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([py, "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel], cwd=base, env=env)
    work = base / "work"  # outside any checkout
    work.mkdir()
    return {
        "wheel": wheel,
        "venv": venv,
        "py": py,
        "ilqg": venv / "bin" / "ilqg",
        "work": work,
        "env": env,
        "src": src,
    }


def test_wheel_ships_every_package_file_the_license_and_spdx_metadata(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    src = installed["src"]
    expected = {
        p.relative_to(src).as_posix()
        for pkg in ("ilqg_envs", "baselines")
        for p in (src / pkg).rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }
    assert (
        expected - names == set()
    )  # every module and data file (e.g. ilqg_envs/data/*) is in the wheel
    assert "baselines/experiments/reproduce_robots.py" in names and "baselines/cli.py" in names
    meta = (
        zipfile.ZipFile(installed["wheel"])
        .read(next(n for n in names if n.endswith("METADATA")))
        .decode()
    )
    assert "License-Expression: MIT" in meta
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)


def test_the_venv_imports_the_installed_packages_not_the_checkout(installed):
    out = _run(
        [
            installed["py"],
            "-c",
            "import ilqg_envs, baselines, baselines.cli; "
            "print(ilqg_envs.__file__); print(baselines.__file__)",
        ],
        installed["work"],
        installed["env"],
    )
    venv = str(installed["venv"].resolve())
    for line in out.split():
        assert str(Path(line).resolve()).startswith(venv), line


def test_every_experiment_module_imports_from_the_wheel(installed):
    code = (
        "import importlib, pkgutil, baselines.experiments as x; "
        "names = [m.name for m in pkgutil.iter_modules(x.__path__)]; "
        "[importlib.import_module('baselines.experiments.' + n) for n in names]; print(len(names))"
    )
    assert int(_run([installed["py"], "-c", code], installed["work"], installed["env"])) >= 10


def test_ilqg_subcommands_run_outside_a_checkout(installed):
    ilqg, work, env = installed["ilqg"], installed["work"], installed["env"]
    assert "ilqg/LinearGaussian-v0" in _run([ilqg, "envs"], work, env)
    assert "regret vs Nash" in _run([ilqg, "demo", "--quick", "--out", "demo"], work, env)
    assert (work / "demo" / "demo_equilibrium_mean_states.png").stat().st_size > 1000
    assert "next: ilqg solve game.npz" in _run(
        [ilqg, "make-game", "paper_linear", "--seed", "1", "--out", "game.npz"], work, env
    )
    assert "generalized Nash equilibrium" in _run(
        [ilqg, "solve", "game.npz", "--out", "s.npz"], work, env
    )
    assert "success" in _run([ilqg, "identify", "game.npz", "--strategy", "s.npz"], work, env)
    evaluate = [ilqg, "evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "6"]
    out = _run(evaluate + ["--env-kwarg", "constrained=yes"], work, env)
    assert "reference: the generalized Nash equilibrium" in out
    out = _run(evaluate, work, env)  # the RL benchmark's options: the unconstrained game
    assert "reference: the feedback Nash equilibrium" in out
    _run(
        [
            ilqg,
            "train",
            "--env",
            "ilqg/LinearGaussian-v0",
            "--mode",
            "shared",
            "--timesteps",
            "300",
            "--no-progress",
            "--out",
            "runs",
        ],
        work,
        env,
    )
    assert (work / "runs" / "ppo_shared.zip").is_file()
    out = _run([ilqg, "reproduce", "robots", "--quick", "--out", "results"], work, env)
    assert (work / "results" / "robots" / "robots.json").is_file()
    assert (
        "Headline numbers" in out and "wet_floor" in out
    )  # Table I printed, like the other parts' headlines
