"""``results/report.md``: one page that links every figure and table a reproduction wrote."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ilqg_envs.core.io import atomic_write_bytes
from .results import git_commit

MAX_TABLE_ROWS = 25
MAX_TABLE_COLUMNS = 10


def _csv_markdown(path: Path) -> str | None:
    """A small CSV (metadata lines starting with '#' skipped) as a markdown table, else None."""
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    if not rows or len(rows) - 1 > MAX_TABLE_ROWS:
        return None
    note = ""
    if len(rows[0]) > MAX_TABLE_COLUMNS:
        note = f"\n\n(the first {MAX_TABLE_COLUMNS} of {len(rows[0])} columns; all in the file)"
        rows = [r[:MAX_TABLE_COLUMNS] for r in rows]

    def fmt(v: str) -> str:
        try:
            f = float(v)
        except ValueError:
            return v
        return f"{f:.4g}"

    out = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows[1:]]
    return "\n".join(out) + note


def _headline(path: Path) -> str | None:
    """The ``headline`` entry of a result JSON, as indented JSON (None when absent)."""
    import json

    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    h = data.get("headline") if isinstance(data, dict) else None
    return json.dumps(h, indent=1, default=str)[:4000] if h else None


def write_report(root, parts: list[tuple[str, str]]) -> Path:
    """Write ``root/report.md`` for the result folders ``root/<part>`` (part, description)."""
    from ilqg_envs import __version__

    root = Path(root)
    md = [f"# ilqg-envs results", "", f"ilqg-envs {__version__}, commit {git_commit() or 'unknown'}.", ""]
    for name, what in parts:
        folder = root / name
        md += [f"## {name}: {what}", ""]
        if not folder.is_dir():
            md += ["(no results written)", ""]
            continue
        for png in sorted(folder.rglob("*.png")):
            rel = png.relative_to(root)
            md += [f"![{png.stem}]({rel.as_posix()})", ""]
        for table in sorted(folder.rglob("*.csv")):
            rel = table.relative_to(root)
            md += [f"Table [{rel.as_posix()}]({rel.as_posix()}):", ""]
            rendered = _csv_markdown(table)
            md += ([rendered, ""] if rendered else ["(large table: see the file)", ""])
        for js in sorted(folder.rglob("*.json")):
            rel = js.relative_to(root)
            md += [f"- data: [{rel.as_posix()}]({rel.as_posix()})"]
            headline = _headline(js)
            if headline:
                md += ["", "Headline numbers:", "", "```", headline, "```"]
        md += [""]
    path = root / "report.md"
    atomic_write_bytes(path, "\n".join(md).encode())
    return path
