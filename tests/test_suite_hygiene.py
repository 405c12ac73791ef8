"""The suite's own guard rails: a run that writes into the source tree fails."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _git(*args, cwd):
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def _mini_checkout(tmp_path: Path, test_body: str) -> Path:
    """A git checkout with this suite's conftest and one test file."""
    repo = tmp_path / "repo"
    (repo / "tests").mkdir(parents=True)
    shutil.copy2(ROOT / "tests" / "conftest.py", repo / "tests" / "conftest.py")
    (repo / "tests" / "test_probe.py").write_text(test_body)
    (repo / "tracked.txt").write_text("v1\n")
    _git("init", "-q", cwd=repo)
    _git("add", "-A", cwd=repo)
    _git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init", cwd=repo)
    return repo


def _pytest(repo: Path):
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_test_that_writes_into_the_tree_fails_the_run(tmp_path):
    body = (
        "from pathlib import Path\n\n\ndef test_writes():\n"
        "    (Path(__file__).parents[1] / 'stray.txt').write_text('x')\n"
    )
    res = _pytest(_mini_checkout(tmp_path, body))
    assert res.returncode == 1, res.stdout + res.stderr
    assert "changed the source tree" in res.stdout and "stray.txt" in res.stdout


def test_editing_an_already_modified_file_is_caught(tmp_path):
    body = (
        "from pathlib import Path\n\n\ndef test_edits():\n"
        "    (Path(__file__).parents[1] / 'tracked.txt').write_text('v3\\n')\n"
    )
    repo = _mini_checkout(tmp_path, body)
    (repo / "tracked.txt").write_text("v2\n")  # dirty before the run, as a developer's tree is
    res = _pytest(repo)
    assert res.returncode == 1 and "tracked.txt" in res.stdout, res.stdout + res.stderr


def test_a_clean_run_passes(tmp_path):
    body = "def test_ok(tmp_path):\n    (tmp_path / 'fine.txt').write_text('x')\n"
    res = _pytest(_mini_checkout(tmp_path, body))
    assert res.returncode == 0, res.stdout + res.stderr
