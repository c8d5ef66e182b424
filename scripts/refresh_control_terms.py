"""Add the table "The tuned loops in control terms" to a committed reproduction report, from the gains it keeps.

A report written by `puma560 reproduce` has the table for every method's best seed. A committed report
(docs/results/, docs/results/hardware/) keeps only some gain sets: the untuned k0, the paper's Table I, GA-GPS's
best seed (table1.csv) and, in best_gains.json beside it where there is one, other methods' best seeds.
This script scores those, and MIGO's design (deterministic, so the same as the report's run would give), without
repeating any tuning run; it writes control_terms.csv and puts the section into REPORT.md before its figures,
replacing an older one.

Run: python scripts/refresh_control_terms.py   (both committed reports, from the repository's root)
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from puma_env.episodes.gains import TABLE1_GAINS, untuned_gains
from puma_env.episodes.setup import EpisodeOptions
from puma_env.reproduction import control_terms
from puma_env.reproduction.invocations import git_commit
from puma_env.reproduction.tuning import tune
from puma_env.rundir import write_csv, write_text

FIGURES_HEADING = "## Figures and videos"
COMMITTED = {Path("docs/results"): "paper", Path("docs/results/hardware"): "hardware"}
"""The committed reports' directories and their presets."""
COMMAND = "python scripts/refresh_control_terms.py"


def committed_gains(report_dir: Path, preset: str) -> tuple[dict[str, np.ndarray], list[str]]:
    """The gain sets the committed report keeps, by the labels of its tables, and where each came from."""
    with open(report_dir / "table1.csv", newline="") as f:
        table1 = list(csv.DictReader(f))
    ga_gps = np.array([float(r[k]) for k in ("kp", "ki", "kd") for r in table1])
    gains = {"untuned": untuned_gains(preset), "ga-gps": ga_gps}
    sources = ["GA-GPS's best seed from table1.csv"]
    kept = report_dir / "best_gains.json"
    if kept.exists():
        for label, values in json.loads(kept.read_text()).items():
            if label != "source":
                gains[label] = np.asarray(values, dtype=float)
                sources.append(f"{label}'s best seed ({kept.name})")
    gains["migo"] = tune("migo", "circle", preset=preset, quiet=True).result.x
    sources.append("MIGO's design, computed again (it draws no random numbers and runs no episode to design)")
    gains["table1"] = TABLE1_GAINS.copy()
    return gains, sources


def refresh(report_dir: Path, preset: str, commit: str) -> Path:
    """Write control_terms.csv and the section into the report; return the report's path."""
    gains, sources = committed_gains(report_dir, preset)
    rows = control_terms.rows(gains, preset)
    write_csv(report_dir / "control_terms.csv", control_terms.COLUMNS,
              [[row[c] for c in control_terms.COLUMNS] for row in rows])
    options = EpisodeOptions(preset=preset)
    bound = options.ms_bound
    broken = {r["method"] for r in rows if bound is not None and r["worst_ms"] > bound}

    def marked(label: str) -> str:
        return f"{label} (breaks Ms <= {bound:g})" if label in broken else label

    note = (f"This committed report keeps the gains of some methods only, so the rows are: {'; '.join(sources)}; "
            "with the untuned k0 and the paper's Table I. A new `puma560 reproduce` run gives every method's row. "
            f"Table: `{COMMAND}`, commit {commit}.")
    section = control_terms.render(rows, marked, options.voltage_limit, note)
    path = report_dir / "REPORT.md"
    text = path.read_text()
    if control_terms.TITLE in text:
        start = text.index(control_terms.TITLE)
        text = text[:start] + text[text.index("\n## ", start + 1) + 1:]
    cut = text.index(FIGURES_HEADING)
    write_text(path, text[:cut] + "\n".join(section) + "\n" + text[cut:])
    return path


def main() -> None:
    commit = git_commit()
    for report_dir, preset in COMMITTED.items():
        print(f"wrote {refresh(report_dir, preset, commit)}")


if __name__ == "__main__":
    main()
