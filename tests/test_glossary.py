"""The glossary defines every term of the list the pages use, each as a heading of its own (an anchor the pages
link to), and every term of the list is used on some page, so that the list stays the pages' vocabulary."""

import re
from pathlib import Path

import markdown

ROOT = Path(__file__).resolve().parents[1]
GLOSSARY = ROOT / "docs" / "explanation" / "glossary.md"
TERMS = ["ITSE", "ISEX", "ISEY", "k0", "qn", "D(t)", "Box", "Face", "Ms", "Mt", "Phase margin", "Gain margin",
         "ERT", "ECDF", "f_best", "Preset", "Scenario", "GA", "SA", "GPS", "Hybrid", "CMA-ES", "Per-joint",
         "Least-squares", "MIGO", "Feedforward", "Computed torque", "Residual", "Action mode", "Observation"]
"""The terms the tutorials, guides and reports use without defining them where they stand."""


def _headings(page: Path = GLOSSARY) -> list[str]:
    html = markdown.markdown(page.read_text().split("---", 2)[2], extensions=["toc"])
    return [re.sub(r"<[^>]+>", "", h) for h in re.findall(r"<h2[^>]*>(.*?)</h2>", html)]


def test_the_glossary_defines_every_listed_term_under_its_own_heading():
    missing = [term for term in TERMS if term not in _headings()]
    assert not missing


def test_every_listed_term_is_used_outside_the_glossary():
    pages = "\n".join(p.read_text() for p in (ROOT / "docs").rglob("*.md") if p != GLOSSARY).lower()
    unused = [term for term in TERMS if term.lower() not in pages]
    assert not unused


def test_the_heading_reader_sees_a_missing_term(tmp_path):
    page = tmp_path / "glossary.md"
    page.write_text("---\nsearch:\n  boost: 4\n---\n\n# Glossary\n\n## ITSE\n\n### Not a term\n\ntext\n")
    assert _headings(page) == ["ITSE"]
