"""The recorded outputs of the docs and the README are current: each fast one's commands, rerun, print what
the page shows (numbers within the entry's stated tolerance), each file matches its entry, every one is shown
somewhere, and the README's generated regions hold what scripts/refresh_docs_outputs.py would write.

When one fails after a deliberate change: `python scripts/refresh_docs_outputs.py NAME` (or with no name, all).
"""

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("refresh_docs_outputs", ROOT / "scripts" / "refresh_docs_outputs.py")
refresh = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = refresh  # its dataclasses look their module up
_spec.loader.exec_module(refresh)
FAST = [entry for entry in refresh.RECORDED if entry.fast]
NEEDS = {"train-ppo": "stable_baselines3"}
"""Outputs whose commands need an optional extra (the rl extra): skipped without it."""
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


@pytest.mark.parametrize("entry", FAST, ids=[entry.name for entry in FAST])
def test_a_fast_output_is_what_its_commands_print_now(entry, tmp_path):
    if entry.name in NEEDS and importlib.util.find_spec(NEEDS[entry.name]) is None:
        pytest.skip(f"needs {NEEDS[entry.name]} (pip install torch==2.13.0 && pip install -e '.[rl]')")
    recorded = refresh.load(entry.name)
    fresh = refresh.run(entry, tmp_path)
    for step, old, new in zip(entry.steps, recorded["outputs"], fresh, strict=True):
        if not (step.shown and step.output):  # a set-up step's, or an elided, output is not on the page
            continue
        assert refresh.same(entry, old, new) is None, (f"{step.code.splitlines()[0]}: "
                                                       f"{refresh.same(entry, old, new)}; refresh it: "
                                                       f"python scripts/refresh_docs_outputs.py {entry.name}")


@pytest.mark.parametrize("entry", refresh.RECORDED, ids=[entry.name for entry in refresh.RECORDED])
def test_each_recorded_file_is_its_entry_rendered(entry):
    record = refresh.load(entry.name)
    assert record["commands"] == [step.code for step in entry.steps], "the entry's commands changed: refresh it"
    assert (refresh.OUTPUTS / f"{entry.name}.md").read_text() == refresh.fragment(entry, record)
    assert re.fullmatch(r"[0-9a-f]{7,}( with uncommitted changes)?", record["commit"])


def test_every_recorded_output_is_shown_and_every_file_has_an_entry():
    shown = "\n".join(page.read_text() for page in PAGES)
    unshown = [e.name for e in refresh.RECORDED if f"outputs/{e.name}.md" not in shown
               and f"<!-- generated: {e.name} -->" not in shown and not e.name.startswith("example-")]
    assert not unshown
    files = {p.stem for p in refresh.OUTPUTS.glob("*.json")} | {p.stem for p in refresh.OUTPUTS.glob("*.md")}
    assert files == set(refresh.BY_NAME)


def test_the_readmes_generated_regions_are_current():
    text = refresh.README.read_text()
    assert set(re.findall(r"<!-- generated: (\S+) -->", text)) == set(refresh.README_REGIONS)
    assert text == refresh.readme_text(text), "README.md is stale: python scripts/refresh_docs_outputs.py --readme"


def test_the_comparison_sees_a_changed_number_and_ignores_a_wall_time():
    entry = refresh.Recorded("x", ())
    assert refresh.same(entry, "ITSE 0.00306117 after 1.9 s", "ITSE 0.00306118 after 3.4 s") is None
    assert refresh.same(entry, "ITSE 0.00306117", "ITSE 0.00305873") is not None  # the train-a-policy drift
    assert refresh.same(entry, "wrote 6 CSV tables", "wrote 7 CSV tables") is not None
    assert refresh.same(entry, "ITSE inf", "ITSE 1.5") is not None
    assert refresh.same(entry, "circle 1", "circle+D 1") is not None
