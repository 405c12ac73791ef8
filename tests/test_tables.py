"""The README's generated region and docs/benchmarks.md equal what baselines.tables makes of the
committed results (so the text and the results cannot drift), and the generator itself."""

import json
import shutil
from pathlib import Path

import pytest

from baselines import tables

ROOT = Path(__file__).resolve().parents[1]


def test_readme_region_and_benchmarks_md_are_generated_from_the_committed_results():
    readme = (ROOT / "README.md").read_text()
    assert readme.count(tables.BEGIN) == 1 and readme.count(tables.END) == 1
    region = readme[readme.index(tables.BEGIN) + len(tables.BEGIN):readme.index(tables.END)]
    assert region.strip() == tables.readme_region(ROOT / "docs" / "results").strip()
    assert (ROOT / "docs" / "benchmarks.md").read_text() == tables.benchmarks_markdown(ROOT / "docs" / "results")


def test_every_committed_reproduction_is_in_the_readme_with_its_command():
    readme = (ROOT / "README.md").read_text()
    for name in ("constrained", "intersection", "robots"):
        rel, _ = tables.SOURCES[name]
        data = json.loads((ROOT / "docs" / "results" / rel).read_text())
        assert data["metadata"]["config"]["quick"] is False  # the committed files are full-size runs
        assert f"Written by `{data['metadata']['command']}`" in readme


def test_check_finds_a_stale_region_and_main_rewrites_it(tmp_path, capsys):
    results = tmp_path / "results"
    (results / "robots").mkdir(parents=True)
    shutil.copy(ROOT / "docs" / "results" / "robots" / "robots.json", results / "robots" / "robots.json")
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{tables.BEGIN}\n| typed | table |\n{tables.END}\nrest\n")
    bench = tmp_path / "benchmarks.md"
    argv = ["--results", str(results), "--readme", str(readme), "--benchmarks", str(bench)]
    assert tables.main(argv + ["--check"]) == 1
    assert tables.main(argv) == 0 and tables.main(argv + ["--check"]) == 0
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("rest\n") and "| typed |" not in text
    assert "| wet floor |" in text  # from the robots file
    # a missing file gives the command that writes it instead of a table
    assert "Not in the committed results yet: `python -m baselines.experiments.reproduce_constrained" in text


def test_replace_region_needs_the_markers():
    from ilqg_envs.errors import FileFormatError

    with pytest.raises(FileFormatError, match="README: expected the markers"):
        tables.replace_region("no markers here", "x")
