"""docs/derivations.md is the reference the core's comments lean on: every section a comment cites
by name exists, and the document stands on its own (no pointer outside the repository, no LaTeX
labels instead of printed equation numbers)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "derivations.md"


def _headings():
    return [line[3:].strip() for line in DOC.read_text().splitlines() if line.startswith("## ")]


def cited_sections(text: str):
    """Section names quoted (capitalised, in double quotes) right after a docs/derivations.md mention."""
    out = []
    for m in re.finditer(r"docs/derivations\.md", text):
        window = re.sub(
            r"\s*\n\s*#?\s*|\s+", " ", text[m.end() : m.end() + 300]
        )  # comment lines joined
        for q in re.findall(r'"([A-Z][^"]*)"', window.split("docs/derivations.md")[0]):
            out.append(q)
    return out


def test_every_cited_section_exists():
    heads = _headings()
    missing, n_cited = [], 0
    for path in sorted((ROOT / "ilqg_envs").rglob("*.py")):
        for name in cited_sections(path.read_text()):
            n_cited += 1
            if not any(h.startswith(name) for h in heads):
                missing.append(f"{path.relative_to(ROOT)}: {name!r}")
    assert n_cited >= 10, n_cited  # the core's comments do point here
    assert not missing, "\n".join(missing) + f"\nheadings: {heads}"


def test_the_checker_sees_a_missing_section():
    text = 'see docs/derivations.md, "The coupled Riccati recursion" and "No such section".'
    assert cited_sections(text) == ["The coupled Riccati recursion", "No such section"]
    assert not any(h.startswith("No such section") for h in _headings())


def test_the_document_stands_on_its_own():
    text = DOC.read_text()
    for needle in (
        "/work/",
        "shared/",
        "PAPER_NOTES",
        "DESIGN.md",
        "SCENARIOS.md",
        "\\label",
        "eq:",
    ):
        assert needle not in text, needle
    # cited by printed numbers
    assert re.search(r"eq\. \(\d+\)", text) and "(17)" in text and "(12)" in text


LABEL_CITATION = re.compile(r"\b[Ee]qs?\.(?:\s+\(?|\()(?=[A-Za-z])([A-Za-z][\w:-]*)")


def test_the_core_cites_printed_equation_numbers_not_latex_labels():
    bad = []
    for path in sorted((ROOT / "ilqg_envs" / "core").rglob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for m in LABEL_CITATION.finditer(line):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {m.group(0)}")
    assert not bad, "\n".join(bad)
    assert LABEL_CITATION.search("as eq. (uniformNormB) says") and LABEL_CITATION.search(
        "eq. LCPdual"
    )
    assert not LABEL_CITATION.search("eq. (14) and eqs. (11) and (12)")
