"""The tables that the documentation's pages build from the committed reports (`scripts/docs_tables.py`, run by
markdown-exec at build time) say what the reports say: each number read back against the report's own Markdown."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import docs_tables  # noqa: E402


@pytest.mark.parametrize(("value", "shown"), [(39.0, "39"), (146.6, "146.6"), (999.4, "999.4"), (1003.0, "1,003"),
                                              (33976.4, "33,976"), (float("inf"), "∞")])
def test_an_episode_count_reads_as_episodes(value, shown):
    assert docs_tables.episodes(value) == shown


def _report_ert_rows(report: Path) -> dict[str, list[float]]:
    """method: its ERT on the circle for each ε, from the report's "Runtime to target" table."""
    section = report.read_text().split("## Runtime to target", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) > 7 and cells[0] == "circle":
            rows[cells[1]] = [float("inf") if c == "∞" else float(c) for c in cells[4:8]]
    return rows


def test_the_runtime_table_is_the_paper_reports():
    report = _report_ert_rows(ROOT / "docs" / "results" / "REPORT.md")
    lines = docs_tables.ert_table("paper").splitlines()
    table = {cells[0]: [float("inf") if c == "∞" else float(c.replace(",", "")) for c in cells[1:]]
             for cells in ([c.strip() for c in line.strip("|").split("|")] for line in lines if line.startswith("| "))
             if cells[0] != "method"}
    assert set(table) == set(report) - {"migo"}
    for method, erts in table.items():
        assert erts == pytest.approx(report[method], rel=5e-4), method  # the report prints 4 digits
    reached = docs_tables.reached_within("paper")
    assert set(reached) == {m for m, erts in report.items() if erts[2] < float("inf")}
