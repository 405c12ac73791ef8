"""Venvs of their own for the tests that need another set of packages than the main env.

Each side venv installs one committed lock of ``requirements/`` (pinned, hash-checked, after the
pinned pip and setuptools of ``requirements/bootstrap.txt``), so an upstream release cannot
change what a test sees.  A venv lives under the system temp folder, named after its lock, and is
rebuilt when the lock (or the interpreter) changes; pytest-xdist workers build it once, under a
file lock.

An *overlay* venv (``overlay="dev"``) sees the main env's packages after its own (a ``.pth``
file) and installs, without dependencies, only the pins of its lock that the main env's lock
does not pin at the same version: the big shared packages (torch, scipy, ...) are not installed
twice, and every package the lock pins differently shadows the main env's copy.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCKS = ROOT / "requirements"


def _run(cmd, timeout=1200, **kw):
    res = subprocess.run(
        [str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw
    )
    if res.returncode != 0:
        raise RuntimeError(
            f"{' '.join(map(str, cmd))}: exit {res.returncode}\n{res.stdout[-2000:]}\n"
            f"{res.stderr[-4000:]}"
        )
    return res.stdout


def _base_python() -> str:
    return getattr(sys, "_base_executable", None) or sys.executable


def lock_blocks(path: Path) -> dict[str, tuple[str, str]]:
    """{normalised name: (pinned version, the pin's lines)} of a pip-compile lock with hashes."""
    blocks: dict[str, tuple[str, str]] = {}
    name = None
    for line in path.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s\\]+)", line)
        if m:
            name = re.sub(r"[-_.]+", "-", m.group(1)).lower()
            blocks[name] = (m.group(2), line + "\n")
        elif name is not None and line.startswith(" ") and not line.strip().startswith("#"):
            version, text = blocks[name]
            blocks[name] = (version, text + line + "\n")
        elif not line.startswith(" "):
            name = None
    return blocks


def side_venv(lock: str, overlay: str | None = None) -> Path:
    """The python of a venv holding ``requirements/<lock>.txt`` (built if needed).

    Args:
        lock: the lock's name, e.g. ``"agilerl"``.
        overlay: the name of the running env's lock (``"dev"``) to build an overlay venv on.
    """
    lock_file = LOCKS / f"{lock}.txt"
    inputs = [LOCKS / "bootstrap.txt", lock_file] + ([LOCKS / f"{overlay}.txt"] if overlay else [])
    digest = hashlib.sha1(sys.version.encode() + sys.prefix.encode())
    for f in inputs:
        digest.update(f.read_bytes())
    root = Path(tempfile.gettempdir()) / f"ilqg_side_{lock}"
    py = root / "bin" / "python"
    stamp = root / f".installed-{digest.hexdigest()[:16]}"
    with open(f"{root}.lock", "w") as guard:
        fcntl.flock(guard, fcntl.LOCK_EX)
        if not stamp.exists():
            shutil.rmtree(root, ignore_errors=True)
            _run([_base_python(), "-m", "venv", root], timeout=300)
            pip = [py, "-m", "pip", "install", "-q", "--require-hashes"]
            _run(pip + ["-r", LOCKS / "bootstrap.txt"])
            if overlay is None:
                _run(pip + ["-r", lock_file])
            else:
                _install_over(py, pip, lock_file, LOCKS / f"{overlay}.txt", root)
            stamp.touch()
    return py


def _install_over(py: Path, pip: list, lock_file: Path, parent_lock: Path, root: Path) -> None:
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
    Path(purelib.strip(), "ilqg_parent_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    parent = lock_blocks(parent_lock)
    own = [
        text
        for name, (version, text) in lock_blocks(lock_file).items()
        if parent.get(name, (None,))[0] != version
    ]
    subset = root / "overlay-requirements.txt"
    subset.write_text("".join(own))
    _run(pip + ["--no-deps", "-r", subset])


def build_wheel(out: Path) -> Path:
    """A wheel of the checkout, built from a copy (so no build/ or egg-info lands in the tree)."""
    src = out / "src"
    src.mkdir(parents=True)
    for name in ("pyproject.toml", "README.md", "LICENSE", "ilqg_envs", "baselines"):
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(p, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index"]
        + ["-q", "-w", out / "dist", src],
        cwd=out,
        env=env,
    )
    return next((out / "dist").glob("ilqg_envs-*.whl"))


def run_in(py: Path, code: str, *, cwd: Path = ROOT, checkout: bool = True, timeout: int = 600):
    """Run ``code`` with the side venv's python; ``checkout`` puts this checkout on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    if checkout:
        env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [str(py), "-c", code], cwd=str(cwd), env=env, capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip
