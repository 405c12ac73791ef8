"""``results/report.md``: one page per reproduction run that links every figure, CSV and data file
a part wrote, inlines only the small summary tables, and gives each part's headline numbers.

What is inlined:

* every figure (``*.png``) as an image;
* a CSV only when it is a small summary table: at most :data:`MAX_TABLE_ROWS` rows and
  :data:`MAX_TABLE_COLUMNS` columns, and not a training log (an SB3 ``progress.csv`` or anything
  under a ``logs/`` folder); every other CSV is linked with its size;
* the headline numbers of the part's result JSON: its ``headline`` entry, else its ``summary``,
  else its ``rows`` (the first :data:`MAX_TABLE_ROWS`), rendered as lists and tables.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from ilqg_envs.core.io import atomic_write_bytes

from .results import git_commit

__all__ = [
    "write_report",
    "part_headlines",
    "headline_markdown",
    "MAX_TABLE_ROWS",
    "MAX_TABLE_COLUMNS",
]

MAX_TABLE_ROWS = 25
MAX_TABLE_COLUMNS = 10
#: the keys of a result JSON that hold its headline numbers, in order of preference
HEADLINE_KEYS = ("headline", "summary", "rows")


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (int, float)):
        return f"{v:.4g}"
    try:
        return f"{float(v):.4g}"
    except (TypeError, ValueError):
        return str(v).replace("|", "\\|")


def _markdown_table(header: list, rows: list[list]) -> str:
    out = ["| " + " | ".join(str(h) for h in header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(out)


def _read_csv(path: Path) -> list[list[str]]:
    """The rows of a CSV (metadata lines starting with '#' skipped)."""
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return list(csv.reader(io.StringIO("\n".join(lines))))


def is_training_log(path: Path) -> bool:
    """An SB3 training log (``progress.csv``, or anything under a ``logs`` folder)."""
    return path.name == "progress.csv" or "logs" in path.parts[:-1]


def _csv_markdown(path: Path) -> str | None:
    """A small summary CSV as a markdown table, else None (too long, too wide, a training log)."""
    if is_training_log(path):
        return None
    rows = _read_csv(path)
    if not rows or len(rows) - 1 > MAX_TABLE_ROWS or len(rows[0]) > MAX_TABLE_COLUMNS:
        return None
    return _markdown_table(rows[0], rows[1:])


def _csv_size(path: Path) -> str:
    rows = _read_csv(path)
    return f"{max(len(rows) - 1, 0)} rows x {len(rows[0]) if rows else 0} columns"


def _scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


def _rows_table(rows: list) -> str | None:
    """A list of flat dicts as a table (scalar columns, first MAX_TABLE_COLUMNS; first MAX_TABLE_ROWS rows)."""
    dicts = [r for r in rows if isinstance(r, dict)]
    if not dicts:
        return None
    cols = []
    for r in dicts:
        cols += [k for k, v in r.items() if _scalar(v) and k not in cols]
    if not cols:
        return None
    shown = cols[:MAX_TABLE_COLUMNS]
    table = _markdown_table(shown, [[r.get(k, "") for k in shown] for r in dicts[:MAX_TABLE_ROWS]])
    notes = []
    if len(dicts) > MAX_TABLE_ROWS:
        notes.append(f"the first {MAX_TABLE_ROWS} of {len(dicts)} rows")
    if len(cols) > MAX_TABLE_COLUMNS:
        notes.append(f"the first {MAX_TABLE_COLUMNS} of {len(cols)} columns")
    return table + (f"\n\n({'; '.join(notes)}; all in the file)" if notes else "")


def headline_markdown(h, prefix: str = "") -> list[str]:
    """Headline numbers as markdown: scalars as a list, {name: {key: scalar}} as a table, lists of rows as tables."""
    if isinstance(h, list):
        table = _rows_table(h)
        if table:
            return ([f"{prefix}:", ""] if prefix else []) + [table, ""]
        return (
            [f"- {prefix}: {', '.join(_fmt(v) for v in h[:MAX_TABLE_COLUMNS])}"] if prefix else []
        )
    if not isinstance(h, dict):
        return [f"- {prefix}: {_fmt(h)}"] if prefix else [f"- {_fmt(h)}"]
    bullets, blocks = [], []
    for k, v in h.items():
        name = f"{prefix} / {k}" if prefix else str(k)
        if _scalar(v):
            bullets.append(f"- {name}: {_fmt(v)}")
        elif (
            isinstance(v, dict)
            and v
            and all(isinstance(x, dict) and all(_scalar(y) for y in x.values()) for x in v.values())
        ):
            table = _rows_table([{"": key, **x} for key, x in v.items()])
            blocks += [f"{name}:", "", table, ""]
        else:
            sub = headline_markdown(v, name)
            (bullets if all(s.startswith("- ") for s in sub) else blocks).extend(sub)
    return bullets + ([""] if bullets else []) + blocks


def _headline(path: Path, keys=HEADLINE_KEYS) -> list[str] | None:
    """The headline numbers of a result JSON as markdown lines (None when it has none)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    for key in keys:
        if data.get(key):
            lines = headline_markdown(data[key])
            return [f"Headline numbers ({path.name}, `{key}`):", ""] + lines if lines else None
    return None


def part_headlines(folder, keys=HEADLINE_KEYS) -> list[str]:
    """The headline numbers of every result JSON of a part's folder (model sidecars skipped), as
    markdown lines; ``keys`` are the JSON entries looked for, in order of preference."""
    folder = Path(folder)
    lines = []
    for js in sorted(folder.rglob("*.json")) if folder.is_dir() else []:
        if "models" not in js.relative_to(folder).parts:
            lines += _headline(js, keys) or []
    return lines


def write_report(root, parts: list[tuple[str, str]]) -> Path:
    """Write ``root/report.md`` for the result folders ``root/<part>`` (part, description)."""
    from ilqg_envs import __version__

    root = Path(root)
    md = [
        "# ilqg-envs results",
        "",
        f"ilqg-envs {__version__}, commit {git_commit() or 'unknown'}.",
        "",
    ]
    for name, what in parts:
        folder = root / name
        md += [f"## {name}: {what}", ""]
        if not folder.is_dir():
            md += ["(no results written)", ""]
            continue
        link = lambda p: (lambda r: f"[{r}]({r})")(p.relative_to(root).as_posix())  # noqa: E731
        jsons = [
            js
            for js in sorted(folder.rglob("*.json"))
            if "models" not in js.relative_to(folder).parts
        ]
        headlines = part_headlines(folder)
        md += headlines + [""]
        if not headlines:
            md += [
                "(no headline numbers: the part wrote no result JSON with a headline, summary or rows)",
                "",
            ]
        for png in sorted(folder.rglob("*.png")):
            rel = png.relative_to(root).as_posix()
            md += [f"![{png.stem}]({rel})", ""]
        csvs = sorted(folder.rglob("*.csv"))
        logs = [c for c in csvs if is_training_log(c)]
        for table in (c for c in csvs if not is_training_log(c)):
            rendered = _csv_markdown(table)
            md += [
                f"Table {link(table)}:"
                if rendered
                else f"- table {link(table)} ({_csv_size(table)})",
                "",
            ]
            if rendered:
                md += [rendered, ""]
        data = jsons + sorted(folder.rglob("*.jsonl"))
        if data:
            md += ["Data: " + ", ".join(link(p) for p in data), ""]
        if logs:
            md += ["Training logs: " + ", ".join(link(p) for p in logs), ""]
    path = root / "report.md"
    atomic_write_bytes(path, "\n".join(md).encode())
    return path
