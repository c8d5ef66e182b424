"""The archive of reference runs: the shipped methods' runs on the suite's problems, as improvements only.

`archive/runs.csv` holds one row per improvement of each run: columns

    problem, method, seed, budget, spent, evaluations, best

(budget: the evaluations the run was allowed; spent: those it used, B_i of `tuners.runtime` when it misses
a target; evaluations: the count when the best so far fell to `best`, an ITSE). Best-so-far values are all
that runtime to target needs, so any target's ERT and the ECDF follow from the file. A value the tuners
score above `VIOLATION_SCORE` (a gain set breaking the Ms bound, ranked by its violation) is no ITSE: before
a run's first feasible point its best is inf. A run that found no feasible point at all has one row, best
inf at the evaluations it spent, so that its budget still counts against its method's ERT.

The file is regenerated from `benchmarks/bench_tuners.py` run files by `benchmarks/archive_runs.py`, never
written by hand; only whole-path runs (`_full` in the file name) belong in it, since those are the suite's
problems. Methods that draw no random numbers (MIGO, GPS) have one run, which stands for every seed.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from puma_env.episodes.feasibility import VIOLATION_SCORE
from puma_env.rundir import write_csv

ARCHIVE = Path(__file__).with_name("archive") / "runs.csv"
HEADER = ("problem", "method", "seed", "budget", "spent", "evaluations", "best")
RUN_FILE = re.compile(r"(?P<preset>paper|hardware)_(?P<method>[a-z0-9-]+)_(?P<seed>\d+)_(?P<budget>\d+)"
                      r"(?P<length>_full|_[0-9.]+s)?(?P<butterfly>_butterfly)?(?P<disturbance>_D)?\.json")
"""The name of a `bench_tuners.py` run file: preset, method, seed, budget, episode length (none: its default
1 s; `_full`: the whole path), `_butterfly` for that path and `_D` with the disturbance."""


@dataclass(frozen=True)
class Improvement:
    """A history record as `tuners.runtime.Run.from_history` reads it: evaluations so far, best so far."""

    nfev: int
    best: float


@dataclass(frozen=True)
class RecordedRun:
    """One run's improvements and its evaluations spent, in the shape `runtime_report` reads (`history`, `nfev`)."""

    problem: str
    method: str
    seed: int
    budget: int
    nfev: int
    history: tuple[Improvement, ...]


def improvements(records: Iterable[tuple[int, float]]) -> tuple[Improvement, ...]:
    """The records (evaluations, best so far) at which a finite best so far fell; infeasible scores are inf."""
    kept, best = [], np.inf
    for nfev, value in records:
        value = np.inf if value >= VIOLATION_SCORE else float(value)
        if value < best:
            best = value
            kept.append(Improvement(int(nfev), value))
    return tuple(kept)


def bench_run(path: Path) -> RecordedRun | None:
    """The run a `bench_tuners.py` file holds, or None if its name is not a whole-path run's."""
    match = RUN_FILE.fullmatch(path.name)
    if match is None or match["length"] != "_full":
        return None
    saved = json.loads(path.read_text())
    scenario = f"{'butterfly' if match['butterfly'] else 'circle'}{'+D' if match['disturbance'] else ''}"
    return RecordedRun(f"{match['preset']}/{scenario}", match["method"], int(match["seed"]), int(match["budget"]),
                       int(saved["nfev"]), improvements((h["nfev"], h["best"]) for h in saved["history"]))


def write_archive(runs: Iterable[RecordedRun], path: Path = ARCHIVE) -> int:
    """Write the runs' improvements as the archive CSV (sorted by problem, method, seed); the rows written."""
    rows = [[r.problem, r.method, r.seed, r.budget, r.nfev, i.nfev, i.best]
            for r in sorted(runs, key=lambda r: (r.problem, r.method, r.seed))
            for i in r.history or (Improvement(r.nfev, np.inf),)]
    write_csv(path, HEADER, rows)
    return len(rows)


def read_archive(path: Path = ARCHIVE) -> dict[str, dict[str, list[RecordedRun]]]:
    """{problem: {method: [runs, by seed]}} from the archive CSV (plain text: nothing in it is executed)."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        if tuple(next(reader, ())) != HEADER:
            raise ValueError(f"{path} is not a benchmark archive: its header is not {', '.join(HEADER)}")
        grouped: dict[tuple[str, str, int, int, int], list[Improvement]] = {}
        for line, row in enumerate(reader, start=2):
            try:
                problem, method, seed, budget, spent, nfev, best = row
                key = (problem, method, int(seed), int(budget), int(spent))
                grouped.setdefault(key, []).append(Improvement(int(nfev), float(best)))
            except ValueError:
                raise ValueError(f"{path}: line {line} is not a row of {', '.join(HEADER)}: {row}") from None
    archive: dict[str, dict[str, list[RecordedRun]]] = {}
    for (problem, method, seed, budget, spent), history in grouped.items():
        archive.setdefault(problem, {}).setdefault(method, []).append(
            RecordedRun(problem, method, seed, budget, spent, tuple(history)))
    return archive


def archive_best(archive: Mapping[str, Mapping[str, list[RecordedRun]]], problem: str) -> tuple[float, str]:
    """(the lowest ITSE any archived run found on the problem, which run found it) or (inf, "") if none."""
    found = [(r.history[-1].best, f"{r.method} seed {r.seed}") for runs in archive.get(problem, {}).values()
             for r in runs if r.history and np.isfinite(r.history[-1].best)]
    return min(found, default=(np.inf, ""))
