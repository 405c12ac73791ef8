"""docs/irl.md's "bring your own method" example runs as written, and is about twenty lines."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "irl.md"


def test_bring_your_own_method_example_runs(capsys):
    text = DOC.read_text()
    block = re.search(r"<!-- byom -->\s*```python\n(.*?)```", text, re.S)
    assert block, "the example block is missing from docs/irl.md"
    code = block.group(1)
    assert len([line for line in code.splitlines() if line.strip()]) <= 22
    exec(compile(code, str(DOC), "exec"), {"__name__": "byom"})
    out = capsys.readouterr().out
    assert "transfer regret: mine" in out and "EPIC per agent" in out
