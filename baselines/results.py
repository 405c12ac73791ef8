"""Result files that can be traced and regenerated: every file records the package version, the
git commit (when run from a checkout), the seeds and the full configuration.  Writes are atomic.
"""

from __future__ import annotations

import csv
import io
import json
import platform
import subprocess
import sys
import time
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np

from ilqg_envs.core.io import atomic_write_bytes

__all__ = ["run_metadata", "write_json", "write_csv", "git_commit", "command_line"]


def git_commit() -> str | None:
    """The current git commit of the source tree (``-dirty`` when a tracked file other than the
    committed results under ``docs/results/`` differs from it), or None outside a checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ":(top)",
                ":(top,exclude)docs/results",
            ],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def _plain(obj):
    if is_dataclass(obj) and not isinstance(obj, type):
        return _plain(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


def command_line(argv: list[str] | None = None) -> str:
    """The command that is running, as a user would type it: an experiment module or a scripts/ shim
    started by path becomes ``python -m baselines.experiments.<name> ...``; anything else (e.g. the
    ``ilqg`` command) is the program's base name and its arguments."""
    argv = list(sys.argv if argv is None else argv)
    if not argv:
        return ""
    prog = Path(argv[0])
    if prog.suffix == ".py" and prog.parent.name in ("experiments", "scripts"):
        head = f"python -m baselines.experiments.{prog.stem}"
    else:
        head = prog.name
    return " ".join([head] + argv[1:])


def run_metadata(config, seeds=None, command: str | None = None) -> dict:
    """What a result file must carry to be regenerated: version, commit, seeds, configuration, and
    the command line (:func:`command_line` unless given)."""
    from ilqg_envs import __version__

    return {
        "package": "ilqg-envs",
        "version": __version__,
        "git_commit": git_commit(),
        "command": command if command is not None else command_line(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "created_unix": round(time.time(), 3),
        "seeds": _plain(seeds),
        "config": _plain(config),
    }


def write_json(path, data: dict, metadata: dict | None = None) -> Path:
    """Write ``{"metadata": ..., **data}`` as JSON, atomically."""
    payload = {"metadata": metadata} if metadata is not None else {}
    payload.update(_plain(data))
    atomic_write_bytes(path, json.dumps(payload, indent=2, allow_nan=True).encode())
    return Path(path)


def write_csv(path, rows: list[dict], metadata: dict | None = None) -> Path:
    """Write rows (dicts with the same keys) as CSV, atomically; metadata as leading '# ' lines."""
    buf = io.StringIO()
    if metadata is not None:
        for line in json.dumps(_plain(metadata)).splitlines():
            buf.write(f"# {line}\n")
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            w.writerow(_plain(r))
    atomic_write_bytes(path, buf.getvalue().encode())
    return Path(path)
