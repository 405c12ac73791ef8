"""Every ```python block of README.md runs as written, alone, in a fresh process and an empty
folder, and prints something short (what its comments promise, not kilobytes of arrays)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", README.read_text(), flags=re.S | re.M)
#: a block's output longer than this is a dump, not something a reader would look at
MAX_OUTPUT_CHARS = 2000


def _name(code: str) -> str:
    first = next(
        (ln for ln in code.splitlines() if ln.strip() and not ln.startswith(("import", "from"))), ""
    )
    return re.sub(r"\W+", "_", first)[:40]


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 5


@pytest.mark.parametrize("code", BLOCKS, ids=[f"{k}-{_name(c)}" for k, c in enumerate(BLOCKS)])
def test_readme_block_runs_alone(code, tmp_path):
    env = dict(
        os.environ,
        OMP_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        MPLBACKEND="Agg",
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, f"exit {r.returncode}\n{code}\n{r.stderr[-3000:]}"
    prints = len(re.findall(r"^\s*print\(", code, flags=re.M))
    assert len(r.stdout.strip().splitlines()) >= prints, r.stdout  # every print printed
    assert len(r.stdout) <= MAX_OUTPUT_CHARS, f"{len(r.stdout)} characters:\n{r.stdout[:500]}"
