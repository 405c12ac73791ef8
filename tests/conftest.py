"""Suite-wide settings and the check that no test writes into the source tree.

The check: before the run, the controller records ``git status --porcelain`` of the checkout
together with a hash of every file it lists; after the run it records them again and fails the
session when they differ (a test that writes a file into the tree, or edits one, is caught even
when the tree was already dirty).  Outside a git checkout (an unpacked sdist) it does nothing.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]

# No example database in the tree, and the same examples on every run.
settings.register_profile("ilqg", database=None, derandomize=True)
settings.load_profile("ilqg")


def tree_state(root: Path = ROOT) -> dict[str, str] | None:
    """{path: status and content hash} of what ``git status`` lists (None outside git)."""
    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=all", "-z"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    if out.returncode != 0:
        return None
    state = {}
    for entry in filter(None, out.stdout.split("\0")):
        status, path = entry[:2], entry[3:]
        f = root / path
        digest = hashlib.sha1(f.read_bytes()).hexdigest() if f.is_file() else "-"
        state[path] = f"{status} {digest}"
    return state


def _is_controller(config) -> bool:
    return not hasattr(config, "workerinput")  # pytest-xdist workers carry workerinput


def pytest_sessionstart(session):
    if _is_controller(session.config):
        session.config.stash_tree_before = tree_state()


def pytest_sessionfinish(session, exitstatus):
    before = getattr(session.config, "stash_tree_before", None)
    if before is None or not _is_controller(session.config):
        return
    after = tree_state() or {}
    changed = sorted(p for p in before.keys() | after.keys() if before.get(p) != after.get(p))
    if changed:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        lines = [f"  {p}: {before.get(p, 'absent')} -> {after.get(p, 'absent')}" for p in changed]
        message = "the test run changed the source tree (tests must write under tmp_path):"
        if reporter is not None:
            reporter.write_line(message, red=True)
            for line in lines:
                reporter.write_line(line)
        session.exitstatus = 1
